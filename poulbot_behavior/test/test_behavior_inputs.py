"""The behaviour node's perception conversions, with the real message classes: every value the control loop cannot
use is refused with its kind and a reason (issue 21), and everything accepted drives the control loop without
a NaN command. Unit cases, then a Hypothesis fuzz (marked fuzz) of random message values."""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import given, strategies as st
from poulbot_msgs.msg import (ChickCall, GroupState, Proximity, RobotDetection, RobotDetectionArray, TrackedChick,
                              TrackedChickArray)

from poulbot import geometry
from poulbot.behavior.experiment import Experiment, ExperimentError, check_settings
from poulbot.behavior.inputs import REACH_M, InputRefused
from poulbot.behavior.primitives import PRIMITIVES
from poulbot.behavior.runner import ExperimentRunner
from poulbot.behavior.types import Observation
from poulbot.tooling.refusals import RefusalCounter
from poulbot_behavior.behavior_node import experiment_path
from poulbot_behavior.conversions import chick_positions, distress_call_position, group_measures, proximity_arrays, \
    robot_pose


def _robots(x, y, q=None, robot_id="poulbot1", status=RobotDetection.STATUS_OK):
    detection = RobotDetection(robot_id=robot_id, status=status)
    detection.pose.pose.position.x, detection.pose.pose.position.y = x, y
    o = detection.pose.pose.orientation
    o.x, o.y, o.z, o.w = q if q is not None else geometry.yaw_to_quaternion(0.5)
    return RobotDetectionArray(robots=[detection])


def _group(count=3, centre=(1.0, 1.0), dispersion=0.2, ids=("poulbot1",), distances=(0.4,)):
    message = GroupState(count=count, dispersion_m=dispersion, robot_ids=list(ids),
                         robot_group_distance_m=list(distances))
    message.centre.x, message.centre.y = centre
    return message


def _refused(kind, call, *args):
    with pytest.raises(InputRefused) as error:
        call(*args)
    assert error.value.kind == kind and error.value.detail
    return error.value.detail


def test_a_pose_that_is_not_one_is_refused():
    assert robot_pose(_robots(1.0, 2.0), "poulbot1") == pytest.approx([1.0, 2.0, 0.5])
    assert "x = nan m" in _refused("bad robot pose", robot_pose, _robots(math.nan, 2.0), "poulbot1")
    assert "is not a position" in _refused("bad robot pose", robot_pose, _robots(1.0, 1e9), "poulbot1")
    assert "not a rotation" in _refused("bad robot pose", robot_pose, _robots(1.0, 1.0, (0, 0, 0, 0)), "poulbot1")
    assert "not a rotation" in _refused("bad robot pose", robot_pose, _robots(1, 1, (0, 0, math.inf, 1)), "poulbot1")
    # Another robot's bad pose is not ours to judge; a scaled quaternion is the same rotation.
    assert robot_pose(_robots(math.nan, 1.0, robot_id="poulbot2"), "poulbot1") is None
    scaled = [2 * c for c in geometry.yaw_to_quaternion(-1.0)]
    assert robot_pose(_robots(1.0, 1.0, scaled), "poulbot1")[2] == pytest.approx(-1.0)


def test_a_group_that_is_not_one_is_refused():
    count, centre, dispersion, distance = group_measures(_group(), "poulbot1")
    assert (count, dispersion, distance) == (3, 0.2, 0.4) and centre.tolist() == [1.0, 1.0]
    assert "centre.x = nan" in _refused("bad tracking/group", group_measures, _group(centre=(math.nan, 1)),
                                        "poulbot1")
    assert "dispersion_m = inf" in _refused("bad tracking/group", group_measures, _group(dispersion=math.inf),
                                            "poulbot1")
    assert "2 robot_ids but 1" in _refused("bad tracking/group", group_measures,
                                           _group(ids=("poulbot1", "poulbot2")), "poulbot1")
    assert "listed 2 times" in _refused("bad tracking/group", group_measures,
                                        _group(ids=("poulbot1", "poulbot1"), distances=(1, 2)), "poulbot1")
    assert "= -1.0 m" in _refused("bad tracking/group", group_measures, _group(distances=(-1.0,)), "poulbot1")
    # No chicks: the tracker's NaN centre and dispersion; a robot it did not see: NaN distance.
    count, centre, dispersion, distance = group_measures(_group(0, (math.nan, math.nan), math.nan, (), ()),
                                                         "poulbot1")
    assert count == 0 and np.all(np.isnan(centre)) and math.isnan(dispersion) and math.isnan(distance)
    assert math.isnan(group_measures(_group(distances=(math.nan,)), "poulbot1")[3])


