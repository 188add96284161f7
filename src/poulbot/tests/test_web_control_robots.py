"""Several robots on one monitor page: a request names the robot whose behaviour node it is for, and each
robot's parameter panel says which robot it is (poulbot.monitor.web_control)."""
from __future__ import annotations

import json

import pytest

from poulbot.monitor.web_control import ParameterInfo, ParameterPanel, RequestError, parse_request


def test_a_request_names_its_robot_and_without_one_it_is_for_the_single_node():
    request = parse_request(json.dumps({"op": "set_parameter", "name": "speed_mps", "value": 0.1,
                                        "token": "t", "robot": "poulbot2"}))
    assert request.robot == "poulbot2" and request.name == "speed_mps"
    assert parse_request('{"op": "pause"}').robot == ""
    release = parse_request('{"op": "emergency_stop", "engaged": false, "robot": "poulbot1"}')
    assert release.op == "release_emergency_stop" and release.robot == "poulbot1"


@pytest.mark.parametrize("robot, reason", [(2, "'robot' must be a string"),
                                           ("p" * 65, "'robot' of 65 characters refused")])
def test_a_robot_field_that_is_no_short_name_is_refused_with_the_reason(robot, reason):
    with pytest.raises(RequestError, match=reason) as caught:
        parse_request(json.dumps({"op": "stop", "robot": robot}))
    assert caught.value.kind == "bad field"


def test_each_robots_panel_carries_its_robot_and_node():
    infos = [ParameterInfo("speed_mps", "double", 0.1, range=(0.01, 0.3))]
    panel = ParameterPanel.of("/poulbot2/behavior", infos, robot="poulbot2")
    shown = json.loads(panel.encode())
    assert shown["robot"] == "poulbot2" and shown["node"] == "/poulbot2/behavior"
    assert json.loads(ParameterPanel.of("/behavior", infos).encode())["robot"] == ""
    with pytest.raises(RequestError, match="outside its range"):
        panel.check("speed_mps", 0.5)
