"""Differential-drive base: speed caps, acceleration limits, command timeout, walls."""
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from poulbot.robot.body import ROBOT_RADIUS_M, DiffDriveLimits
from poulbot.sim.diff_drive import DiffDriveBase

DT = 0.02


def _run(base, seconds, linear=None, angular=0.0, dt=DT, **step_kwargs):
    """Step for `seconds`; re-send the command every step when `linear` is given."""
    for _ in range(int(round(seconds / dt))):
        if linear is not None:
            base.command(linear, angular)
        base.step(dt, **step_kwargs)


def test_base_without_any_command_stays_still():
    base = DiffDriveBase(pose=np.array([1.0, 1.0, 0.3]))
    _run(base, 2.0)
    assert_array_equal(base.pose, [1.0, 1.0, 0.3])
    assert_array_equal(base.velocity, [0.0, 0.0])


@pytest.mark.parametrize("linear,angular", [(5.0, 20.0), (-5.0, -20.0)])
def test_commanded_speeds_are_capped(linear, angular):
    limits = DiffDriveLimits()
    base = DiffDriveBase(pose=np.array([1.5, 1.5, 0.0]))
    _run(base, 1.5, linear, angular)
    assert_allclose(np.abs(base.velocity), [limits.max_linear_mps, limits.max_angular_radps])
    assert np.sign(base.velocity[0]) == np.sign(linear)
    assert np.sign(base.velocity[1]) == np.sign(angular)


def test_custom_limits_cap_the_speed():
    limits = DiffDriveLimits(max_linear_mps=0.1, max_angular_radps=0.5)
    base = DiffDriveBase(limits=limits, pose=np.array([1.0, 1.5, 0.0]))
    _run(base, 2.0, 1.0, 1.0)
    assert_allclose(base.velocity, [0.1, 0.5])


def test_speed_ramps_up_under_the_acceleration_limit():
    limits = DiffDriveLimits()
    base = DiffDriveBase(pose=np.array([0.5, 1.5, 0.0]))
    linear, angular = [], []
    for _ in range(50):
        base.command(0.3, 2.0)
        base.step(DT)
        linear.append(base.velocity[0])
        angular.append(base.velocity[1])
    # 0.5 m/s^2 -> 0.01 m/s per 20 ms step until 0.3 m/s; 6 rad/s^2 -> 0.12 rad/s per step until 2 rad/s.
    assert_allclose(linear[:5], [0.01, 0.02, 0.03, 0.04, 0.05])
    assert_allclose(angular[:5], [0.12, 0.24, 0.36, 0.48, 0.60])
    assert linear[28] < 0.3 and np.isclose(linear[29], 0.3)
    assert np.isclose(angular[16], 2.0) and angular[15] < 2.0
    assert np.all(np.diff(linear) <= limits.max_linear_accel_mps2 * DT + 1e-12)


def test_velocity_change_per_step_never_exceeds_the_limits():
    limits = DiffDriveLimits()
    rng = np.random.default_rng(1)
    base = DiffDriveBase(pose=np.array([1.5, 1.5, 0.0]))
    previous = base.velocity.copy()
    for _ in range(500):
        if rng.random() < 0.3:
            base.command(rng.uniform(-1, 1), rng.uniform(-6, 6))
        base.step(DT)
        change = np.abs(base.velocity - previous)
        assert change[0] <= limits.max_linear_accel_mps2 * DT + 1e-12
        assert change[1] <= limits.max_angular_accel_radps2 * DT + 1e-12
        previous = base.velocity.copy()


def test_straight_run_distance_matches_ramp_then_cruise():
    base = DiffDriveBase(pose=np.array([0.5, 1.5, 0.0]))
    _run(base, 2.0, 0.3, 0.0)
    # Ramp 0.6 s (discrete sum of 0.01 * k * dt for k = 1..30) then 1.4 s at 0.3 m/s.
    expected = sum(0.01 * k * DT for k in range(1, 31)) + 0.3 * 1.4
    assert_allclose(base.pose, [0.5 + expected, 1.5, 0.0], atol=1e-9)


def test_heading_follows_angular_speed_and_stays_wrapped():
    base = DiffDriveBase(pose=np.array([1.5, 1.5, 0.0]))
    headings = []
    for _ in range(500):
        base.command(0.0, 3.0)
        base.step(DT)
        headings.append(base.pose[2])
    headings = np.array(headings)
    assert np.all((headings > -np.pi) & (headings <= np.pi))
    # 10 s at up to 3 rad/s: many full turns, so the heading wraps several times.
    assert np.sum(np.diff(headings) < -np.pi) >= 4
    assert_allclose(base.pose[:2], [1.5, 1.5])