def test_proximity_with_a_nan_or_negative_range_is_refused():
    message = Proximity(ranges_m=np.full(24, np.inf, np.float32),
                        bearings_rad=(2 * np.pi * np.arange(24) / 24).astype(np.float32))
    ranges, bearings = proximity_arrays(message)
    assert ranges.shape == bearings.shape == (24,)
    message.ranges_m[3] = np.nan  # a NaN compares false: it would hide a chick in front
    assert "sensors [3]" in _refused("bad proximity", proximity_arrays, message)
    message.ranges_m[3] = -0.01
    assert "sensors [3]" in _refused("bad proximity", proximity_arrays, message)
    message.ranges_m[3], message.bearings_rad[5] = 0.05, np.inf
    assert "bearings_rad of sensors [5]" in _refused("bad proximity", proximity_arrays, message)


def test_distress_calls_not_localised_are_none_and_far_off_ones_refused():
    call = ChickCall(call_type=ChickCall.TYPE_DISTRESS)
    call.position.x, call.position.y = 1.0, 2.0
    assert distress_call_position(call).tolist() == [1.0, 2.0]
    call.position.x = math.nan
    assert distress_call_position(call) is None
    call.position.x = math.inf
    assert "position.x = inf" in _refused("bad distress call", distress_call_position, call)
    assert distress_call_position(ChickCall(call_type=ChickCall.TYPE_PLEASURE)) is None


def test_tracked_chicks_that_are_not_positions_are_dropped_and_counted():
    chicks = []
    for x in (1.0, math.nan, 1e12):
        chick = TrackedChick(status=TrackedChick.STATUS_CONFIRMED)
        chick.pose.pose.position.x = x
        chicks.append(chick)
    positions, dropped = chick_positions(TrackedChickArray(chicks=chicks))
    assert positions.tolist() == [[1.0, 0.0]] and dropped == 2


# --- fuzz -----------------------------------------------------------------------------------------------------
import os  # noqa: E402

# The full run (POULBOT_FUZZ_EXAMPLES=10000) takes minutes on a loaded machine: the test timeout follows the count.
FUZZ_TIMEOUT_S = max(300.0, 0.1 * int(os.environ.get("POULBOT_FUZZ_EXAMPLES", "200")))
_any = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-5.0, 5.0),
                 st.sampled_from([0.0, -0.0, REACH_M, REACH_M * 1.0001, 1e308, -1e308, 5e-324]))
_f32 = st.one_of(st.floats(width=32, allow_nan=True, allow_infinity=True), st.floats(0.0, 0.25, width=32))
_ids = st.sampled_from(["poulbot1", "poulbot2", ""])


@st.composite
def _detections(draw):
    robots = []
    for _ in range(draw(st.integers(0, 3))):
        detection = RobotDetection(robot_id=draw(_ids), status=draw(st.sampled_from([0, 1, 2, 255])))
        detection.pose.pose.position.x, detection.pose.pose.position.y = draw(_any), draw(_any)
        o = detection.pose.pose.orientation
        o.x, o.y, o.z, o.w = draw(_any), draw(_any), draw(_any), draw(_any)
        robots.append(detection)
    return RobotDetectionArray(robots=robots)


@st.composite
def _groups(draw):
    message = GroupState(count=draw(st.one_of(st.integers(0, 10), st.just(2**32 - 1))), dispersion_m=draw(_any),
                         robot_ids=draw(st.lists(_ids, max_size=3)),
                         robot_group_distance_m=draw(st.lists(_any, max_size=3)))
    message.centre.x, message.centre.y = draw(_any), draw(_any)
    return message


@st.composite
def _proximities(draw):
    # A base reading on every sensor, then a few sensors changed (48 free draws would make a slow fuzz).
    ranges = [draw(_f32)] * 24
    bearings = (2 * np.pi * np.arange(24) / 24).astype(np.float32).tolist()
    for index, value in draw(st.lists(st.tuples(st.integers(0, 23), _f32), max_size=3)):
        ranges[index] = value
    for index, value in draw(st.lists(st.tuples(st.integers(0, 23), _f32), max_size=2)):
        bearings[index] = value
    return Proximity(ranges_m=ranges, bearings_rad=bearings)


@st.composite
def _calls(draw):
    call = ChickCall(call_type=draw(st.sampled_from([0, 1, 2, 200])))
    call.position.x, call.position.y = draw(_any), draw(_any)
    return call


@functools.lru_cache(maxsize=1)
def _leadership() -> Experiment:
    return Experiment.load(experiment_path("leadership_test"))


