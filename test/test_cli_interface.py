"""`poulbot interface show|list|package|packages` against the installed definitions (the same .msg/.srv files
rosidl compiled into the classes the nodes use); the YAML conversion behind `topic echo|pub`; the rate window
behind `topic hz`; and the --help of every introspection verb. No graph needed."""
from __future__ import annotations

import contextlib
import io
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

POULBOT = str(Path(sys.executable).parent / "poulbot")


def poulbot(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([POULBOT, *args], capture_output=True, text=True, timeout=60)


def share_file(package: str, relative: str) -> list[str]:
    from ament_index_python.packages import get_package_share_directory

    return (Path(get_package_share_directory(package)) / relative).read_text().splitlines()


def code_lines(lines: list[str]) -> list[str]:
    return [line.split("#", 1)[0].rstrip() for line in lines if line.split("#", 1)[0].strip()]


# ------------------------------------------------------------------------------------------ interface show

def test_show_expands_nested_types_one_tab_deeper_without_their_comments():
    shown = poulbot("interface", "show", "geometry_msgs/msg/Twist")
    assert shown.returncode == 0, shown.stderr
    vector = ["\t" + line for line in code_lines(share_file("geometry_msgs", "msg/Vector3.msg"))]
    top = share_file("geometry_msgs", "msg/Twist.msg")
    expected = []
    for line in top:
        expected.append(line.rstrip())
        if line.startswith("Vector3"):
            expected += vector
    assert shown.stdout.splitlines() == expected
    assert "Vector3  linear\n\tfloat64 x\n\tfloat64 y\n\tfloat64 z\nVector3  angular\n" in shown.stdout


def test_show_of_a_project_message_matches_the_class_the_nodes_use():
    from poulbot_msgs.msg import GroupState

    lines = poulbot("interface", "show", "poulbot_msgs/GroupState").stdout.splitlines()  # short form as ros2
    top = [line for line in lines if not line.startswith("\t")]
    assert top == [line.rstrip() for line in share_file("poulbot_msgs", "msg/GroupState.msg")]
    fields = [line.split()[1] for line in code_lines(top)]
    assert fields == list(GroupState.get_fields_and_field_types())
    header = lines.index(next(line for line in lines if line.startswith("std_msgs/Header header")))
    assert lines[header + 1:header + 5] == ["\tbuiltin_interfaces/Time stamp", "\t\tint32 sec", "\t\tuint32 nanosec",
                                            "\tstring frame_id"]
    no_comments = poulbot("interface", "show", "poulbot_msgs/msg/GroupState", "--no-comments").stdout
    assert "#" not in no_comments and "\n\n" not in no_comments
    assert no_comments.splitlines()[0] == "std_msgs/Header header"
    all_comments = poulbot("interface", "show", "poulbot_msgs/msg/GroupState", "--all-comments").stdout
    assert "\t# Two-integer timestamp that is expressed as seconds and nanoseconds." in all_comments.splitlines()


def test_show_of_a_service_keeps_request_and_response_apart():
    lines = poulbot("interface", "show", "poulbot_msgs/srv/CorrectTrack").stdout.splitlines()
    separator = lines.index("---")
    request, response = lines[:separator], lines[separator + 1:]
    assert "uint8 ACTION_SWAP = 1                   # exchange the identities of track_id and other_track_id " \
           "from from_time on" in request  # a constant is not expanded
    position = request.index("geometry_msgs/Point position            # ACTION_MOVE only, arena frame")
    assert request[position + 1:position + 4] == ["\tfloat64 x", "\tfloat64 y", "\tfloat64 z"]
    assert response == ["bool success", "string message"]


def test_every_project_interface_shows_without_error():
    from poulbot.tooling.cli_interface import interface_index, interface_lines

    project = interface_index()["poulbot_msgs"]
    assert "msg/GroupState" in project and "srv/SetBehavior" in project
    for entry in project:
        assert interface_lines(f"poulbot_msgs/{entry}"), entry


def test_unknown_types_are_named_with_what_to_run():
    case, package, form = (poulbot("interface", "show", name) for name in
                           ("std_msgs/msg/string", "no_such_msgs/msg/Thing", "Twist"))
    assert case.returncode == 1 and "did you mean std_msgs/msg/String?" in case.stderr
    assert package.returncode == 1 and "no package 'no_such_msgs'" in package.stderr
    assert "poulbot interface packages" in package.stderr
    assert form.returncode == 1 and "package/msg/Name" in form.stderr
    assert "Traceback" not in case.stderr + package.stderr + form.stderr


def test_list_and_package_show_the_installed_interfaces():
    listing = poulbot("interface", "list").stdout.splitlines()
    messages, services, actions = (listing.index(t) for t in ("Messages:", "Services:", "Actions:"))
    assert "    poulbot_msgs/msg/GroupState" in listing[messages:services]
    assert "    poulbot_msgs/srv/SetBehavior" in listing[services:actions]
    assert "    std_srvs/srv/SetBool" in listing[services:actions]
    only_services = poulbot("interface", "list", "-s").stdout.splitlines()
    assert only_services[0] == "Services:" and "Messages:" not in only_services
    package = poulbot("interface", "package", "poulbot_msgs").stdout.splitlines()
    assert "poulbot_msgs/msg/TrackedChickArray" in package and "poulbot_msgs/srv/CorrectTrack" in package
    assert "poulbot_msgs" in poulbot("interface", "packages").stdout.splitlines()


# ------------------------------------------------------------------------------- message <-> YAML, rates

def test_yaml_round_trip_of_a_project_message():
    from builtin_interfaces.msg import Time

    from poulbot.tooling.message_yaml import get_field, get_message, message_from_yaml, value_to_yaml

    group_state = get_message("poulbot_msgs/msg/GroupState")
    message = message_from_yaml(group_state, "{header: auto, count: 3, centre: {x: 1, y: .nan}, "
                                             "covariance_m2: [1, 2, 3.5], robot_ids: [poulbot1], "
                                             "robot_group_distance_m: [0.25]}", now=lambda: Time(sec=7))
    text = value_to_yaml(message)
    assert text.startswith("header:\n  stamp:\n    sec: 7\n    nanosec: 0\n  frame_id: ''\ncount: 3\n")
    back = yaml.safe_load(text)
    assert back["centre"]["x"] == 1.0 and math.isnan(back["centre"]["y"])
    assert back["covariance_m2"] == [1.0, 2.0, 3.5] and back["robot_ids"] == ["poulbot1"]
    again = message_from_yaml(group_state, value_to_yaml(message, flow_style=True))
    assert list(again.covariance_m2) == [1.0, 2.0, 3.5] and again.header.stamp.sec == 7
    assert value_to_yaml(get_field(message, "robot_group_distance_m.0")) == "0.25\n"
    summary = yaml.safe_load(value_to_yaml(message, no_arrays=True, no_strings=True))  # echo --no-arr --no-str
    assert summary["covariance_m2"] == "<sequence type: double, length: 3>"
    assert summary["robot_ids"] == "<sequence type: string, length: 1>"
    assert summary["header"]["frame_id"] == "<string length: <0>>"


@pytest.mark.parametrize("values, problem", [
    ("{count: -1}", "unsigned integer"),
    ("{count: 1.5}", "integer (uint32)"),
    ("{covariance_m2: [1, 2]}", "exactly 3 values"),
    ("{centre: 3}", "geometry_msgs/msg/Point"),
    ("{centre: {w: 1}}", "no field 'centre.w'"),
    ("[1, 2]", "YAML mapping"),
    ("{count: [", "not valid YAML"),
])
def test_values_that_do_not_fit_the_message_are_refused(values, problem):
    from poulbot.tooling.message_yaml import MessageYamlError, get_message, message_from_yaml

    with pytest.raises(MessageYamlError, match=problem.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        message_from_yaml(get_message("poulbot_msgs/msg/GroupState"), values)


def test_rate_window_matches_a_regular_stream():
    from poulbot.tooling.topic_rate import RateWindow

    window = RateWindow(window=50)
    assert window.statistics() is None
    for i in range(200):
        window.add(i * 0.05 + (0.002 if i % 2 else 0.0))  # 20 Hz with 2 ms jitter
    statistics = window.statistics()
    # The last 50 times span 49 periods, from an on-time message (i = 150) to a late one (i = 199).
    assert statistics.window == 50 and statistics.rate_hz == pytest.approx(49 / (49 * 0.05 + 0.002))
    assert (round(statistics.min_s, 3), round(statistics.max_s, 3), round(statistics.std_dev_s, 4)) == (
        0.048, 0.052, 0.002)
    assert statistics.report() == ("average rate: 19.984\n\tmin: 0.048s max: 0.052s std dev: 0.00200s "
                                   "window: 50")  # `ros2 topic hz`'s layout


# ------------------------------------------------------------------------------------------------- --help

VERBS = [("topic", "list"), ("topic", "echo"), ("topic", "hz"), ("topic", "info"), ("topic", "pub"),
         ("node", "list"), ("node", "info"), ("param", "list"), ("param", "get"), ("param", "set"),
         ("param", "describe"), ("param", "dump"), ("param", "load"), ("interface", "show"),
         ("interface", "list"), ("interface", "package"), ("interface", "packages")]


@pytest.mark.parametrize("verb", VERBS, ids=" ".join)
def test_every_verb_has_help(verb):
    from poulbot.tooling.cli import build_parser

    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args([*verb, "--help"])
    text = out.getvalue()
    assert exit_info.value.code == 0 and text.startswith(f"usage: poulbot {' '.join(verb)}")
    if verb[0] in ("topic", "node", "param") and verb != ("topic", "pub"):
        assert "--spin-time S" in text and "new DDS participant" in " ".join(text.split())


def test_help_of_the_command_names_the_introspection_verbs():
    text = poulbot("--help").stdout
    for verb in ("topic", "node", "param", "interface", "run"):
        assert f"    {verb}" in text
