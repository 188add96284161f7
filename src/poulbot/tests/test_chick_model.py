"""Chick behavioural model: the three classes of the paper (imprinted follow, non-imprinted stay and sleep, avoiding
run along the walls away from the robot), cohesion against leadership, repulsion, walls, speed caps, determinism,
and the edge cases the simulators rely on.

Behaviour is checked by integrating the desired velocities with a first-order velocity response (as the kinematic
arena does) for some simulated seconds."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from poulbot.arena import Arena
from poulbot.behavior.random_walk import RandomWalk
from poulbot.chicks import AVOIDING, CLASS_CODES, CLASS_CODES_BY_NAME, CLASS_NAMES, IMPRINTED, NON_IMPRINTED
from poulbot.sim import kinematic_arena
from poulbot.sim.chick_model import ACTIVITIES, ChickModel, ChickPopulation, PerClass, RobotCues
from poulbot.sim.diff_drive import DiffDriveBase

ARENA = Arena()
NO_SLEEP = ChickPopulation(sleep_probability_per_s=0.0)


def _classes(*groups: tuple[int, int]) -> np.ndarray:
    return np.concatenate([np.full(count, code) for code, count in groups]).astype(int)


def _still(xy, calling=False, pattern=0.0):
    return lambda t: RobotCues.single(xy, (0.0, 0.0), calling, pattern)


def _loop(centre=(1.5, 1.5), radius=0.8, speed=0.08, calling=False, pattern=0.0):
    """A robot driving round a circle at the paper's 8 cm/s."""
    centre, rate = np.asarray(centre, dtype=float), speed / radius

    def cues(t):
        a = rate * t
        return RobotCues.single(centre + radius * np.array([np.cos(a), np.sin(a)]),
                                speed * np.array([-np.sin(a), np.cos(a)]), calling, pattern)
    return cues


def _simulate(model, seconds, robot=None, dt=0.1, positions=None):
    """Integrate with a first-order velocity response (time constant 0.25 s); return per-step positions (T, N, 2),
    robot positions (T, M, 2), sleeping flags (T, N) and desired velocities (T, N, 2)."""
    pos = model.initial_positions() if positions is None else np.array(positions, dtype=float)
    vel = np.zeros_like(pos)
    out = {"pos": [], "robots": [], "sleeping": [], "desired": []}
    for k in range(int(round(seconds / dt))):
        cues = robot(k * dt) if robot is not None else RobotCues.none()
        desired = model.update(dt, pos, vel, cues)
        vel += (desired - vel) * min(1.0, 4.0 * dt)
        pos = ARENA.clip(pos + vel * dt, 0.03)
        for key, value in (("pos", pos), ("robots", cues.positions_m), ("sleeping", model.sleeping),
                           ("desired", desired)):
            out[key].append(value.copy())
    return {key: np.array(value) for key, value in out.items()}


def _pairwise_min(points):
    d = np.linalg.norm(points[:, None] - points[None], axis=2)
    d[np.eye(len(points), dtype=bool)] = np.inf
    return d.min()


# ------------------------------------------------------------------ interface and population


def test_class_codes_are_those_of_the_ground_truth_message():
    msg = Path(__file__).resolve().parents[3] / "poulbot_msgs" / "msg" / "GroundTruthAgent.msg"
    codes = dict(re.findall(r"uint8 CLASS_(\w+) = (\d+)", msg.read_text()))
    assert (IMPRINTED, NON_IMPRINTED, AVOIDING) == (int(codes["IMPRINTED"]), int(codes["NON_IMPRINTED"]),
                                                    int(codes["AVOIDING"]))
    assert kinematic_arena.IMPRINTED is IMPRINTED and kinematic_arena.ChickPopulation is ChickPopulation
    assert set(CLASS_NAMES) == set(CLASS_CODES) and codes.get("NONE") == "0"  # 0 (robots) names no class
    assert all(CLASS_CODES_BY_NAME[CLASS_NAMES[code]] == code for code in CLASS_CODES)


def test_class_fractions_follow_the_population():
    big = ChickModel(4000, seed=3)
    assert abs(np.mean(big.classes == IMPRINTED) - 0.6) < 0.01
    assert abs(np.mean(big.classes == AVOIDING) - 0.15) < 0.01
    # Small groups too: each class count within one chick of its share, whatever the seed, in a random order.
    for count in (5, 8, 13):
        for seed in range(20):
            model = ChickModel(count, seed=seed, population=ChickPopulation(imprinted_fraction=0.5,
                                                                            avoiding_fraction=0.2))
            for code, share in ((IMPRINTED, 0.5), (AVOIDING, 0.2), (NON_IMPRINTED, 0.3)):
                assert abs(np.sum(model.classes == code) - share * count) < 1.0
    orders = {tuple(ChickModel(8, seed=s).classes) for s in range(10)}
    assert len(orders) > 3


