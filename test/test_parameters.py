"""Parameters: out of range is refused with a message that names the range, live (parameter service, from
another process) and at start-up (params file); read-only ones cannot change; choices and cross-parameter
rules are checked by the node's on-set callback."""
from __future__ import annotations

import subprocess

import pytest
import yaml

from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph


def _set_parameters(caller, node_name: str, **values):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = caller.node.create_client(SetParameters, f"/{node_name}/set_parameters")
    caller.spin_until(client.service_is_ready, 30.0, f"/{node_name}/set_parameters")
    request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    future = client.call_async(request)
    caller.spin_until(future.done, 10.0, "the set_parameters answer")
    return future.result().results


def _get_parameter(caller, node_name: str, name: str):
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    client = caller.node.create_client(GetParameters, f"/{node_name}/get_parameters")
    caller.spin_until(client.service_is_ready, 30.0, f"/{node_name}/get_parameters")
    future = client.call_async(GetParameters.Request(names=[name]))
    caller.spin_until(future.done, 10.0, "the get_parameters answer")
    return parameter_value_to_python(future.result().values[0])


def test_live_parameter_out_of_range_is_refused_with_its_range(tmp_path):
    with process(["poulbot", "run", "poulbot_behavior", "behavior"], tmp_path / "behavior.log"), \
            ros_node("param_client") as caller:
        (result,) = _set_parameters(caller, "behavior", speed_mps=5.0)
        assert not result.successful
        assert "speed_mps" in result.reason and "Min: 0.0, Max: 0.3" in result.reason, result.reason
        assert _get_parameter(caller, "behavior", "speed_mps") == pytest.approx(0.08)

        (result,) = _set_parameters(caller, "behavior", speed_mps=0.12)
        assert result.successful, result.reason
        assert _get_parameter(caller, "behavior", "speed_mps") == pytest.approx(0.12)

        (result,) = _set_parameters(caller, "behavior", robot_id="poulbot2")
        assert not result.successful and "read-only" in result.reason


