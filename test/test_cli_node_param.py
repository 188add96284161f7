"""`poulbot run`, `poulbot node list|info` and `poulbot param list|get|set|describe|dump|load`, run as the real
command against the project's group_stats node in its own process: the names, values and refusals printed
are the node's own, and a dumped params file starts the node again with the same values."""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml

from test.helpers.poulbot_command import POULBOT, SPIN, poulbot, poulbot_together
from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph

NODE = "/cli_stats"


def run_group_stats(log: Path, node_name: str, *ros_args: str):
    """The real node through `poulbot run`, renamed and with a parameter override on the command line."""
    return process([POULBOT, "run", "poulbot_tracking", "group_stats", "--ros-args", "-r", f"__node:={node_name}",
                    *ros_args], log)


@pytest.fixture(scope="module")
def group_stats(tmp_path_factory):
    log = tmp_path_factory.mktemp("node") / "group_stats.log"
    with run_group_stats(log, NODE.lstrip("/"), "-p", "robot_pose_timeout_s:=0.7") as popen:
        with ros_node("node_ready") as ros:
            # Started, not just spawned: a listing must not race the node's own start-up.
            ros.spin_until(lambda: ros.node.count_publishers("/tracking/group"), 60, f"{NODE} ({log})")
        yield popen, log


def test_run_starts_the_node_with_its_remapping_and_parameters(group_stats):
    """`poulbot run PKG EXE --ros-args ...`: the node is in the graph under the remapped name and has the value."""
    names, value = poulbot_together(("node", "list", *SPIN), ("param", "get", NODE, "robot_pose_timeout_s", *SPIN))
    deadline = time.monotonic() + 60
    while NODE not in names.stdout.splitlines():  # a listing shows what was discovered before it settled
        assert time.monotonic() < deadline, f"{NODE} never listed: {names.stdout}\n{group_stats[1].read_text()}"
        names = poulbot("node", "list", *SPIN)
    assert names.returncode == 0 and all(n.startswith("/") and not n.startswith("/_") for n in names.stdout.split())
    assert value.stdout == "Double value is: 0.7\n", value.stderr + group_stats[1].read_text()
    assert group_stats[0].poll() is None  # `poulbot run` replaced itself by the node: still running


def test_run_names_a_missing_package_or_executable():
    package, executable = poulbot_together(("run", "poulbot_nothing", "x"), ("run", "poulbot_tracking", "tracking"))
    assert package.returncode == 2 and "package 'poulbot_nothing' not found" in package.stderr
    assert executable.returncode == 2
    assert "no executable 'tracking'" in executable.stderr and "group_stats, tracker" in executable.stderr


def test_run_gives_the_executable_default_signal_handling(tmp_path):
    """Python ignores SIGPIPE and SIGXFSZ and exec keeps ignored signals ignored: `poulbot run` must restore them,
    or a non-Python executable would not stop when its reader goes away."""
    prefix = tmp_path / "prefix"
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / "signal_probe").touch()
    executable = prefix / "lib" / "signal_probe" / "ignored_signals"
    executable.parent.mkdir(parents=True)
    executable.write_text("#!/bin/sh\nsed -n 's/^SigIgn:[[:space:]]*//p' /proc/self/status\necho \"$@\"\n")
    executable.chmod(0o755)
    env = dict(os.environ, AMENT_PREFIX_PATH=f"{prefix}{os.pathsep}{os.environ.get('AMENT_PREFIX_PATH', '')}")
    ran = subprocess.run([POULBOT, "run", "signal_probe", "ignored_signals", "--ros-args", "-p", "a:=1"],
                         capture_output=True, text=True, timeout=60, env=env)
    assert ran.returncode == 0, ran.stderr
    ignored_mask, arguments = ran.stdout.splitlines()
    assert int(ignored_mask, 16) & (1 << (signal.SIGPIPE - 1) | 1 << (signal.SIGXFSZ - 1)) == 0
    assert arguments == "--ros-args -p a:=1"


def test_node_info_lists_its_topics_and_services(group_stats):
    info = poulbot("node", "info", NODE.lstrip("/"), *SPIN)
    assert info.returncode == 0, info.stderr
    lines = info.stdout.splitlines()
    assert lines[0] == NODE
    sections = [line for line in lines if line.startswith("  ") and not line.startswith("    ")]
    assert sections == ["  Subscribers:", "  Publishers:", "  Service Servers:", "  Service Clients:",
                        "  Action Servers:", "  Action Clients:"]

    def section(title):
        start = lines.index(f"  {title}:") + 1
        end = next((i for i in range(start, len(lines)) if not lines[i].startswith("    ")), len(lines))
        return lines[start:end]

    assert {"    /tracking/chicks: poulbot_msgs/msg/TrackedChickArray",
            "    /vision/robots: poulbot_msgs/msg/RobotDetectionArray"} <= set(section("Subscribers"))
    assert "    /tracking/group: poulbot_msgs/msg/GroupState" in section("Publishers")
    assert f"    {NODE}/set_parameters: rcl_interfaces/srv/SetParameters" in section("Service Servers")
    assert section("Action Servers") == []


