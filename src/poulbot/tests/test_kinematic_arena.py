"""Kinematic arena: determinism, the three chick classes, and chicks kept inside the walls."""
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from poulbot.arena import Arena
from poulbot.robot.body import ROBOT_RADIUS_M
from poulbot.sim.diff_drive import DiffDriveBase
from poulbot.sim.kinematic_arena import (
    AVOIDING,
    IMPRINTED,
    NON_IMPRINTED,
    ChickPopulation,
    KinematicArena,
)

DT = 0.05
ALL_IMPRINTED = dict(imprinted_fraction=1.0, avoiding_fraction=0.0)
ALL_AVOIDING = dict(imprinted_fraction=0.0, avoiding_fraction=1.0)


def _still_robot(x, y):
    return DiffDriveBase(pose=np.array([x, y, 0.0]))


def _run(sim, seconds, twist=None):
    for _ in range(int(round(seconds / DT))):
        if twist is not None:
            sim.robot.command(*twist(sim))
        sim.step(DT)


def _circling(sim):
    return 0.2, 0.6


def test_same_seed_gives_identical_trajectories():
    runs = []
    for _ in range(2):
        sim = KinematicArena(chick_count=12, seed=7)
        trajectory = []
        for _ in range(300):
            sim.robot.command(0.2, 0.5)
            sim.step(DT)
            trajectory.append(sim.positions_m.copy())
        runs.append((sim, np.array(trajectory)))
    (first, first_traj), (second, second_traj) = runs
    assert_array_equal(first.classes, second.classes)
    assert_array_equal(first_traj, second_traj)
    assert_array_equal(first.velocities_mps, second.velocities_mps)
    assert_array_equal(first.sleeping, second.sleeping)
    assert_array_equal(first.robot.pose, second.robot.pose)
    # And the chicks did move: the comparison is not between two frozen states.
    assert np.linalg.norm(first_traj[-1] - first_traj[0], axis=1).max() > 0.1


def test_different_seeds_give_different_trajectories():
    a, b = KinematicArena(chick_count=12, seed=1), KinematicArena(chick_count=12, seed=2)
    _run(a, 5.0)
    _run(b, 5.0)
    assert not np.allclose(a.positions_m, b.positions_m)


def test_class_fractions_follow_the_population():
    sim = KinematicArena(chick_count=4000, seed=3)
    fractions = {cls: np.mean(sim.classes == cls) for cls in (IMPRINTED, AVOIDING, NON_IMPRINTED)}
    assert abs(fractions[IMPRINTED] - 0.6) < 0.03
    assert abs(fractions[AVOIDING] - 0.15) < 0.03
    assert abs(fractions[NON_IMPRINTED] - 0.25) < 0.03


def test_chicks_start_around_the_release_point():
    sim = KinematicArena(chick_count=50, seed=0, release_point_m=(1.0, 2.0))
    assert np.linalg.norm(sim.positions_m.mean(axis=0) - [1.0, 2.0]) < 0.05
    assert np.linalg.norm(sim.positions_m - [1.0, 2.0], axis=1).max() < 0.5


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_imprinted_chicks_gather_at_a_still_robot(seed):
    sim = KinematicArena(chick_count=10, seed=seed, population=ChickPopulation(**ALL_IMPRINTED),
                         robot=_still_robot(2.2, 1.8))
    robot_xy = sim.robot.pose[:2].copy()
    assert np.linalg.norm(sim.positions_m - robot_xy, axis=1).min() > 1.5
    _run(sim, 30.0)
    distances = np.linalg.norm(sim.positions_m - robot_xy, axis=1)
    assert np.all(distances < 0.4), distances
    # They stop at their comfort distance, at the bumper at the closest, rather than on top of the robot
    # (robot radius 8.5 cm + chick body radius 3 cm).
    assert np.all(distances > ROBOT_RADIUS_M + 0.03 - 0.005), distances
    np.testing.assert_array_equal(sim.robot.pose[:2], robot_xy)


def test_in_a_mixed_group_the_imprinted_are_the_closest_to_the_robot():
    sim = KinematicArena(chick_count=10, seed=0, robot=_still_robot(2.2, 1.8))
    assert {IMPRINTED, NON_IMPRINTED} <= set(sim.classes.tolist())
    _run(sim, 30.0)
    distances = np.linalg.norm(sim.positions_m - sim.robot.pose[:2], axis=1)
    imprinted = sim.classes == IMPRINTED
    assert distances[imprinted].max() < distances[~imprinted].min()
    assert distances[imprinted].max() < 1.2  # came most of the 2.2 m way, against cohesion