def _runner():
    experiment = _leadership()
    values = {"wait_distance_m": 0.6, "fetch_distance_m": 1.2, "group_near_m": 0.4, "dispersion_threshold_m": 0.6,
              "speed_mps": 0.08, "fetch_speed_mps": 0.08, "react_after_s": 5.0, "wait_timeout_s": 15.0,
              "rest_s": 20.0, "trials": 0, "corner_inset_m": 0.3, "arrival_radius_m": 0.15, "turn_rate_radps": 1.0}
    values = {**experiment.parameters, **values}
    runner = ExperimentRunner(experiment, values)
    runner.start()
    return runner


def _fuzz(**strategies):
    """Marks a fuzz test (its own examples and time budget in the full run) drawing its arguments from
    `strategies`."""
    def decorate(test):
        return pytest.mark.fuzz(pytest.mark.timeout(FUZZ_TIMEOUT_S)(given(**strategies)(test)))
    return decorate


def _take(convert, *args):
    """Converts one message: the value, or None when it is refused with a kind and a detail, and counted (any
    other exception fails the test)."""
    counter = RefusalCounter()
    try:
        return convert(*args)
    except InputRefused as refused:
        assert refused.kind and refused.detail
        counter.count(refused.kind)
        assert counter.total == 1
        return None


def _drive(observation: Observation) -> None:
    """Whatever was accepted, the control loop decides finite speeds within the caps."""
    decision = _runner().step(observation, 0.05)
    assert math.isfinite(decision.linear_mps) and abs(decision.linear_mps) <= 0.2 + 1e-9
    assert math.isfinite(decision.angular_radps) and abs(decision.angular_radps) <= 2.0 + 1e-9


def _observation() -> Observation:
    return Observation(pose=np.array([1.0, 1.0, 0.3]), pose_age_s=0.0, tracking_age_s=0.0, proximity_age_s=0.0)


# One fuzz per input, so that each gets its own examples (and time budget) in the full run.
@_fuzz(robots=_detections())
def test_fuzz_robot_pose_is_accepted_whole_or_refused_and_counted(robots):
    observation = _observation()
    pose = _take(robot_pose, robots, "poulbot1")
    if pose is not None:
        assert pose.shape == (3,) and np.all(np.isfinite(pose)) and np.all(np.abs(pose[:2]) <= REACH_M)
        observation.pose = pose
    _drive(observation)


@_fuzz(group=_groups())
def test_fuzz_group_measures_are_accepted_whole_or_refused_and_counted(group):
    observation = _observation()
    measures = _take(group_measures, group, "poulbot1")
    if measures is not None:
        count, centre, dispersion, distance = measures
        assert count >= 0 and (count == 0 or np.all(np.isfinite(centre)) and math.isfinite(dispersion))
        assert math.isnan(distance) or 0.0 <= distance <= REACH_M
        (observation.group_count, observation.group_centre_m, observation.group_dispersion_m,
         observation.robot_group_distance_m) = measures
    _drive(observation)


@_fuzz(proximity=_proximities())
def test_fuzz_proximity_is_accepted_whole_or_refused_and_counted(proximity):
    observation = _observation()
    arrays = _take(proximity_arrays, proximity)
    if arrays is not None:
        assert not np.any(np.isnan(arrays[0])) and np.all(arrays[0] >= 0) and np.all(np.isfinite(arrays[1]))
        observation.ir_ranges_m, observation.ir_bearings_rad = arrays
    _drive(observation)


@_fuzz(call=_calls())
def test_fuzz_distress_call_is_a_position_none_or_refused_and_counted(call):
    position = _take(distress_call_position, call)
    if position is not None:
        assert position.shape == (2,) and np.all(np.isfinite(position))


_scalars = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(allow_nan=True), st.text(max_size=8))


@_fuzz(primitive=st.sampled_from(sorted(PRIMITIVES)),
       settings=st.dictionaries(st.sampled_from(["speed_mps", "turn_rate_radps", "duration_s", "volume", "side",
                                                 "repetitions", "face_group", "sound_name", "mode", "seed",
                                                 "turn_gain", "target", "nonsense"]), _scalars, max_size=4))
def test_fuzz_manual_behaviour_settings_are_accepted_or_refused_with_a_reason(primitive, settings):
    ranges = {"speed_mps": (0.0, 0.3), "turn_rate_radps": (0.0, 3.0), "seed": (0, 2**31 - 1)}
    try:
        checked = check_settings(primitive, settings, ranges)
        experiment = Experiment.single(primitive, settings, ranges)
        ExperimentRunner(experiment, {}).start()
    except (ExperimentError, ValueError, TypeError) as error:
        # ValueError: a primitive's own check (distress_reaction's mode); TypeError: e.g. a str where a point is
        # expected. Both are answered success=false by the node, as ExperimentError is.
        assert str(error)
        return
    for name, value in checked.items():
        if isinstance(value, float):
            assert math.isfinite(value)
            low, high = ranges.get(name) or (-math.inf, math.inf)
            assert low <= value <= high
