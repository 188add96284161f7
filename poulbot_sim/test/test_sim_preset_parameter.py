"""The mujoco_sim node's `preset` parameter: empty keeps the scenario's (easy), a name applies that preset's
imaging and chick appearance, anything else is refused naming the accepted values."""
from __future__ import annotations

import pytest

from test.helpers.ros_testing import rclpy_context as own_rclpy_context


@pytest.fixture
def rclpy_context():
    with own_rclpy_context() as context:
        yield context


def _node(context, **values):
    from rclpy.parameter import Parameter

    from poulbot_sim.mujoco_sim_node import MujocoSimNode

    overrides = [Parameter("publish_images", value=False), Parameter("chick_count", value=2)]
    return MujocoSimNode(context=context, parameter_overrides=overrides + [Parameter(k, value=v)
                                                                          for k, v in values.items()])


def test_the_preset_parameter_chooses_the_simulators_preset(rclpy_context, monkeypatch):
    from poulbot.sim.imaging import ImagingConfig
    from poulbot.sim.presets import PRESET_ENV, PRESETS

    monkeypatch.delenv(PRESET_ENV, raising=False)
    node = _node(rclpy_context)
    try:
        assert node.scenario.preset == "easy" and node.scenario.imaging == ImagingConfig()
    finally:
        node.close()
        node.destroy_node()
    node = _node(rclpy_context, preset="hard")
    try:
        assert node.scenario.preset == "hard"
        assert node.scenario.imaging.flicker_fraction == PRESETS["hard"]["imaging"]["flicker_fraction"]
        assert node.scenario.appearance.size_cv == PRESETS["hard"]["appearance"]["size_cv"]
    finally:
        node.close()
        node.destroy_node()


def test_an_unknown_preset_is_refused_with_the_accepted_values(rclpy_context):
    from poulbot.tooling.ros_params import ParameterError

    with pytest.raises(ParameterError, match="preset.*easy"):
        _node(rclpy_context, preset="extreme")