def test_explicit_classes_are_used_as_is_and_checked():
    given = np.array([AVOIDING, AVOIDING, NON_IMPRINTED, IMPRINTED, AVOIDING])
    model = ChickModel(5, seed=1, classes=given)
    assert_array_equal(model.classes, given)
    given[0] = IMPRINTED  # the model keeps its own copy
    assert model.classes[0] == AVOIDING
    # The individuals' traits follow the given classes (avoiders hug walls, imprinted ones do not).
    assert np.all(model.wall_affinity[model.classes == AVOIDING] > 0.5)
    assert np.all(model.wall_affinity[model.classes != AVOIDING] == 0.0)
    with pytest.raises(ValueError):
        ChickModel(3, classes=np.array([IMPRINTED, 4, AVOIDING]))
    with pytest.raises(ValueError):
        ChickModel(3, classes=np.array([IMPRINTED, AVOIDING]))
    with pytest.raises(ValueError):
        ChickPopulation(imprinted_fraction=0.8, avoiding_fraction=0.3)
    with pytest.raises(ValueError):
        ChickPopulation(preferred_speed_mps=(0.1, 0.2))


def test_individual_parameters_vary_around_their_class_means():
    model = ChickModel(3000, seed=2)
    p = model.population
    for name, mean in (("preferred_speed_mps", p.preferred_speed_mps), ("comfort_distance_m", p.comfort_distance_m),
                       ("cohesion_gain", p.cohesion_gain)):
        values = getattr(model, name)
        assert values.shape == (3000,)
        for code, class_mean in zip((IMPRINTED, NON_IMPRINTED, AVOIDING), mean):
            chosen = values[model.classes == code]
            assert chosen.std() > 0.05 * class_mean  # individuals differ...
            assert abs(np.median(chosen) / class_mean - 1.0) < 0.1  # ...around the class mean
    assert np.all(model.max_speed_mps <= p.max_speed_mps)
    assert np.all(model.preferred_speed_mps < model.max_speed_mps)
    # A scalar applies to every class.
    assert np.all(ChickModel(50, seed=0, population=ChickPopulation(wall_affinity=0.0)).wall_affinity == 0.0)


@pytest.mark.parametrize("count,release", [(20, (0.4, 0.4)), (50, (1.5, 1.5)), (12, (0.05, 0.05))])
def test_release_positions_are_inside_around_the_release_point_and_apart(count, release):
    model = ChickModel(count, seed=4, release_m=release)
    start = model.initial_positions()
    assert start.shape == (count, 2)
    assert_array_equal(start, model.home_m)
    assert np.all(ARENA.contains(start, margin_m=0.03))
    assert np.linalg.norm(start - release, axis=1).max() < 0.5
    assert _pairwise_min(start) >= 0.05
    # Not a fixed pattern: another seed releases them elsewhere around the same point.
    assert not np.allclose(start, ChickModel(count, seed=5, release_m=release).initial_positions())


def test_same_seed_and_inputs_give_identical_outputs_and_another_seed_does_not():
    def run(seed):
        model = ChickModel(15, seed=seed)
        return model, _simulate(model, 30.0, _loop(calling=True, pattern=0.7), dt=0.05)

    (m1, a), (m2, b) = run(11), run(11)
    assert_array_equal(m1.classes, m2.classes)
    for key in a:
        assert_array_equal(a[key], b[key])
    assert m1.activities() == m2.activities()
    assert np.abs(a["pos"][-1] - a["pos"][0]).max() > 0.3  # it did move: not two frozen states
    _, c = run(12)
    assert not np.allclose(a["pos"][-1], c["pos"][-1])


# ------------------------------------------------------------------ the three classes


