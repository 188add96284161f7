"""A manual behaviour's settings (SetBehavior) are checked like the node's parameters: types and ranges, the
node's range where a setting is named like one of its parameters (issue 21: speed_mps=5.0 was accepted)."""
from __future__ import annotations

import math
from dataclasses import fields

import pytest

from poulbot.behavior.experiment import Experiment, ExperimentError, check_settings, field_types, setting_range
from poulbot.behavior.primitives import PRIMITIVES, SETTING_RANGES

NODE_RANGES = {"speed_mps": (0.0, 0.3), "turn_rate_radps": (0.0, 3.0)}


def test_a_speed_past_the_parameter_range_is_refused_with_the_range():
    with pytest.raises(ExperimentError, match=r"goal_following: speed_mps = 5.0 is outside its range \[0, 0.3\]"):
        Experiment.single("goal_following", {"speed_mps": 5.0}, NODE_RANGES)


def test_the_node_range_applies_over_the_primitive_one():
    with pytest.raises(ExperimentError, match=r"speed_mps = 0.2 is outside its range \[0, 0.1\]"):
        Experiment.single("random_walk", {"speed_mps": 0.2}, {"speed_mps": (0.0, 0.1)})
    # Without the node's table, the primitive's own ranges hold.
    with pytest.raises(ExperimentError, match=r"volume = 2.0 is outside its range \[0, 1\]"):
        Experiment.single("calling", {"volume": 2.0})


@pytest.mark.parametrize("name, value, problem", [
    ("speed_mps", math.nan, "not a finite number"), ("speed_mps", math.inf, "not a finite number"),
    ("speed_mps", "fast", "must be a number"), ("speed_mps", True, "must be a number"),
    ("turn_gain", -1.0, "outside its range"), ("arrival_radius_m", 1e300, "outside its range"),
])
def test_a_setting_of_the_wrong_type_or_not_finite_is_refused(name, value, problem):
    with pytest.raises(ExperimentError, match=problem):
        Experiment.single("goal_following", {name: value}, NODE_RANGES)


def test_types_of_integer_bool_and_text_settings():
    with pytest.raises(ExperimentError, match="repetitions must be an integer, got 1.5"):
        check_settings("calling", {"repetitions": 1.5})
    with pytest.raises(ExperimentError, match="face_group must be true or false, got 1"):
        check_settings("wait", {"face_group": 1})
    with pytest.raises(ExperimentError, match="sound_name must be a text, got 3"):
        check_settings("calling", {"sound_name": 3})


def test_values_in_range_are_accepted_and_an_integer_is_a_number():
    settings = check_settings("goal_following", {"speed_mps": 0, "turn_gain": 2.5, "target": "centre"}, NODE_RANGES)
    assert settings == {"speed_mps": 0.0, "turn_gain": 2.5, "target": "centre"}
    assert type(settings["speed_mps"]) is float
    experiment = Experiment.single("goal_following", {"speed_mps": 0.05, "target": "centre"}, NODE_RANGES)
    assert experiment.states["goal_following"].do[0].settings["speed_mps"] == 0.05


def test_every_numeric_setting_of_every_primitive_has_a_range_holding_its_default():
    assert set(SETTING_RANGES) == set(PRIMITIVES)
    for name, primitive in PRIMITIVES.items():
        defaults = primitive.Params()
        for field in fields(primitive.Params):
            kind = field_types(name)[field.name]
            if kind in (int, float):
                bounds = setting_range(name, field.name)
                assert bounds is not None, f"{name}.{field.name} has no range"
                assert bounds[0] <= getattr(defaults, field.name) <= bounds[1], f"{name}.{field.name}"