def test_start_up_parameter_out_of_range_stops_the_node_with_its_range(tmp_path):
    params = tmp_path / "bad.yaml"
    params.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"pose_timeout_s": 60.0}}}))
    result = subprocess.run(["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", "--params-file",
                             str(params)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "pose_timeout_s" in result.stderr and "Min: 0.05, Max: 5.0, value: 60.0" in result.stderr, result.stderr


def test_start_up_parameter_of_the_wrong_type_names_the_expected_type(tmp_path):
    result = subprocess.run(["poulbot", "run", "poulbot_sim", "arena_sim", "--ros-args", "-p", "chick_count:=ten"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "'chick_count' must be of type int (e.g. 8)" in result.stderr, result.stderr


def test_choices_and_cross_parameter_rules_are_checked_on_set():
    """In-process: a table with a string choice and a rule between two parameters."""
    from rclpy.parameter import Parameter

    from poulbot.tooling.ros_params import ParamSpec, ParameterError, ParameterTable

    def rule(values):
        if values["min_speed_mps"] > values["max_speed_mps"]:
            return (f"min_speed_mps ({values['min_speed_mps']}) must not exceed max_speed_mps "
                    f"({values['max_speed_mps']})")
        return None

    specs = [ParamSpec("mode", "wait", "what to do", choices=("wait", "fetch", "call")),
             ParamSpec("min_speed_mps", 0.05, "lower speed", range=(0.0, 0.3)),
             ParamSpec("max_speed_mps", 0.2, "upper speed", range=(0.0, 0.3))]
    with ros_node("table_host") as host:
        table = ParameterTable(specs, validate=rule)
        table.declare(host.node)
        refused = host.node.set_parameters([Parameter("mode", value="dance")])[0]
        assert not refused.successful and "not one of wait, fetch, call" in refused.reason
        # Atomically: both or neither; the rule sees the would-be pair.
        refused = host.node.set_parameters_atomically([Parameter("min_speed_mps", value=0.25),
                                                       Parameter("max_speed_mps", value=0.1)])
        assert not refused.successful and "must not exceed max_speed_mps" in refused.reason
        assert table.values["min_speed_mps"] == 0.05 and table.values["max_speed_mps"] == 0.2
        # One at a time: each is checked against the current value of the other.
        first, second = host.node.set_parameters([Parameter("min_speed_mps", value=0.25),
                                                  Parameter("max_speed_mps", value=0.1)])
        assert not first.successful and "min_speed_mps (0.25) must not exceed max_speed_mps (0.2)" in first.reason
        assert second.successful
        assert table.values["min_speed_mps"] == 0.05 and table.values["max_speed_mps"] == 0.1
        accepted = host.node.set_parameters_atomically([Parameter("min_speed_mps", value=0.15),
                                                        Parameter("max_speed_mps", value=0.3)])
        assert accepted.successful
        assert table.values["min_speed_mps"] == 0.15 and table.values["max_speed_mps"] == 0.3
        descriptor = host.node.describe_parameter("mode")
        assert "one of wait, fetch, call" in descriptor.additional_constraints

    with ros_node("table_host_bad") as host:
        bad = ParameterTable([ParamSpec("min_speed_mps", 0.3, "lower", range=(0.0, 0.3)),
                              ParamSpec("max_speed_mps", 0.1, "upper", range=(0.0, 0.3))], validate=rule)
        with pytest.raises(ParameterError, match="must not exceed"):
            bad.declare(host.node)


def test_a_nodes_own_post_set_callback_sees_the_new_values():
    """rclpy runs post-set callbacks newest first: a node's retune callback, registered after the table's,
    must still read the accepted values from the table; a refused value (out of range) changes nothing."""
    from rclpy.parameter import Parameter

    from poulbot.tooling.ros_params import ParamSpec, ParameterTable

    with ros_node("table_retune") as host:
        table = ParameterTable([ParamSpec("speed_mps", 0.08, "speed", range=(0.0, 0.3))])
        table.declare(host.node)
        seen = []
        host.node.add_post_set_parameters_callback(lambda _parameters: seen.append(table.values["speed_mps"]))
        assert host.node.set_parameters([Parameter("speed_mps", value=0.12)])[0].successful
        refused = host.node.set_parameters([Parameter("speed_mps", value=0.5)])[0]
        assert not refused.successful and "0.3" in refused.reason
        assert seen == [0.12] and table.values["speed_mps"] == 0.12


@pytest.mark.parametrize("arguments", [
    ["poulbot_sim", "arena_sim", "--ros-args", "-p", "chick_cout:=3"],
    ["poulbot_sim", "arena_sim", "--ros-args", "--params-file", "PARAMS"],
], ids=["-p", "params-file"])
def test_a_parameter_the_node_does_not_declare_stops_it_with_the_closest_name(tmp_path, arguments):
    """Issue 21: rclpy ignored it (`chick_cout: 3` ran with the default 8 chicks)."""
    params = tmp_path / "typo.yaml"
    params.write_text("/**:\n  ros__parameters:\n    chick_cout: 3\n")
    arguments = [str(params) if a == "PARAMS" else a for a in arguments]
    result = subprocess.run(["poulbot", "run", *arguments], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "/arena_sim: unknown parameter 'chick_cout' (did you mean 'chick_count'?)" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr


def test_a_table_built_at_start_up_refuses_unknown_names_too(tmp_path):
    """The behaviour node's table comes from its experiment, so only the node itself can check the names."""
    params = tmp_path / "typo.yaml"
    params.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"experiment": "leadership_test", "trails": 3}}}))
    result = subprocess.run(["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", "--params-file",
                             str(params)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "unknown parameter 'trails' (did you mean 'trials'?)" in result.stderr, result.stderr


@pytest.mark.parametrize("text,words", [
    ("/**:\n  ros__parameters:\n    chick_count: [3\n", ":4: not valid YAML"),
    ("/**:\n  chick_count: 3\n", ":2: 'chick_count' under node '/**' is not 'ros__parameters'"),
], ids=["syntax error", "no ros__parameters"])
def test_a_node_run_alone_refuses_a_broken_params_file_without_a_traceback(tmp_path, text, words):
    """Issue 21: rcl's parse error was an RCLError traceback and exit code 1."""
    params = tmp_path / "broken.yaml"
    params.write_text(text)
    result = subprocess.run(["poulbot", "run", "poulbot_sim", "arena_sim", "--ros-args", "--params-file",
                             str(params)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert f"{params}{words}" in result.stderr and "Traceback" not in result.stderr, result.stderr
