"""Composition: the experiments' YAML state machines (leadership and individual tests) run by the
ExperimentRunner: transitions on thresholds, trials back and forth, rest time, safety above everything,
acceleration caps, live values; errors in an experiment file name what is wrong; and the leadership test led
on the kinematic arena with imprinted and with mixed chicks."""
from pathlib import Path

import numpy as np
import pytest

from poulbot.behavior.experiment import Experiment, ExperimentError
from poulbot.behavior.runner import ExperimentRunner
from poulbot.behavior.types import IR_SENSOR_COUNT, Observation
from poulbot.sim.kinematic_arena import ChickPopulation, KinematicArena
from poulbot.sim.recordings import apply_decision
from poulbot.tracking.group_stats import group_statistics

EXPERIMENTS = Path(__file__).resolve().parents[3] / "poulbot_behavior" / "config" / "experiments"
DT = 0.1


def _load(name):
    return Experiment.load(EXPERIMENTS / f"{name}.yaml")


def _runner(name, **values):
    experiment = _load(name)
    runner = ExperimentRunner(experiment, {**experiment.parameters, **values})
    runner.start()
    return runner


def _observe(pose, group_centre=None, count=8, dispersion=0.1, **kwargs):
    pose = np.asarray(pose, dtype=float)
    if group_centre is None:
        return Observation(pose=pose, pose_age_s=0.0, tracking_age_s=0.0, **kwargs)
    centre = np.asarray(group_centre, dtype=float)
    return Observation(pose=pose, pose_age_s=0.0, tracking_age_s=0.0, group_count=count, group_centre_m=centre,
                       group_dispersion_m=dispersion, robot_group_distance_m=float(np.hypot(*(pose[:2] - centre))),
                       **kwargs)


def _kinds(decisions):
    return [e.kind for d in decisions for e in d.events]


def test_wait_starts_when_the_robot_group_distance_passes_its_threshold():
    runner = _runner("leadership_test", wait_distance_m=0.6, react_after_s=1.0)
    pose = [1.0, 1.0, np.pi / 4]
    decisions = [runner.step(_observe(pose, [0.8, 0.8]), DT) for _ in range(20)]  # 0.28 m behind, 2 s
    assert runner.phase == "leading" and "threshold_crossed" not in _kinds(decisions)
    decisions = [runner.step(_observe(pose, [0.6, 0.6]), DT)]  # 0.57 m: still below
    assert runner.phase == "leading"
    decisions.append(runner.step(_observe(pose, [0.55, 0.55]), DT))  # 0.64 m: past it
    assert runner.phase == "waiting"
    crossed = [e for d in decisions for e in d.events if e.kind == "threshold_crossed"]
    assert [e.data["threshold"] for e in crossed] == ["group_lagging"]
    change = [e for e in decisions[-1].events if e.kind == "behavior_change"][0]
    assert (change.data["from"], change.data["to"], change.data["primitive"]) == ("leading", "waiting", "wait")
    calls = decisions[-1].calls
    decisions = [runner.step(_observe(pose, [0.55, 0.55]), DT) for _ in range(5)]
    speeds = [d.linear_mps for d in decisions]
    assert speeds[-1] == 0.0 and speeds == sorted(speeds, reverse=True)  # braking under the deceleration cap
    assert decisions[-1].status.active_primitive == "wait"
    assert decisions[-1].status.thresholds_crossed == ["group_lagging"]
    assert any(c.play for c in calls)  # waiting calls the group


def test_live_values_move_the_threshold():
    runner = _runner("leadership_test", wait_distance_m=0.6, react_after_s=0.0)
    runner.values["wait_distance_m"] = 1.0  # tuned while running
    for _ in range(5):
        runner.step(_observe([1.0, 1.0, np.pi / 4], [0.45, 0.45]), DT)  # 0.78 m
    assert runner.phase == "leading"
    runner.values["wait_distance_m"] = 0.7
    runner.step(_observe([1.0, 1.0, np.pi / 4], [0.45, 0.45]), DT)
    assert runner.phase == "waiting"