@pytest.mark.parametrize("seed", [0, 1])
def test_imprinted_follow_a_moving_robot_while_avoiders_keep_far_from_it(seed):
    # The paper's individual test: the robot random-walks at 8 cm/s, shows its pattern and calls.
    classes = _classes((IMPRINTED, 6), (AVOIDING, 4), (NON_IMPRINTED, 2))
    model = ChickModel(len(classes), seed=seed, classes=classes, release_m=(0.5, 0.5))
    walk, base = RandomWalk(seed=seed), DiffDriveBase(pose=np.array([0.8, 0.8, 0.8]))

    def robot(t):
        base.command(*walk.update(base.pose, 0.1))
        base.step(0.1)
        heading, speed = base.pose[2], base.velocity[0]
        return RobotCues.single(base.pose[:2], speed * np.array([np.cos(heading), np.sin(heading)]), True, 1.0)

    run = _simulate(model, 90.0, robot)
    distance = np.linalg.norm(run["pos"] - run["robots"][:, :1, :], axis=2)[-300:]  # the last 30 s
    imprinted, avoiding = classes == IMPRINTED, classes == AVOIDING
    assert distance[:, imprinted].mean(axis=0).max() < 0.45          # every imprinted chick follows closely
    assert distance[:, imprinted].mean() > 0.15                       # at a distance, not on the robot
    assert distance[:, avoiding].mean(axis=0).min() > 1.2            # every avoider keeps far away
    assert distance[:, avoiding].mean() > 4 * distance[:, imprinted].mean()
    # The imprinted chicks moved with the robot (it covered metres), they did not wait for it to come by.
    assert np.linalg.norm(np.diff(run["pos"][:, imprinted], axis=0), axis=2).sum(axis=0).min() > 3.0
    assert {model.activities()[i] for i in np.flatnonzero(imprinted)} <= {"following", "resting"}
    assert "following" in model.activities()


@pytest.mark.parametrize("cue", [dict(calling=True), dict(pattern=1.0)])
def test_a_calling_robot_or_its_pattern_attracts_imprinted_chicks_faster(cue):
    goal = np.array([2.5, 2.5])
    gained = {}
    for label, kwargs in (("silent", {}), ("cue", cue)):
        model = ChickModel(6, seed=3, classes=np.full(6, IMPRINTED))
        start = np.linalg.norm(model.initial_positions() - goal, axis=1)
        end = np.linalg.norm(_simulate(model, 5.0, _still(goal, **kwargs))["pos"][-1] - goal, axis=1)
        gained[label] = start - end
    assert np.all(gained["silent"] > 0.3)  # a silent, dark robot still attracts them...
    assert np.all(gained["cue"] > gained["silent"])  # ...a calling or flashing one, more
    assert gained["cue"].mean() > 1.2 * gained["silent"].mean()


def test_non_imprinted_chicks_ignore_calls_and_patterns():
    runs = [_simulate(ChickModel(6, seed=5, classes=np.full(6, NON_IMPRINTED)), 20.0, _still((1.2, 1.2), *cue))
            for cue in ((False, 0.0), (True, 1.0))]
    assert_array_equal(runs[0]["pos"], runs[1]["pos"])


def test_imprinted_chicks_keep_a_comfort_distance_and_do_not_climb_on_the_robot():
    goal = np.array([2.0, 1.6])
    model = ChickModel(10, seed=6, classes=np.full(10, IMPRINTED), population=NO_SLEEP)
    run = _simulate(model, 30.0, _still(goal))
    distance = np.linalg.norm(run["pos"] - goal, axis=2)
    contact = model.population.robot_radius_m + model.population.body_radius_m
    assert distance.min() > contact  # never on the robot's body, even when arriving at speed
    assert np.all(distance[-1] < 0.45)
    # Each stops near its own comfort distance (the ring is shared: mates jostle some a little in or out).
    assert np.median(np.abs(distance[-1] - model.comfort_distance_m)) < 0.04
    assert np.all(distance[-1] > model.comfort_distance_m - 0.1)
    # Arrived: standing (bar some jostling), not pushing on.
    assert np.all(np.linalg.norm(run["desired"][-50:], axis=2).mean(axis=0) < 0.03)


@pytest.mark.parametrize("seed", [0, 5])
def test_avoiders_run_to_the_walls_and_away_from_the_robot(seed):
    robot_xy = np.array([2.2, 1.8])
    model = ChickModel(10, seed=seed, classes=np.full(10, AVOIDING), release_m=(1.5, 1.5))
    assert np.all(ARENA.wall_distance(model.initial_positions()) > 1.0)
    run = _simulate(model, 25.0, _still(robot_xy))
    end = run["pos"][-1]
    assert np.all(ARENA.wall_distance(end) < 0.1)
    assert np.linalg.norm(end - robot_xy, axis=1).min() > 1.0
    assert np.linalg.norm(end - robot_xy, axis=1).mean() > 1.6
    assert _pairwise_min(end) > 0.05  # they share the walls, they do not pile up