def test_unknown_node_is_named_with_what_to_run(group_stats):
    info, get = poulbot_together(("node", "info", "/no_such_node", "--spin-time", "2"),
                                 ("param", "get", "/no_such_node", "x", "--spin-time", "2"))
    for result in (info, get):
        assert result.returncode == 1
        assert "'/no_such_node'" in result.stderr and "poulbot node list" in result.stderr
        assert "Traceback" not in result.stderr


def test_param_list_get_and_describe(group_stats):
    listing, typed, describe, missing, every_node = poulbot_together(
        ("param", "list", NODE, *SPIN), ("param", "list", NODE, "--param-type", *SPIN),
        ("param", "describe", NODE, "robot_pose_timeout_s", *SPIN),
        ("param", "get", NODE, "robot_pose_timeout", *SPIN), ("param", "list", *SPIN))
    names = listing.stdout.splitlines()
    every = every_node.stdout.splitlines()
    assert every_node.returncode == 0, every_node.stderr
    assert every[every.index(f"{NODE}:") + 1:every.index(f"{NODE}:") + 1 + len(names)] == names, every_node.stdout
    assert "  robot_pose_timeout_s" in names and "  use_sim_time" in names and names == sorted(names)
    assert "  robot_pose_timeout_s (type: double)" in typed.stdout.splitlines()
    assert "  use_sim_time (type: boolean)" in typed.stdout.splitlines()
    assert describe.stdout.startswith("Parameter name: robot_pose_timeout_s\n  Type: double\n  Description: a robot "
                                      "pose older than this")
    assert "  Constraints:\n    Min value: 0.05\n    Max value: 10.0\n" in describe.stdout
    assert missing.returncode == 1
    assert "no parameter 'robot_pose_timeout'" in missing.stderr and f"poulbot param list {NODE}" in missing.stderr


def test_param_set_changes_the_running_node_or_prints_its_refusal(group_stats):
    accepted = poulbot("param", "set", NODE, "robot_pose_timeout_s", "2.5", *SPIN)
    assert (accepted.returncode, accepted.stdout) == (0, "Set parameter successful\n"), accepted.stderr
    assert poulbot("param", "get", NODE, "robot_pose_timeout_s", "--hide-type", *SPIN).stdout == "2.5\n"
    # An integer for a double parameter is the same number, not a type error.
    integer, refused, wrong_type = poulbot_together(
        ("param", "set", NODE, "robot_pose_timeout_s", "3", *SPIN),
        ("param", "set", NODE, "robot_pose_timeout_s", "20.0", *SPIN),
        ("param", "set", NODE, "use_sim_time", "[1, 2]", *SPIN))
    assert integer.returncode == 0 and integer.stdout == "Set parameter successful\n"
    assert refused.returncode == 1 and refused.stdout == ""
    assert refused.stderr.startswith("Setting parameter failed: Parameter robot_pose_timeout_s out of range")
    assert "Min: 0.05, Max: 10.0, value: 20.0" in refused.stderr
    assert wrong_type.returncode == 1 and "Setting parameter failed" in wrong_type.stderr
    assert poulbot("param", "get", NODE, "robot_pose_timeout_s", *SPIN).stdout == "Double value is: 3.0\n"


def test_param_dump_is_a_params_file_that_starts_the_node_again(tmp_path):
    node = "cli_dumped"
    with run_group_stats(tmp_path / "first.log", node):
        assert poulbot("param", "set", node, "robot_pose_timeout_s", "4.25", *SPIN).returncode == 0
        dump = poulbot("param", "dump", node, *SPIN)
    assert dump.returncode == 0, dump.stderr
    parameters = yaml.safe_load(dump.stdout)
    assert list(parameters) == [f"/{node}"]
    values = parameters[f"/{node}"]["ros__parameters"]
    assert values["robot_pose_timeout_s"] == 4.25 and values["use_sim_time"] is False
    params_file = tmp_path / "dumped.yaml"
    params_file.write_text(dump.stdout)
    with run_group_stats(tmp_path / "second.log", node, "--params-file", str(params_file)):
        again = poulbot("param", "get", node, "robot_pose_timeout_s", *SPIN)
        assert again.stdout == "Double value is: 4.25\n", again.stderr + (tmp_path / "second.log").read_text()
        # ... and `param load` sets a running node from it: read-only entries it leaves alone are skipped.
        assert poulbot("param", "set", node, "robot_pose_timeout_s", "1.0", *SPIN).returncode == 0
        load = poulbot("param", "load", node, str(params_file), *SPIN)
        assert load.returncode == 0, load.stderr
        assert "Set parameter robot_pose_timeout_s successful" in load.stdout.splitlines()
        assert poulbot("param", "get", node, "robot_pose_timeout_s", "--hide-type", *SPIN).stdout == "4.25\n"