def test_non_imprinted_chicks_stay_near_home():
    sim = KinematicArena(chick_count=10, seed=4, robot=_still_robot(2.5, 2.5),
                         population=ChickPopulation(imprinted_fraction=0.0, avoiding_fraction=0.0))
    assert np.all(sim.classes == NON_IMPRINTED)
    _run(sim, 30.0)
    assert np.linalg.norm(sim.positions_m - sim.home_m, axis=1).max() < 0.4


@pytest.mark.parametrize("seed", [0, 5])
def test_avoiding_chicks_end_up_along_the_walls(seed):
    sim = KinematicArena(chick_count=10, seed=seed, release_point_m=(1.5, 1.5),
                         population=ChickPopulation(**ALL_AVOIDING), robot=_still_robot(2.2, 1.8))
    assert np.all(sim.arena.wall_distance(sim.positions_m) > 1.0)
    _run(sim, 20.0)
    assert np.all(sim.arena.wall_distance(sim.positions_m) < 0.1)


def test_chick_speed_never_exceeds_the_population_maximum():
    sim = KinematicArena(chick_count=20, seed=6, robot=_still_robot(2.8, 2.8))
    for _ in range(400):
        sim.step(DT)
        assert np.linalg.norm(sim.velocities_mps, axis=1).max() <= sim.population.max_speed_mps + 1e-9


def test_chicks_stay_inside_the_arena():
    # A robot circling, then driving into the far corner, with every class present and a fast population.
    arena = Arena()
    sim = KinematicArena(chick_count=30, seed=8, population=ChickPopulation(max_speed_mps=0.6))
    assert set(sim.classes.tolist()) == {IMPRINTED, NON_IMPRINTED, AVOIDING}
    for step in range(1200):
        sim.robot.command(*((0.3, 0.8) if step < 600 else (0.3, 0.0)))
        sim.step(DT)
        assert np.all(np.isfinite(sim.positions_m))
        assert np.all(arena.contains(sim.positions_m, margin_m=0.03 - 1e-12))
    assert sim.time_s == pytest.approx(1200 * DT)


def test_only_non_imprinted_chicks_fall_asleep_while_the_robot_moves():
    # As in the paper's individual tests, the robot keeps moving: imprinted chicks follow it rather than doze
    # beside it (they may only when it stands still), and avoiders stay vigilant, even with a high sleep rate.
    sim = KinematicArena(chick_count=40, seed=9, population=ChickPopulation(sleep_probability_per_s=0.5),
                         robot=DiffDriveBase(pose=np.array([1.8, 1.5, 0.0])))
    assert {IMPRINTED, AVOIDING} <= set(sim.classes.tolist())
    ever_asleep = np.zeros(sim.chick_count, dtype=bool)
    for _ in range(600):
        sim.robot.command(*_circling(sim))
        sim.step(DT)
        ever_asleep |= sim.sleeping
    assert ever_asleep.any()
    assert np.all(sim.classes[ever_asleep] == NON_IMPRINTED)


def test_a_sleeping_chick_stops_and_an_imprinted_one_cannot_sleep():
    sim = KinematicArena(chick_count=10, seed=0, robot=_still_robot(2.2, 1.8),
                         population=ChickPopulation(sleep_probability_per_s=0.0))
    _run(sim, 2.0)
    sleeper = int(np.flatnonzero(sim.classes == NON_IMPRINTED)[0])
    follower = int(np.flatnonzero(sim.classes == IMPRINTED)[0])
    sim.sleeping[[sleeper, follower]] = True
    _run(sim, 2.0)
    assert sim.sleeping[sleeper] and not sim.sleeping[follower]
    before = sim.positions_m.copy()
    _run(sim, 1.0)
    assert np.linalg.norm(sim.positions_m[sleeper] - before[sleeper]) < 1e-3
    assert np.linalg.norm(sim.velocities_mps[sleeper]) < 1e-3
    assert np.linalg.norm(sim.positions_m[follower] - before[follower]) > 0.05


def test_activities_name_each_chick():
    sim = KinematicArena(chick_count=30, seed=10)
    sim.sleeping[:] = False
    expected = {IMPRINTED: "following", NON_IMPRINTED: "exploring", AVOIDING: "fleeing"}
    assert sim.activities() == [expected[int(c)] for c in sim.classes]
    sleeper = int(np.flatnonzero(sim.classes == NON_IMPRINTED)[0])
    sim.sleeping[sleeper] = True
    assert sim.activities()[sleeper] == "sleeping"


def test_single_and_zero_chicks_step_without_error():
    for count in (0, 1):
        sim = KinematicArena(chick_count=count, seed=0)
        _run(sim, 1.0)
        assert sim.positions_m.shape == (count, 2)
        assert np.all(np.isfinite(sim.positions_m))