def test_fetch_ends_when_the_group_is_near():
    runner = _runner("leadership_test", group_near_m=0.4)
    runner.jump("fetching")
    pose = np.array([2.0, 2.0, np.pi / 4])
    decision = runner.step(_observe(pose, [1.0, 1.0]), DT)
    assert runner.phase == "fetching" and decision.status.active_primitive == "fetch"
    assert decision.angular_radps != 0.0  # turning back towards the group
    runner.step(_observe(pose, [1.7, 1.75]), DT)  # 0.39 m: near; fetch is done at this tick ...
    decision = runner.step(_observe(pose, [1.7, 1.75]), DT)  # ... and the next one leads again
    assert runner.phase == "leading"
    assert [e.data.get("to") for e in decision.events if e.kind == "behavior_change"] == ["leading"]
    assert any(not c.play for c in decision.calls)  # the call of the fetch stops with it


def test_rest_lasts_its_time_then_the_next_trial_heads_back_to_corner_a():
    runner = _runner("leadership_test", rest_s=2.0, trials=3)
    corner_b = [2.7, 2.7, np.pi / 4]
    decision = runner.step(_observe(corner_b, [2.5, 2.5]), DT)
    assert runner.phase == "resting" and "trial_end" in _kinds([decision])
    steps = 0
    while runner.phase == "resting":
        decision = runner.step(_observe(corner_b, [2.5, 2.5]), DT)
        assert decision.linear_mps == 0.0 or runner.phase != "resting"
        steps += 1
    assert steps == pytest.approx(2.0 / DT, abs=1)
    assert runner.trial == 2 and "trial_start" in [e.kind for e in decision.events]
    assert runner.point("goal") == pytest.approx([0.3, 0.3])  # back and forth


def test_the_last_trial_ends_the_session_and_stops_the_robot():
    runner = _runner("leadership_test", trials=1)
    decision = runner.step(_observe([2.7, 2.7, 0.0], [2.5, 2.5]), DT)
    assert not runner.running and runner.phase == "finished" and runner.trials_done == 1
    assert [e.kind for e in decision.events][-2:] == ["trial_end", "session_end"]
    assert runner.step(_observe([2.7, 2.7, 0.0], [2.5, 2.5]), DT).linear_mps == 0.0


def test_the_individual_test_ignores_the_chicks():
    def run(chicks):
        runner = _runner("individual_test", experiment_duration_s=20.0)
        rng = np.random.default_rng(5)
        pose, commands = np.array([1.5, 1.5, 0.0]), []
        for _ in range(150):
            if chicks:
                centre = rng.uniform(0.2, 2.8, 2)
                observation = _observe(pose, centre, count=int(rng.integers(1, 10)), dispersion=rng.uniform(0, 1),
                                       chick_positions_m=rng.uniform(0, 3, (5, 2)))
            else:
                observation = _observe(pose)
            decision = runner.step(observation, DT)
            commands.append((decision.linear_mps, decision.angular_radps, decision.status.phase))
            pose = pose + DT * np.array([decision.linear_mps * np.cos(pose[2]), decision.linear_mps * np.sin(pose[2]),
                                         decision.angular_radps])
        return commands

    with_chicks, without = run(True), run(False)
    assert with_chicks == without
    assert max(c[0] for c in without) == pytest.approx(0.08)


def test_the_individual_test_ends_after_its_duration_with_pattern_and_call():
    runner = _runner("individual_test", experiment_duration_s=1.0)
    decisions = [runner.step(_observe([1.5, 1.5, 0.0]), DT) for _ in range(12)]
    first = decisions[0]
    assert first.leds is not None and first.leds.pattern_name == "imprinting" and first.calls[0].play
    assert "session_end" in _kinds(decisions) and not runner.running
    (end,) = [e for d in decisions for e in d.events if e.kind == "trial_end"]
    assert end.data["completed"] == "true" and runner.trials_done == 1
    last = next(d for d in decisions if "session_end" in _kinds([d]))
    assert last.leds.intensity == 0.0 and [c.play for c in last.calls] == [False]  # dark and silent


