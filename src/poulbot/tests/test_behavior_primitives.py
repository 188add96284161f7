"""Behaviour primitives, each on its own: goal following, obstacle avoidance and wall following from the IR
ranges, random walk, wait, fetch, rest, calling, colour pattern; the safety layer and the command limiter."""
import math

import numpy as np
import pytest

from poulbot.arena import Arena
from poulbot.behavior.primitives import (Calling, ColourPattern, Fetch, GoalFollowing, ObstacleAvoidance, Rest,
                                         Wait, WallFollowing, make_primitive)
from poulbot.behavior.proximity import wall_ranges
from poulbot.behavior.safety import CommandLimiter, LimiterParams, SafetyLayer, SafetyParams
from poulbot.behavior.types import IR_SENSOR_COUNT, Observation
from poulbot.robot.body import ROBOT_RADIUS_M
from poulbot.sim.diff_drive import DiffDriveBase

DT = 0.05
BEARINGS = 2 * np.pi * np.arange(IR_SENSOR_COUNT) / IR_SENSOR_COUNT
IR_RANGE_M = 0.25


def _ir_from_walls(pose):
    ranges = wall_ranges(pose, BEARINGS, Arena(), ROBOT_RADIUS_M)
    return np.where(ranges < IR_RANGE_M, ranges, np.inf)


def _observe(pose, **kwargs):
    return Observation(pose=np.asarray(pose, dtype=float), pose_age_s=0.0, tracking_age_s=0.0, **kwargs)


def _ir_with(bearing_rad, range_m):
    ranges = np.full(IR_SENSOR_COUNT, np.inf)
    ranges[int(round(bearing_rad / (2 * np.pi) * IR_SENSOR_COUNT)) % IR_SENSOR_COUNT] = range_m
    return ranges


def test_goal_following_reaches_the_goal_and_stops_there():
    base = DiffDriveBase(pose=np.array([0.5, 0.5, -2.0]))  # facing away from the goal
    goal = GoalFollowing(GoalFollowing.Params(target_m=(2.0, 1.2), speed_mps=0.1))
    for _ in range(int(40 / DT)):
        command = goal.step(_observe(base.pose), DT)
        base.command(command.linear_mps, command.angular_radps)
        base.step(DT)
        if goal.done:
            break
    assert goal.done and np.hypot(*(base.pose[:2] - (2.0, 1.2))) < goal.params.arrival_radius_m
    assert goal.step(_observe(base.pose), DT).linear_mps == 0.0
    assert GoalFollowing().step(Observation(), DT).linear_mps == 0.0  # no pose: no move


def test_goal_following_turns_on_the_spot_when_facing_away():
    command = GoalFollowing(GoalFollowing.Params(target_m=(0.0, 1.0))).step(_observe([1.0, 1.0, 0.0]), DT)
    assert command.linear_mps == pytest.approx(0.0, abs=1e-9) and abs(command.angular_radps) > 1.0


@pytest.mark.parametrize("bearing, turn_sign", [(0.5, -1.0), (-0.5, 1.0)])
def test_obstacle_avoidance_turns_away_from_the_side_of_the_obstacle_and_slows(bearing, turn_sign):
    avoid = ObstacleAvoidance()
    near = _observe([1.5, 1.5, 0.0], ir_ranges_m=_ir_with(bearing, 0.05))
    assert avoid.active(near)
    command = avoid.step(near, DT)
    assert np.sign(command.angular_radps) == turn_sign
    assert 0.0 <= command.linear_mps < avoid.params.speed_mps
    closest = avoid.step(_observe([1.5, 1.5, 0.0], ir_ranges_m=_ir_with(bearing, 0.01)), DT)
    assert closest.linear_mps == 0.0
    behind = _observe([1.5, 1.5, 0.0], ir_ranges_m=_ir_with(math.pi, 0.02))  # not ahead: ignored
    assert not avoid.active(behind) and avoid.step(behind, DT).angular_radps == 0.0