def test_a_cornered_avoider_runs_along_the_wall_away_from_an_approaching_robot():
    model = ChickModel(1, seed=2, classes=np.array([AVOIDING]), population=ChickPopulation(heading_noise_rad=0.0))
    here = np.array([[0.05, 1.5]])
    far = model.update(0.1, here, np.zeros((1, 2)), RobotCues.single((2.5, 1.5)))[0]
    close = model.update(0.1, here, np.zeros((1, 2)), RobotCues.single((0.35, 1.6), (-0.1, 0.0)))[0]
    assert np.linalg.norm(close) > 1.5 * np.linalg.norm(far)
    assert np.linalg.norm(close) > model.preferred_speed_mps[0]
    assert abs(close[1]) > 2 * abs(close[0])   # along the wall...
    assert close[1] < 0 and close[0] <= 0.05   # ...away from the robot (which is a little higher up), not inwards


def test_non_imprinted_stay_within_their_exploration_radius_and_some_sleep():
    model = ChickModel(10, seed=1, classes=np.full(10, NON_IMPRINTED), release_m=(0.6, 0.6))
    run = _simulate(model, 300.0, _loop(centre=(2.0, 2.0), radius=0.6))
    displacement = np.linalg.norm(run["pos"] - model.home_m, axis=2)
    assert np.all(displacement.max(axis=0) < model.exploration_radius_m + 0.1)
    assert np.all(displacement.max(axis=0) > 0.5 * model.exploration_radius_m)  # they do explore, a little
    sleeping = run["sleeping"]
    assert sleeping.any(axis=0).sum() >= 3                 # several slept at some point...
    assert 0.02 < sleeping.mean() < 0.6                     # ...some of the time, not all of it
    assert np.any(sleeping[:-1] & ~sleeping[1:])            # bouts end
    # A sleeper does not move and wants no speed.
    asleep_both = sleeping[1:] & sleeping[:-1]
    moved = np.linalg.norm(np.diff(run["pos"], axis=0), axis=2)
    assert moved[asleep_both].max() < 0.005
    assert np.all(run["desired"][sleeping] == 0.0)


def test_an_imprinted_chick_may_doze_by_a_still_robot_and_wakes_when_it_moves_or_calls():
    model = ChickModel(6, seed=1, classes=np.full(6, IMPRINTED), release_m=(1.2, 1.2),
                       population=ChickPopulation(sleep_probability_per_s=PerClass(0.2, 0.0, 0.0)))
    goal = np.array([1.5, 1.5])

    def robot(t):
        if t < 30:
            return RobotCues.single(goal)
        if t < 45:
            return RobotCues.single(goal + [0.08 * (t - 30), 0.0], (0.08, 0.0))
        return RobotCues.single(goal + [1.2, 0.0], calling=True)

    asleep = _simulate(model, 60.0, robot)["sleeping"].sum(axis=1)
    assert asleep[200:300].max() >= 3     # dozing next to the still, silent robot
    assert asleep[310:].max() == 0        # awake and following once it drives off, and while it calls


def test_only_the_robot_wakes_a_disturbed_non_imprinted_sleeper():
    model = ChickModel(1, seed=0, classes=np.array([NON_IMPRINTED]), population=NO_SLEEP)
    here, still = model.initial_positions(), np.zeros((1, 2))
    model.sleeping[0] = True  # put to sleep from outside (as a simulator or a test may): it gets a bout
    for _ in range(10):
        assert np.all(model.update(0.1, here, still, RobotCues.single((2.0, 2.0))) == 0.0)
    assert model.sleeping[0] and model.activities() == ["sleeping"]
    desired = model.update(0.1, here, still, RobotCues.single(here[0] + [0.15, 0.0]))
    assert not model.sleeping[0] and desired[0, 0] < -0.05  # woken by the robot at its side, stepping aside


# ------------------------------------------------------------------ group effects


