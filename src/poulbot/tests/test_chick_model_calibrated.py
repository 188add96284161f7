"""The chick model's calibrated behaviour (issue 24; the `lab` and `hard` presets): graded imprinting, walking bouts
and pauses, isolation distress, freezing after release, slow waking. Off by default, and turning it on leaves the
other individual draws as they were."""
import dataclasses

import numpy as np
import pytest

from poulbot.sim.chick_model import IMPRINTED, ChickModel, ChickPopulation, RobotCues
from poulbot.sim.presets import PRESETS, preset_population
from poulbot.sim.scenario import scenario_from_dict

QUIET = dict(sleep_probability_per_s=0.0, heading_noise_rad=0.0)


def _run(model: ChickModel, robot_xy, seconds: float, dt: float = 0.1, robot_velocity=(0.0, 0.0)):
    """Desired speeds (steps, N) with the chicks held where they are (what the model asks, step by step)."""
    pos = model.initial_positions()
    speeds = []
    for _ in range(int(round(seconds / dt))):
        desired = model.update(dt, pos, np.zeros_like(pos), RobotCues.single(robot_xy, robot_velocity))
        speeds.append(np.linalg.norm(desired, axis=1))
    return np.array(speeds)


def test_the_default_population_has_none_of_it_and_turning_it_on_keeps_the_other_draws():
    default = ChickModel(30, seed=4)
    assert not default._calibrated and np.all(default.imprinting_strength == 1.0)
    calibrated = ChickModel(30, seed=4, population=preset_population("lab"))
    assert calibrated._calibrated
    for name in ("classes", "home_m", "max_speed_mps", "handedness"):
        np.testing.assert_array_equal(getattr(default, name), getattr(calibrated, name))
    # graded imprinting: a spread of strengths of mean ~1
    strength = calibrated.imprinting_strength
    assert 0.15 < np.std(strength) < 0.6 and abs(np.mean(strength) - 1) < 0.2


def test_walking_chicks_pause_for_about_their_share_of_the_time():
    population = ChickPopulation(imprinted_fraction=1.0, avoiding_fraction=0.0, move_bout_s=4.0, pause_s=2.0,
                                 **QUIET)
    model = ChickModel(40, seed=1, population=population, release_m=(0.5, 0.5))
    # the robot 1 m away (within reach of no distress: distress is off), still: they walk to it in bouts
    speeds = _run(model, (1.5, 0.5), 60.0)
    paused = np.mean(speeds < 1e-3)
    assert 0.2 < paused < 0.45   # 2 / (4 + 2) = 0.33 of the time
    never = _run(ChickModel(40, seed=1, population=dataclasses.replace(population, pause_s=0.0),
                            release_m=(0.5, 0.5)), (1.5, 0.5), 60.0)
    assert np.mean(never < 1e-3) < 0.05


def test_isolated_chicks_are_distressed_walk_faster_and_do_not_pause():
    population = ChickPopulation(imprinted_fraction=0.0, avoiding_fraction=0.0, move_bout_s=4.0, pause_s=4.0,
                                 distress_speed_gain=0.5, isolation_distance_m=0.6, **QUIET)
    alone = ChickModel(1, seed=3, population=population, release_m=(1.5, 1.5))
    _run(alone, (2.8, 2.8), 30.0)
    assert alone.distressed.all()
    assert np.mean(_run(alone, (2.8, 2.8), 30.0) < 1e-3) < np.mean(
        _run(ChickModel(1, seed=3, population=dataclasses.replace(population, distress_speed_gain=0.0),
                        release_m=(1.5, 1.5)), (2.8, 2.8), 60.0) < 1e-3)
    together = ChickModel(6, seed=3, population=population, release_m=(1.5, 1.5))
    _run(together, (2.8, 2.8), 5.0)
    assert not together.distressed.any()      # mates within 0.6 m


def test_chicks_freeze_after_release_then_move():
    population = ChickPopulation(imprinted_fraction=1.0, avoiding_fraction=0.0, freeze_s=20.0, freeze_synchrony=1.0,
                                 **QUIET)
    model = ChickModel(10, seed=2, population=population, release_m=(0.5, 0.5))
    first_freeze = float(model.freeze_until_s.min())
    assert np.allclose(model.freeze_until_s, first_freeze)   # fully synchronous: one time for the group
    speeds = _run(model, (2.0, 2.0), first_freeze + 5.0)
    frozen_steps = int(first_freeze / 0.1) - 1
    assert np.all(speeds[:frozen_steps] < 1e-3)              # nothing but the walls and mates would move them
    assert np.all(speeds[-5:] > 0.02)                        # then they head for the robot


@pytest.mark.parametrize("latency_s, woken_within_s", [(0.0, 0.2), (20.0, None)])
def test_a_sleeping_chick_wakes_at_once_or_after_its_latency(latency_s, woken_within_s):
    population = ChickPopulation(wake_latency_s=latency_s, **QUIET)
    model = ChickModel(20, seed=5, population=population, classes=np.full(20, IMPRINTED), release_m=(1.0, 1.0))
    model.sleeping[:] = True
    pos = model.initial_positions()
    awake_at = np.full(20, np.inf)
    for k in range(100):   # the robot drives off: it disturbs them
        model.update(0.1, pos, np.zeros_like(pos), RobotCues.single((1.0, 1.3), (0.1, 0.0)))
        awake_at[(awake_at == np.inf) & ~model.sleeping] = (k + 1) * 0.1
    if woken_within_s is not None:
        assert np.all(awake_at <= woken_within_s)
    else:   # exponential with a 20 s mean: over 10 s about 40 % wake, some straight away, not all
        assert 0.15 < np.mean(np.isfinite(awake_at)) < 0.7


def test_a_scenario_on_lab_gets_the_lab_chicks_and_its_own_population_keys_win():
    document = {"scenario": {"name": "t", "chicks": {"count": 4, "population": {"pause_s": 1.0}}}}
    lab = scenario_from_dict(document, preset="lab")
    assert lab.population.move_bout_s == tuple(PRESETS["lab"]["population"]["move_bout_s"])
    assert lab.population.pause_s == 1.0
    easy = scenario_from_dict({"scenario": {"name": "t"}}, preset="easy")
    assert easy.population == ChickPopulation()


def test_bad_synchrony_is_refused_naming_its_range():
    with pytest.raises(ValueError, match="freeze_synchrony"):
        ChickPopulation(freeze_synchrony=1.5)
