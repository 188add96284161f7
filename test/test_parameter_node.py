"""ros_params.ParameterNode, the base every node's construction goes through: the table is declared when the node
is built (a value out of range, a broken rule or an unknown name stops it before it creates anything), its
values follow live changes, and a module built the ParameterNode way still gives its parameter names to the
launch-file check without starting the node."""
from __future__ import annotations

import pytest

from poulbot.tooling.ros_params import ParameterError, ParamSpec, not_above, static_parameter_names
from test.helpers.ros_testing import rclpy_context as own_rclpy_context

SPECS = [ParamSpec("first_s", 0.5, "first wait", range=(0.01, 60.0)),
         ParamSpec("longest_s", 10.0, "longest wait", range=(0.01, 600.0))]


@pytest.fixture
def rclpy_context():
    with own_rclpy_context() as context:
        yield context


def _node_class():
    from rclpy.node import Node

    from poulbot.tooling.ros_params import ParameterNode

    class WaitingNode(ParameterNode, Node):
        def __init__(self, **node_kwargs):
            super().__init__("waiting", SPECS, validate=lambda v: not_above(v, "first_s", "longest_s"),
                             **node_kwargs)
            self.built = True

    return WaitingNode


def test_the_table_is_declared_and_follows_live_changes(rclpy_context):
    from rclpy.parameter import Parameter

    node = _node_class()(context=rclpy_context, parameter_overrides=[Parameter("first_s", value=2.0)])
    try:
        assert node.params.values == {"first_s": 2.0, "longest_s": 10.0}
        assert node.get_parameter("longest_s").value == 10.0
        assert node.describe_parameter("first_s").description == "first wait"
        (refused,) = node.set_parameters([Parameter("first_s", value=20.0)])
        assert not refused.successful and refused.reason == "first_s (20.0) must not exceed longest_s (10.0)"
        (accepted,) = node.set_parameters([Parameter("longest_s", value=30.0)])
        assert accepted.successful and node.params.values["longest_s"] == 30.0
    finally:
        node.destroy_node()


@pytest.mark.parametrize("overrides, words", [
    ({"first_s": 20.0}, "first_s (20.0) must not exceed longest_s (10.0)"),
    ({"first_s": 100.0}, "first_s"),
    ({"frist_s": 1.0}, "did you mean 'first_s'"),
])
def test_a_bad_start_up_value_stops_the_node_before_it_builds_anything(rclpy_context, overrides, words):
    from rclpy.parameter import Parameter

    with pytest.raises(ParameterError, match="waiting") as error:
        _node_class()(context=rclpy_context, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    assert words in str(error.value)


def test_a_parameter_node_module_still_gives_its_names_without_starting():
    from poulbot_tracking.group_stats_node import PARAMETERS

    assert static_parameter_names("poulbot_tracking.group_stats_node") == {spec.name for spec in PARAMETERS}


def test_a_table_can_be_built_once_the_node_exists(rclpy_context):
    """As the behaviour node's: a first parameter read from the start-up values chooses the table's defaults."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from poulbot.tooling.ros_params import ParameterNode

    class ChosenNode(ParameterNode, Node):
        def __init__(self, **node_kwargs):
            super().__init__("chosen", self._table, **node_kwargs)

        def _table(self):
            scale = self.declare_parameter("scale", 1.0).value
            return [ParamSpec("wait_s", 2.0 * scale, "a wait, scaled", range=(0.0, 100.0))]

    node = ChosenNode(context=rclpy_context, parameter_overrides=[Parameter("scale", value=3.0)])
    try:
        assert node.params.values == {"wait_s": 6.0} and node.get_parameter("scale").value == 3.0
    finally:
        node.destroy_node()