def test_cohesion_competes_with_the_robots_leadership():
    # Two imprinted chicks among six non-imprinted ones, the robot 1.8 m away: their mates hold them back. The same
    # seed draws the same individuals; only the cohesion gains differ.
    classes = _classes((IMPRINTED, 2), (NON_IMPRINTED, 6))
    arrival, settled = {}, {}
    for label, gain in (("cohesive", PerClass(0.5, 0.3, 0.15)), ("asocial", 0.0)):
        model = ChickModel(8, seed=2, classes=classes, population=ChickPopulation(cohesion_gain=gain,
                                                                                sleep_probability_per_s=0.0))
        distance = np.linalg.norm(_simulate(model, 40.0, _still((1.7, 1.7)))["pos"][:, :2] - [1.7, 1.7], axis=2)
        arrival[label] = np.argmax(distance.mean(axis=1) < 0.4) * 0.1
        settled[label] = distance[-100:].mean()
    assert arrival["cohesive"] > 1.1 * arrival["asocial"]      # slower to leave the group...
    assert settled["cohesive"] > settled["asocial"] + 0.015    # ...and held a little farther from the robot
    assert 0 < arrival["cohesive"] < 20.0 and settled["cohesive"] < 0.45  # but the robot still leads them


@pytest.mark.parametrize("seed", [0, 1])
def test_with_no_robot_imprinted_chicks_group_and_explore(seed):
    spread = {}
    for label, gain in (("cohesive", PerClass(0.5, 0.3, 0.15)), ("asocial", 0.0)):
        model = ChickModel(8, seed=seed, classes=np.full(8, IMPRINTED), population=ChickPopulation(cohesion_gain=gain))
        run = _simulate(model, 60.0)
        last = run["pos"][-100:]
        spread[label] = np.linalg.norm(last - last.mean(axis=1, keepdims=True), axis=2).mean()
        if label == "cohesive":
            assert np.linalg.norm(np.diff(run["pos"], axis=0), axis=2).sum(axis=0).min() > 0.3  # they explore
            assert set(model.activities()) <= {"exploring", "grouping", "resting", "sleeping"}
    assert spread["cohesive"] < 0.25
    assert spread["cohesive"] < 0.9 * spread["asocial"]


@pytest.mark.parametrize("seed", [0, 1])
def test_repulsion_keeps_chicks_apart(seed):
    goal = (1.6, 1.4)
    closest = {}
    for label, personal in (("repelled", 0.07), ("ghosts", 0.0)):
        model = ChickModel(20, seed=seed, classes=np.full(20, IMPRINTED),
                           population=ChickPopulation(personal_distance_m=personal, sleep_probability_per_s=0.0))
        run = _simulate(model, 30.0, _still(goal))
        closest[label] = min(_pairwise_min(frame) for frame in run["pos"][-100:])
    assert closest["repelled"] > 0.05   # a body across (6 cm), bar a little squeezing
    assert closest["ghosts"] < 0.02     # without it the crowd at the robot would overlap


def test_coincident_chicks_part():
    model = ChickModel(3, seed=0, classes=np.full(3, NON_IMPRINTED), population=NO_SLEEP)
    run = _simulate(model, 3.0, None, positions=np.full((3, 2), 1.5))
    assert _pairwise_min(run["pos"][-1]) > 0.05


# ------------------------------------------------------------------ limits and edge cases


def test_desired_speeds_never_exceed_each_chicks_maximum():
    rng = np.random.default_rng(0)
    model = ChickModel(40, seed=7, population=ChickPopulation(sleep_probability_per_s=0.0))
    cap = model.max_speed_mps
    for _ in range(100):
        # Hostile inputs: chicks piled up, on the robots, outside the walls; fast, calling, flashing robots.
        positions = rng.uniform(-0.05, 3.05, (40, 2))
        positions[:10] = positions[0] + rng.normal(0, 0.005, (10, 2))
        robots = RobotCues(rng.uniform(0, 3, (3, 2)), rng.normal(0, 0.3, (3, 2)), rng.random(3) < 0.5,
                           rng.random(3))
        robots.positions_m[0] = positions[20]
        desired = model.update(0.05, positions, rng.normal(0, 0.3, (40, 2)), robots)
        assert np.all(np.isfinite(desired))
        assert np.all(np.linalg.norm(desired, axis=1) <= cap + 1e-12)
    assert np.all(cap <= model.population.max_speed_mps)