def test_safety_stops_the_experiment_on_stale_pose_stale_tracking_and_a_chick_in_front():
    runner = _runner("leadership_test", react_after_s=100.0)
    pose = [1.0, 1.0, np.pi / 4]
    for _ in range(20):
        moving = runner.step(_observe(pose, [0.9, 0.9]), DT)
    assert moving.linear_mps > 0.05
    stale = _observe(pose, [0.9, 0.9])
    stale.tracking_age_s = 0.7
    decision = runner.step(stale, DT)
    assert (decision.linear_mps, decision.angular_radps) == (0.0, 0.0)
    assert decision.status.safety_reason == "tracking stale"
    assert [e.description for e in decision.events] == ["safety stop: tracking stale"]
    stale.tracking_age_s, stale.pose_age_s = 0.0, 0.7
    assert runner.step(stale, DT).status.safety_reason == "robot pose stale"
    ranges = np.full(IR_SENSOR_COUNT, np.inf)
    ranges[0] = 0.002
    decisions = [runner.step(_observe(pose, [0.9, 0.9], ir_ranges_m=ranges), DT) for _ in range(7)]
    assert decisions[0].status.safety_reason == "robot pose stale"  # held a moment after the pose came back
    assert decisions[-1].linear_mps == 0.0 and decisions[-1].status.safety_reason == "chick in front"
    decisions = [runner.step(_observe(pose, [0.9, 0.9]), DT) for _ in range(7)]
    assert "safety_clear" in _kinds(decisions) and not decisions[-1].status.safety_stop
    assert runner.step(_observe(pose, [0.9, 0.9]), DT, emergency_stop=True).linear_mps == 0.0


def test_the_acceleration_cap_holds_through_the_composition():
    runner = _runner("leadership_test", speed_mps=0.2, react_after_s=100.0)
    runner.values["max_linear_accel_mps2"] = 0.1
    speeds = [runner.step(_observe([1.0, 1.0, np.pi / 4], [0.9, 0.9]), DT).linear_mps for _ in range(30)]
    steps = np.diff([0.0] + speeds)
    assert np.all(steps <= 0.1 * DT + 1e-12) and speeds[-1] > 0.15


@pytest.mark.parametrize("document, message", [
    ({"states": {"a": {"transitions": [{"when": "at_gaol", "to": "a"}]}}}, "unknown name 'at_gaol'"),
    ({"states": {"a": {"transitions": [{"when": "distance_m > 1", "to": "a"}]}}}, "unknown measure 'distance_m'"),
    ({"states": {"a": {"do": [{"primitive": "wait", "speed": 1}]}}}, "wait has no parameter 'speed'"),
    ({"states": {"a": {"do": [{"primitive": "rest", "duration_s": "$rest_s"}]}}}, "'$rest_s' is not declared"),
    ({"states": {"a": {"transitions": [{"when": "always", "to": "b"}]}}}, "unknown state 'b'"),
    ({"states": {"a": {"do": ["fly"]}}}, "unknown primitive 'fly'"),
    ({"parameters": {"x": {"value": 5, "range": [0, 1]}}, "states": {"a": {}}}, "outside its range"),
])
def test_experiment_errors_name_the_place_and_the_fix(document, message):
    with pytest.raises(ExperimentError, match="bad.yaml") as error:
        Experiment.from_dict(document, "bad.yaml")
    assert message in str(error.value)


def _lead(imprinted_fraction, seconds, **values):
    experiment = _load("leadership_test")
    runner = ExperimentRunner(experiment, {**experiment.parameters, **values})
    arena = KinematicArena(chick_count=8, seed=1, population=ChickPopulation(imprinted_fraction=imprinted_fraction,
                                                                              avoiding_fraction=0.0))
    arena.robot.pose = np.array([0.3, 0.3, np.pi / 4])
    runner.start()
    events = []
    for _ in range(int(seconds / DT)):
        stats = group_statistics(arena.positions_m, arena.robot.pose[None, :2])
        decision = runner.step(Observation(
            pose=arena.robot.pose.copy(), pose_age_s=0.0, tracking_age_s=0.0, group_count=stats.count,
            group_centre_m=stats.centre_m, group_dispersion_m=stats.dispersion_m,
            robot_group_distance_m=float(stats.robot_group_distance_m[0])), DT)
        events += decision.events
        apply_decision(arena, decision, DT)
        if not runner.running:
            break
    return runner, events


