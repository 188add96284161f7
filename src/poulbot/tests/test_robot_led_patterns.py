"""Spatial and moving LED patterns (poulbot.robot.led_patterns): per-ring and per-LED colours, sectors, rotation
with its direction, blink; the colours at a time; refusals naming file, key and range; the per-ring commands the
bridge sends, which the robot program turns the same way (LED i shows what LED i - shift had)."""
from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from poulbot.robot.aseba_table import load_table
from poulbot.robot.body import LED_RING_COUNT, LEDS_PER_RING
from poulbot.robot.commands import CommandError
from poulbot.robot.led_patterns import (
    LedPatternError,
    check_ring_blinks,
    check_ring_rotations,
    pattern_from_dict,
    pattern_from_message,
    patterns_from_dict,
)

RED, GREEN, BLUE = [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]


def _lit(colours: np.ndarray, ring: int, channel: int) -> list[int]:
    return np.flatnonzero(colours.reshape(LED_RING_COUNT, LEDS_PER_RING, 3)[ring, :, channel] > 0).tolist()


def test_rings_sectors_and_single_leds_are_painted_in_order():
    pattern = pattern_from_dict("p", {
        "colour": [0.1, 0.1, 0.1],
        "rings": {2: {"colour": BLUE}},
        "sectors": [{"from_deg": -45, "to_deg": 45, "colour": RED, "rings": [0, 1]}],
        "leds": [{"ring": 0, "led": 12, "colour": GREEN}]})
    colours = pattern.colours_at(0.0)
    assert colours.shape == (LED_RING_COUNT * LEDS_PER_RING, 3)
    # 15 degrees per LED: -45..45 is LEDs 21, 22, 23, 0, 1, 2, 3 (LED 0 forward, counter-clockwise).
    assert _lit(colours - 0.1, 0, 0) == [0, 1, 2, 3, 21, 22, 23]
    assert _lit(colours - 0.1, 1, 0) == [0, 1, 2, 3, 21, 22, 23]
    assert colours[12].tolist() == GREEN and colours[13].tolist() == [0.1, 0.1, 0.1]
    assert (colours[48:] == BLUE).all()
    assert not pattern.moving


@pytest.mark.parametrize("direction, sign", [("counter_clockwise", 1), ("clockwise", -1)])
def test_rotation_turns_the_ring_at_its_speed_and_direction(direction, sign):
    pattern = pattern_from_dict("spin", {"leds": [{"ring": 1, "led": 0, "colour": RED}],
                                         "rings": {1: {"rotation": {"speed_rps": 0.5, "direction": direction}}}})
    step_s = 1.0 / (0.5 * LEDS_PER_RING)  # one LED every 1/12 s
    for steps in (0, 1, 5, 24, 30):
        colours = pattern.colours_at(steps * step_s + 1e-6)
        assert _lit(colours, 1, 0) == [(sign * steps) % LEDS_PER_RING]
    assert pattern.moving and pattern.rotation_rps.tolist() == [0.0, sign * 0.5, 0.0]


def test_blink_lights_the_first_half_of_each_period_only_on_its_ring():
    pattern = pattern_from_dict("b", {"colour": GREEN, "rings": {0: {"blink_period_s": 1.0}}})
    on, off = pattern.colours_at(2.25), pattern.colours_at(2.75)
    assert (on[:24] == GREEN).all() and (off[:24] == 0).all()
    assert (off[24:] == GREEN).all()  # the other rings are steady


def test_ring_commands_carry_blink_rotation_and_colours_with_intensity_for_set_leds():
    pattern = pattern_from_dict("c", {"colour": RED, "intensity": 0.5, "blink_period_s": 0.4,
                                      "rotation": {"speed_rps": 2.0, "direction": "clockwise"}})
    commands = pattern.ring_commands()
    assert len(commands) == LED_RING_COUNT
    blink_s, rotation_rps, rgb = commands[0]
    assert (blink_s, rotation_rps) == (0.4, -2.0) and rgb == [0.5, 0.0, 0.0] * LEDS_PER_RING
    table = load_table(Path(__file__).resolve().parents[3] / "poulbot_behavior" / "config" / "aseba_table.yaml")
    message = table.encode("set_leds", ring=0, blink_period=blink_s, rotation=rotation_rps, rgb=rgb)
    assert message.signed_words[:3] == (0, 400, -2000) and message.signed_words[3] == 16 << 10