def test_chicks_stay_inside_the_arena_and_never_head_into_a_wall_they_touch():
    model = ChickModel(30, seed=8, population=ChickPopulation(max_speed_mps=0.6, top_speed_mps=0.6))
    assert set(model.classes.tolist()) == {IMPRINTED, NON_IMPRINTED, AVOIDING}
    pos, vel = model.initial_positions(), np.zeros((30, 2))
    for k in range(600):
        # A robot sweeping the arena's edges, then crossing it.
        t = k * 0.05
        xy = np.array([0.15 + 2.7 * (0.5 + 0.5 * np.sin(0.3 * t)), 0.15 if t < 15 else 0.15 + 0.1 * (t - 15)])
        desired = model.update(0.05, pos, vel, RobotCues.single(xy, (0.3, 0.0), calling=True))
        touching_low, touching_high = pos <= 0.03, pos >= ARENA.size_m - 0.03
        assert np.all(desired[touching_low] >= 0.0) and np.all(desired[touching_high] <= 0.0)
        vel += (desired - vel) * 0.2
        pos = pos + vel * 0.05  # no clipping here: the model alone keeps them in
        assert np.all(ARENA.contains(pos, margin_m=0.0))


@pytest.mark.parametrize("count", [0, 1])
@pytest.mark.parametrize("robots", [0, 1, 2])
def test_zero_or_one_chick_and_zero_to_two_robots(count, robots):
    for classes in ([None] if count == 0 else [np.array([c]) for c in (IMPRINTED, NON_IMPRINTED, AVOIDING)]):
        model = ChickModel(count, seed=0, classes=classes)
        cues = RobotCues(np.tile([[1.0, 1.0]], (robots, 1)) + np.arange(robots)[:, None], np.zeros((robots, 2)),
                         np.ones(robots, bool), np.ones(robots))
        pos, vel = model.initial_positions(), np.zeros((count, 2))
        for _ in range(50):
            desired = model.update(0.1, pos, vel, cues)
            assert desired.shape == (count, 2) and np.all(np.isfinite(desired))
            vel, pos = desired, pos + desired * 0.1
        assert len(model.activities()) == count and set(model.activities()) <= set(ACTIVITIES)
        assert model.update(0.0, pos, vel, cues).shape == (count, 2)
        if count:
            assert np.linalg.norm(pos - model.home_m) > 0.0 or classes[0] == NON_IMPRINTED
    assert len(RobotCues.none()) == 0
    with pytest.raises(ValueError):
        ChickModel(1).update(-0.1, np.zeros((1, 2)), np.zeros((1, 2)), RobotCues.none())


def test_an_imprinted_chick_heads_for_the_calling_robot_of_two():
    model = ChickModel(1, seed=0, classes=np.array([IMPRINTED]), population=ChickPopulation(heading_noise_rad=0.0))
    here = np.array([[1.5, 1.0]])
    robots = RobotCues(np.array([[0.7, 1.0], [2.3, 1.0]]), np.zeros((2, 2)), np.array([False, True]), np.zeros(2))
    desired = model.update(0.1, here, np.zeros((1, 2)), robots)[0]
    assert desired[0] > 0.05 and abs(desired[1]) < 0.5 * desired[0]
    robots.calling[:] = [True, False]
    assert model.update(0.1, here, np.zeros((1, 2)), robots)[0, 0] < -0.05


def test_activities_name_what_each_chick_does():
    model = ChickModel(9, seed=0, classes=_classes((IMPRINTED, 3), (NON_IMPRINTED, 3), (AVOIDING, 3)))
    assert model.activities() == ["following"] * 3 + ["exploring"] * 3 + ["fleeing"] * 3
    _simulate(model, 10.0, _loop(centre=(0.9, 0.9), radius=0.4, speed=0.1))
    names = model.activities()
    assert names[:3] == ["following"] * 3
    assert set(names[3:6]) <= {"exploring", "resting", "grouping", "sleeping"}
    assert set(names[6:]) <= {"fleeing", "resting"} and "fleeing" in names[6:]
    model.sleeping[4] = True
    assert model.activities()[4] == "sleeping"


def test_the_kinematic_arena_runs_this_model_and_passes_on_the_robots_call():
    assert_array_equal(kinematic_arena.KinematicArena(chick_count=12, seed=4).classes,
                       ChickModel(12, seed=4).classes)
    ends = {}
    for calling in (False, True):
        sim = kinematic_arena.KinematicArena(chick_count=6, seed=4, robot_calling=calling,
                                             population=ChickPopulation(imprinted_fraction=1.0, avoiding_fraction=0.0),
                                             robot=DiffDriveBase(pose=np.array([2.4, 2.4, 0.0])))
        for _ in range(40):
            sim.step(0.1)
        ends[calling] = np.linalg.norm(sim.positions_m - [2.4, 2.4], axis=1).mean()
    assert ends[True] < ends[False] - 0.1