def test_wall_following_keeps_its_distance_along_the_wall_from_the_ir_ranges():
    # Wall on the left: the robot drives along the west wall (x = 0) heading south, 12 cm off the bumper.
    base = DiffDriveBase(pose=np.array([ROBOT_RADIUS_M + 0.12, 2.5, -math.pi / 2]))
    follow = WallFollowing(WallFollowing.Params(side=-1, distance_m=0.06, speed_mps=0.08))
    gaps = []
    for _ in range(int(20 / DT)):
        command = follow.step(Observation(pose=base.pose.copy(), ir_ranges_m=_ir_from_walls(base.pose)), DT)
        base.command(command.linear_mps, command.angular_radps)
        base.step(DT)
        gaps.append(base.pose[0] - ROBOT_RADIUS_M)
    gaps = np.array(gaps[len(gaps) // 2:])
    assert np.all(np.abs(gaps - 0.06) < 0.015), (gaps.min(), gaps.max())
    assert base.pose[1] < 2.5 - 0.08 * 20 * 0.7  # it went along the wall, not round in circles


def test_random_walk_primitive_cruises_at_8_cm_s_by_default_and_stops_without_a_pose():
    walk = make_primitive("random_walk", {"seed": 2})
    command = walk.step(_observe([1.5, 1.5, 0.0]), DT)
    assert command.linear_mps == pytest.approx(0.08)
    assert walk.step(Observation(), DT).linear_mps == 0.0


def test_wait_stops_until_the_group_joins_and_faces_it():
    wait = Wait(Wait.Params(join_distance_m=0.35))
    far = _observe([1.0, 1.0, 0.0], group_count=5, group_centre_m=np.array([1.0, 1.8]), robot_group_distance_m=0.8)
    command = wait.step(far, DT)
    assert command.linear_mps == 0.0 and command.angular_radps > 0  # the group is on the left
    assert not wait.done
    assert wait.step(_observe([1.0, 1.0, math.pi / 2], group_count=5, group_centre_m=np.array([1.0, 1.8]),
                              robot_group_distance_m=0.8), DT).angular_radps == 0.0
    assert not wait.done
    wait.step(_observe([1.0, 1.0, 0.0], group_count=5, group_centre_m=np.array([1.0, 1.3]),
                       robot_group_distance_m=0.3), DT)
    assert wait.done
    unknown = Wait()
    unknown.step(_observe([1.0, 1.0, 0.0]), DT)  # no group: NaN distance, not done
    assert not unknown.done


def test_fetch_goes_back_to_the_group_and_ends_when_it_is_near():
    base = DiffDriveBase(pose=np.array([2.5, 2.5, math.pi / 4]))  # facing away, towards B
    fetch = Fetch(Fetch.Params(near_distance_m=0.35))
    centre = np.array([1.0, 1.0])
    for _ in range(int(60 / DT)):
        distance = float(np.hypot(*(base.pose[:2] - centre)))
        command = fetch.step(_observe(base.pose.copy(), group_count=6, group_centre_m=centre,
                                      robot_group_distance_m=distance), DT)
        if fetch.done:
            break
        base.command(command.linear_mps, command.angular_radps)
        base.step(DT)
    assert fetch.done and 0.3 < distance < 0.35 + 0.02
    assert Fetch().step(_observe([1.0, 1.0, 0.0]), DT).linear_mps == 0.0  # group unknown: stop


def test_rest_lasts_its_time():
    rest = Rest(Rest.Params(duration_s=2.0))
    steps = 0
    while not rest.done:
        assert rest.step(_observe([1.0, 1.0, 0.0]), 0.1).linear_mps == 0.0
        steps += 1
    assert steps == 20
    rest.reset()
    assert not rest.done


def test_calling_plays_once_then_again_only_when_its_parameters_change():
    calling = Calling()
    first = calling.step(Observation(), DT).call
    assert first.play and first.sound_name == "maternal" and first.repetitions == 0
    assert calling.step(Observation(), DT).call is None
    calling.params.volume = 0.3
    assert calling.step(Observation(), DT).call.volume == pytest.approx(0.3)
    assert calling.stop_command().call.play is False


def test_colour_pattern_is_sent_when_it_changes():
    pattern = ColourPattern(ColourPattern.Params(red=0.0, green=1.0, intensity=0.5))
    leds = pattern.step(Observation(), DT).leds
    assert leds.rgb == (0.0, 1.0, 0.0) and leds.intensity == 0.5 and leds.pattern_name == "imprinting"
    assert pattern.step(Observation(), DT).leds is None
    pattern.params.blink_period_s = 1.0
    assert pattern.step(Observation(), DT).leds.blink_period_s == 1.0


def test_safety_stops_on_stale_pose_stale_tracking_link_loss_and_emergency_stop():
    safety = SafetyLayer(SafetyParams(pose_timeout_s=0.5, tracking_timeout_s=0.5))
    fresh = _observe([1.5, 1.5, 0.0])
    assert safety.check(fresh, dt_s=1.0).reason == ""
    fresh.pose_age_s = 0.6
    verdict = safety.check(fresh, dt_s=1.0)
    assert verdict.halt and verdict.reason == "robot pose stale"
    fresh.pose_age_s, fresh.tracking_age_s = 0.1, 0.6
    verdict = safety.check(fresh, dt_s=1.0)
    assert verdict.halt and verdict.reason == "tracking stale"
    safety.params.require_tracking = False
    assert safety.check(fresh, dt_s=1.0).reason == ""
    assert safety.check(Observation(pose=None), dt_s=1.0).reason == "robot pose stale"
    assert safety.check(fresh, emergency_stop=True, dt_s=1.0).reason == "emergency stop"
    fresh.link_lost = True
    assert safety.check(fresh, dt_s=1.0).halt


def test_safety_stops_advancing_for_a_chick_in_front_but_not_for_a_wall():
    safety = SafetyLayer(SafetyParams(chick_stop_distance_m=0.03, chick_slow_distance_m=0.05))
    chick = _observe([1.5, 1.5, 0.0], ir_ranges_m=_ir_with(0.0, 0.02))
    verdict = safety.check(chick, dt_s=1.0)
    assert verdict.no_advance and not verdict.halt and verdict.reason == "chick in front"
    assert safety.check(_observe([1.5, 1.5, 0.0], ir_ranges_m=_ir_with(0.0, 0.05)), dt_s=1.0).reason == ""
    assert safety.check(_observe([1.5, 1.5, 0.0], ir_ranges_m=_ir_with(math.pi, 0.01)), dt_s=1.0).reason == ""  # behind
    # Against the east wall, facing it: the same short reading is the wall, expected from the pose.
    at_wall = np.array([3.0 - ROBOT_RADIUS_M - 0.02, 1.5, 0.0])
    assert safety.check(_observe(at_wall, ir_ranges_m=_ir_from_walls(at_wall)), dt_s=1.0).reason == ""
    off_wall = np.array([3.0 - ROBOT_RADIUS_M - 0.2, 1.5, 0.0])
    assert safety.check(_observe(off_wall, ir_ranges_m=_ir_with(0.0, 0.02)), dt_s=1.0).reason == "chick in front"
    # Between the stop and the slow-down distances the forward speed is scaled down in proportion.
    assert safety.speed_factor(_observe(off_wall, ir_ranges_m=_ir_with(0.3, 0.04))) == pytest.approx(0.5)
    assert safety.speed_factor(_observe(off_wall)) == 1.0
    assert safety.speed_factor(_observe(at_wall, ir_ranges_m=_ir_from_walls(at_wall))) == 1.0


def test_a_safety_stop_holds_a_moment_after_its_cause_is_gone():
    safety = SafetyLayer(SafetyParams(hold_s=0.5))
    chick = _observe([1.5, 1.5, 0.0], ir_ranges_m=_ir_with(0.0, 0.002))
    clear = _observe([1.5, 1.5, 0.0])
    assert safety.check(chick, dt_s=0.1).reason == "chick in front"
    reasons = [safety.check(clear, dt_s=0.1).reason for _ in range(6)]
    assert reasons == ["chick in front"] * 4 + ["", ""]
    stale = _observe([1.5, 1.5, 0.0])
    stale.pose_age_s = 1.0
    assert safety.check(stale, dt_s=0.1).halt
    assert safety.check(chick, dt_s=0.1).reason == "robot pose stale"  # a lesser cause does not replace a halt


def test_the_limiter_caps_speed_and_acceleration_and_brakes_at_once_for_safety():
    limiter = CommandLimiter(LimiterParams(max_linear_mps=0.2, max_angular_radps=2.0, max_linear_accel_mps2=0.3,
                                           max_angular_accel_radps2=4.0))
    speeds = [limiter.limit(1.0, -5.0, 0.1) for _ in range(20)]
    linear = np.array([0.0] + [s[0] for s in speeds])
    angular = np.array([0.0] + [s[1] for s in speeds])
    assert np.all(np.diff(linear) <= 0.3 * 0.1 + 1e-12) and linear.max() == pytest.approx(0.2)
    assert np.all(np.abs(np.diff(angular)) <= 4.0 * 0.1 + 1e-12) and angular.min() == pytest.approx(-2.0)
    slowing = [limiter.limit(0.0, 0.0, 0.1)[0] for _ in range(3)]
    assert slowing == pytest.approx([0.17, 0.14, 0.11])
    assert limiter.stop() == (0.0, 0.0)