def test_arcs_move_along_the_heading():
    base = DiffDriveBase(pose=np.array([1.5, 1.0, np.pi / 2]))
    _run(base, 1.0, 0.2, 0.0)
    assert base.pose[1] > 1.1
    assert_allclose(base.pose[0], 1.5, atol=1e-12)


def test_robot_keeps_going_while_commands_are_fresh():
    base = DiffDriveBase(pose=np.array([0.5, 1.5, 0.0]))
    base.command(0.2, 0.0)
    # 0.4 s of stepping after a single command: inside the 0.5 s timeout.
    _run(base, 0.4)
    assert not base.timed_out
    assert base.velocity[0] > 0.19


def test_command_timeout_stops_the_robot():
    limits = DiffDriveLimits()
    base = DiffDriveBase(pose=np.array([0.5, 1.5, 0.0]))
    _run(base, 1.0, 0.3, 1.0)
    assert base.velocity[0] > 0.29
    # No more commands: after the timeout the targets drop to zero and the base decelerates to rest.
    _run(base, limits.command_timeout_s + 1.0)
    assert base.timed_out
    assert_allclose(base.velocity, [0.0, 0.0], atol=1e-12)
    stopped = base.pose.copy()
    _run(base, 1.0)
    assert_array_equal(base.pose, stopped)


def test_command_timeout_then_brakes_under_the_acceleration_limit():
    limits = DiffDriveLimits()
    base = DiffDriveBase(pose=np.array([0.5, 1.5, 0.0]))
    _run(base, 1.0, 0.3, 0.0)
    # Silence after the last command: full speed until the timeout, then -0.01 m/s per 20 ms step.
    elapsed, speeds = DT, []
    while not base.timed_out:
        assert_allclose(base.velocity[0], 0.3)
        base.step(DT)
        elapsed += DT
    assert limits.command_timeout_s <= elapsed <= limits.command_timeout_s + 2 * DT
    speeds.append(base.velocity[0])
    for _ in range(10):
        base.step(DT)
        speeds.append(base.velocity[0])
    assert_allclose(np.diff(speeds), -limits.max_linear_accel_mps2 * DT)
    assert_allclose(speeds[0], 0.3 - limits.max_linear_accel_mps2 * DT)


def test_new_command_after_timeout_moves_again():
    base = DiffDriveBase(pose=np.array([0.5, 1.5, 0.0]))
    _run(base, 1.0, 0.3, 0.0)
    _run(base, 2.0)
    assert base.velocity[0] == 0.0
    _run(base, 1.0, 0.2, 0.0)
    assert not base.timed_out
    assert_allclose(base.velocity[0], 0.2)


def test_short_timeout_is_honoured():
    base = DiffDriveBase(limits=DiffDriveLimits(command_timeout_s=0.1), pose=np.array([0.5, 1.5, 0.0]))
    _run(base, 1.0, 0.3, 0.0)
    _run(base, 0.2)
    assert base.timed_out
    assert base.velocity[0] < 0.3


@pytest.mark.parametrize("heading,expected_xy", [
    (0.0, (3.0 - ROBOT_RADIUS_M, 1.5)),
    (np.pi, (ROBOT_RADIUS_M, 1.5)),
    (np.pi / 2, (1.5, 3.0 - ROBOT_RADIUS_M)),
    (-np.pi / 2, (1.5, ROBOT_RADIUS_M)),
])
def test_walls_stop_the_body(heading, expected_xy):
    base = DiffDriveBase(pose=np.array([1.5, 1.5, heading]))
    _run(base, 10.0, 0.3, 0.0)
    assert_allclose(base.pose[:2], expected_xy, atol=1e-9)
    assert_allclose(base.pose[2], heading)


def test_corner_stops_both_axes_and_sliding_along_a_wall_continues():
    base = DiffDriveBase(pose=np.array([2.5, 2.5, np.pi / 4]))
    _run(base, 10.0, 0.3, 0.0)
    assert_allclose(base.pose[:2], [2.915, 2.915], atol=1e-9)

    # At a shallow angle into the x = 3 wall, x is held while y keeps moving.
    base = DiffDriveBase(pose=np.array([2.8, 1.0, 0.3]))
    _run(base, 3.0, 0.3, 0.0)
    assert_allclose(base.pose[0], 2.915, atol=1e-9)
    assert base.pose[1] > 1.2


def test_wall_position_depends_on_arena_size_and_radius():
    base = DiffDriveBase(pose=np.array([1.0, 1.0, 0.0]))
    _run(base, 10.0, 0.3, 0.0, arena_size_m=2.0, radius_m=0.1)
    assert_allclose(base.pose[0], 1.9, atol=1e-9)