@pytest.mark.parametrize("doc, problem", [
    ({"rotation": {"speed_rps": 9.0}}, r"e.yaml: led_patterns.p.rotation.speed_rps: 9.0 is outside \[0, 5\] rev/s"),
    ({"rotation": {"speed_rps": 1.0, "direction": "left"}}, "rotation.direction: 'left' is not one of "
                                                              "counter_clockwise, clockwise"),
    ({"colour": [1.0, 2.0, 0.0]}, r"led_patterns.p.colour\[1\]: 2.0 is outside \[0, 1\]"),
    ({"colour": [1.0, 0.0]}, r"colour: expected \[r, g, b\] in 0..1"),
    ({"blink_period_s": 40}, r"blink_period_s: 40 is outside \[0, 32.767\] s \(0 = steady\)"),
    ({"rings": {3: {"colour": RED}}}, r"rings.3: 3 is not a ring number in \[0, 2\]"),
    ({"rings": {0: {"speed": 1}}}, r"rings.0: unknown keys \['speed'\]"),
    ({"leds": [{"ring": 0, "led": 24, "colour": RED}]}, r"leds\[0\].led: 24 is not a LED number in \[0, 23\]"),
    ({"sectors": [{"from_deg": 0, "colour": RED}]}, r"sectors\[0\]: needs to_deg"),
    ({"sectors": [{"from_deg": 90, "to_deg": 10, "colour": RED}]}, r"sectors\[0\].to_deg: 10 is outside \[90, 450\]"),
    ({"intensity": math.nan}, r"intensity: nan is outside \[0, 1\]"),
    ({"shape": "star"}, r"led_patterns.p: unknown keys \['shape'\]"),
])
def test_bad_values_are_refused_with_file_key_and_range(doc, problem):
    with pytest.raises(LedPatternError, match=problem):
        patterns_from_dict({"p": doc}, "e.yaml")


def test_a_section_that_is_not_a_mapping_is_refused():
    with pytest.raises(LedPatternError, match="e.yaml: led_patterns: expected a mapping"):
        patterns_from_dict(["p"], "e.yaml")
    assert patterns_from_dict(None) == {}


def _message(**fields):
    colour = SimpleNamespace(r=1.0, g=0.0, b=0.0)
    base = dict(pattern_name="m", intensity=1.0, blink_period_s=0.0, colors=[colour] * 72)
    return SimpleNamespace(**{**base, **fields})


def test_a_message_becomes_a_pattern_with_its_rings_rotation_where_the_message_has_it():
    assert check_ring_rotations(_message()) == [0.0, 0.0, 0.0]  # (a LedPattern without the field: still)
    pattern = pattern_from_message(_message(blink_period_s=0.5, ring_rotation_rps=[0.0, 1.0, -1.0]))
    assert pattern.blink_period_s.tolist() == [0.5] * 3 and pattern.rotation_rps.tolist() == [0.0, 1.0, -1.0]
    for bad in ([0.0, 6.0, 0.0], [math.nan, 0.0, 0.0], [1.0]):
        with pytest.raises(CommandError, match="ring_rotation_rps"):
            check_ring_rotations(_message(ring_rotation_rps=bad))

    assert check_ring_blinks(_message(), 0.5) == [0.5] * 3  # (no per-ring field: the message's period)
    pattern = pattern_from_message(_message(blink_period_s=0.0, ring_blink_period_s=[0.0, 2.0, 0.0]))
    assert pattern.blink_period_s.tolist() == [0.0, 2.0, 0.0]  # one ring blinking, the others steady
    for bad in ([0.0, 40.0, 0.0], [0.0, -1.0, 0.0], [math.inf, 0.0, 0.0]):
        with pytest.raises(CommandError, match="ring_blink_period_s"):
            pattern_from_message(_message(ring_blink_period_s=bad))