def test_imprinted_chicks_are_led_through_every_trial_on_the_kinematic_arena():
    runner, events = _lead(1.0, 400.0, trials=3, rest_s=5.0)
    assert runner.trials_done == 3 and runner.phase == "finished"
    assert [e.data["completed"] for e in events if e.kind == "trial_end"] == ["true"] * 3


def test_with_mixed_chicks_the_robot_waits_and_fetches_on_the_kinematic_arena():
    _runner, events = _lead(0.5, 200.0, trials=1)
    targets = [e.data["to"] for e in events if e.kind == "behavior_change" and "to" in e.data]
    assert targets.count("waiting") >= 2 and targets.count("fetching") >= 1


def test_the_obstacle_avoidance_layer_takes_over_above_the_state_and_hands_back_after_its_hold():
    runner = _runner("leadership_test", react_after_s=100.0, avoid_distance_m=0.08)
    pose = [1.0, 1.0, np.pi / 4]
    ranges = np.full(IR_SENSOR_COUNT, np.inf)
    ranges[2] = 0.06  # 30 degrees to the left, beyond the safety stop distance
    decisions = [runner.step(_observe(pose, [0.9, 0.9], ir_ranges_m=ranges), DT) for _ in range(3)]
    assert decisions[-1].status.active_primitive == "obstacle_avoidance" and runner.phase == "leading"
    assert decisions[-1].angular_radps < 0  # turning right, away from it
    assert [e.data["active"] for e in decisions[0].events if "layer" in e.data] == ["true"]
    hold_ticks = int(round(runner.experiment.layers[0].hold_s / DT))
    decisions = [runner.step(_observe(pose, [0.9, 0.9]), DT) for _ in range(hold_ticks + 2)]
    primitives = [d.status.active_primitive for d in decisions]
    assert primitives[:hold_ticks - 1] == ["obstacle_avoidance"] * (hold_ticks - 1)
    assert primitives[-1] == "goal_following"
    assert [e.data["active"] for d in decisions for e in d.events if "layer" in e.data] == ["false"]


def test_the_robot_creeps_near_a_chick_ahead():
    runner = _runner("leadership_test", react_after_s=100.0)
    pose = [1.0, 1.0, np.pi / 4]
    for _ in range(20):
        free = runner.step(_observe(pose, [0.9, 0.9]), DT).linear_mps
    ranges = np.full(IR_SENSOR_COUNT, np.inf)
    ranges[23] = 0.0125  # half-way into the slow-down zone (0.005 to 0.02 m), 15 degrees to the right
    near = runner.step(_observe(pose, [0.9, 0.9], ir_ranges_m=ranges), DT)
    assert free == pytest.approx(0.08) and near.linear_mps == pytest.approx(0.04)  # half the speed
    assert not near.status.safety_stop


def test_the_following_measure_finds_the_group_lag_behind_the_robot(tmp_path):
    from poulbot.analysis.leadership import leadership_from_series, plot_diagonal

    times = np.arange(0.0, 120.0, 0.1)
    along = 1.5 + 1.2 * np.sin(2 * np.pi * times / 60.0)  # back and forth on the diagonal
    robot = np.column_stack([along, along])
    delayed = 1.5 + 1.2 * np.sin(2 * np.pi * (times - 4.0) / 60.0)
    group = np.column_stack([delayed, delayed])
    result = leadership_from_series(times, robot, group)
    assert result.lag_s == pytest.approx(4.0, abs=0.15) and result.lag_correlation > 0.99
    assert result.correlation < 0.999
    unrelated = leadership_from_series(times, robot, np.random.default_rng(1).uniform(0, 3, (len(times), 2)))
    assert abs(unrelated.correlation) < 0.2
    assert plot_diagonal(result, tmp_path / "diagonal.png").stat().st_size > 1000