def test_a_colour_primitive_naming_an_experiment_pattern_commands_it_even_through_a_parameter():
    from poulbot.behavior.experiment import Experiment
    from poulbot.behavior.runner import ExperimentRunner
    from poulbot.behavior.types import Observation

    doc = {"experiment": {"require_tracking": False},
           "parameters": {"shown": {"value": "spin", "description": "the pattern shown"}},
           "led_patterns": {"spin": {"rotation": {"speed_rps": 0.5}, "blink_period_s": 1.0,
                                     "sectors": [{"from_deg": -15, "to_deg": 15, "colour": RED}]},
                            "other": {"colour": GREEN}},
           "primitives": {"show": {"primitive": "colour_pattern", "pattern_name": "$shown", "intensity": 0.5}},
           "states": {"s": {"do": ["show"]}}}
    experiment = Experiment.from_dict(doc, "exp.yaml")
    assert set(experiment.led_patterns) == {"spin", "other"}
    runner = ExperimentRunner(experiment, dict(experiment.parameters))
    runner.start()
    leds = runner.step(Observation(pose=np.array([1.0, 1.0, 0.0]), pose_age_s=0.0, tracking_age_s=0.0), 0.1).leds
    assert leds is not None and leds.pattern is experiment.led_patterns["spin"] and leds.intensity == 0.5
    runner.values["shown"] = "not_a_pattern"  # a name no pattern has: the primitive's own one colour
    leds = runner.step(Observation(pose=np.array([1.0, 1.0, 0.0]), pose_age_s=0.0, tracking_age_s=0.0), 0.1).leds
    assert leds is not None and leds.pattern is None and leds.rgb == (1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="no parameter 'led_patterns'"):  # (the parser's, not a setting)
        Experiment.from_dict({**doc, "primitives": {"show": {"primitive": "colour_pattern", "led_patterns": {}}}},
                             "exp.yaml")


def test_an_experiment_with_a_bad_pattern_is_refused_naming_file_and_key():
    from poulbot.behavior.experiment import Experiment, ExperimentError

    doc = {"states": {"s": {"do": ["stop"]}},
           "led_patterns": {"spin": {"rings": {1: {"rotation": {"speed_rps": 0.5, "direction": "widdershins"}}}}}}
    with pytest.raises(ExperimentError, match=r"exp.yaml: led_patterns.spin.rings.1.rotation.direction: "
                                              r"'widdershins' is not one of counter_clockwise, clockwise"):
        Experiment.from_dict(doc, "exp.yaml")
    doc["led_patterns"]["spin"]["rings"][1]["rotation"]["direction"] = "clockwise"
    assert Experiment.from_dict(doc, "exp.yaml").states


def test_the_simulator_shows_a_turning_pattern_at_its_own_time():
    """MujocoArena.set_led_pattern: the LED geoms follow colours_at(t) as the arena's clock runs; set_leds stops it."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    from poulbot.sim.camera_model import CameraConfig
    from poulbot.sim.mujoco_arena import MujocoArena
    from poulbot.sim.scenario import RobotSpec, Scenario

    arena = MujocoArena(Scenario(name="leds", seed=1, camera=CameraConfig(width_px=64, height_px=48), chick_count=0,
                                 robots=[RobotSpec("poulbot1", (1.5, 1.5), 0.0)], release_m=(1.0, 1.0)),
                        render=False)
    pattern = pattern_from_dict("spin", {"leds": [{"ring": 0, "led": 0, "colour": RED}],
                                         "rotation": {"speed_rps": 1.0, "direction": "clockwise"}})
    arena.set_led_pattern("poulbot1", pattern)

    def shown_red() -> list[int]:  # ring 0's LEDs lit red in the model (unlit LEDs are dark grey 0.1)
        rgba = arena.model.geom_rgba[arena._led_geoms[0][:LEDS_PER_RING]]
        return np.flatnonzero(rgba[:, 0] > 0.5).tolist()

    assert shown_red() == [0]
    while arena.time_s < 0.3:
        arena.step_control()
    assert shown_red() == [(-math.floor(arena.time_s * LEDS_PER_RING)) % LEDS_PER_RING]
    arena.set_leds("poulbot1", np.zeros((72, 3)), 1.0)
    arena.step_control()
    assert shown_red() == []
