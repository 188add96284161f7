"""The behaviour node as its own process over DDS, fed by this test as its perception: it drives, a live
parameter change applies (and one out of range or breaking a rule is refused with the reason), the emergency
stop holds the motors, stale tracking stops the robot within 0.2 s, events are kept for late joiners, and the
experiment services start, switch and stop experiments."""
from __future__ import annotations

import math
import subprocess

import pytest

from poulbot.tooling.stamps import stamp_to_s
from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph


class FakePerception:
    """Publishes the robot's pose and the group's state at 20 Hz, stamped now, as the detector and tracker would."""

    def __init__(self, ros, pose=(1.0, 1.0, math.pi / 4), centre=(0.9, 0.9)):
        from geometry_msgs.msg import Twist
        from poulbot_msgs.msg import (BehaviorStatus, ExperimentEvent, GroupState, RobotDetection,
                                      RobotDetectionArray)

        from poulbot import geometry
        from poulbot.tooling.qos import command_qos, event_qos, sensor_qos, state_qos

        self.ros, self.pose, self.centre = ros, pose, centre
        self.group_on = True
        self.last_group_s = None
        self.commands, self.statuses, self.events = [], [], []
        self._RobotDetection, self._RobotDetectionArray, self._GroupState = (RobotDetection, RobotDetectionArray,
                                                                             GroupState)
        self._yaw = geometry.yaw_to_quaternion
        self.robots_pub = ros.node.create_publisher(RobotDetectionArray, "vision/robots", sensor_qos())
        self.group_pub = ros.node.create_publisher(GroupState, "tracking/group", state_qos())
        ros.node.create_subscription(Twist, "poulbot1/cmd_vel", self.commands.append, state_qos(depth=100))
        ros.node.create_subscription(BehaviorStatus, "behavior/status", self.statuses.append, state_qos(depth=100))
        ros.node.create_subscription(ExperimentEvent, "experiment/events", self.events.append, event_qos())
        ros.node.create_timer(0.05, self.publish)

    def now_s(self) -> float:
        return self.ros.node.get_clock().now().nanoseconds * 1e-9

    def publish(self) -> None:
        stamp = self.ros.node.get_clock().now().to_msg()
        x, y, yaw = self.pose
        detection = self._RobotDetection(robot_id="poulbot1", status=self._RobotDetection.STATUS_OK)
        detection.pose.pose.position.x, detection.pose.pose.position.y = x, y
        o = detection.pose.pose.orientation
        o.x, o.y, o.z, o.w = self._yaw(yaw)
        robots = self._RobotDetectionArray(robots=[detection])
        robots.header.stamp = stamp
        self.robots_pub.publish(robots)
        if self.group_on:
            group = self._GroupState(count=6, dispersion_m=0.1, robot_ids=["poulbot1"],
                                     robot_group_distance_m=[math.hypot(x - self.centre[0], y - self.centre[1])])
            group.centre.x, group.centre.y = self.centre
            group.header.stamp = stamp
            self.group_pub.publish(group)
            self.last_group_s = stamp_to_s(stamp)

    def speed(self) -> float:
        return self.commands[-1].linear.x if self.commands else math.nan


def _behavior(tmp_path, *params):
    args = ["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", "-p", "experiment:=leadership_test",
            "-p", "react_after_s:=1000.0"]
    for param in params:
        args += ["-p", param]
    return process(args, tmp_path / "behavior.log")


def _call(ros, service_type, name, request):
    client = ros.node.create_client(service_type, name)
    ros.spin_until(client.service_is_ready, 30.0, name)
    future = client.call_async(request)
    ros.spin_until(future.done, 10.0, f"the answer of {name}")
    return future.result()


def _set(ros, **values):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    return _call(ros, SetParameters, "/behavior/set_parameters", request).results


def test_live_tuning_applies_and_is_refused_out_of_range_or_against_a_rule(tmp_path):
    with _behavior(tmp_path), ros_node("behavior_tuner") as ros:
        feed = FakePerception(ros)
        ros.spin_until(lambda: feed.speed() > 0.075, 30.0, f"the robot leading at 8 cm/s (log {tmp_path})")
        (result,) = _set(ros, wait_distance_m=9.0)
        assert not result.successful and "Min: 0.05, Max: 4.0" in result.reason, result.reason
        (result,) = _set(ros, group_near_m=1.0)  # above wait_distance_m (0.6)
        assert not result.successful and "group_near_m (1.0) < wait_distance_m (0.6)" in result.reason
        (result,) = _set(ros, speed_mps=0.04)
        assert result.successful, result.reason
        ros.spin_until(lambda: abs(feed.speed() - 0.04) < 1e-6, 10.0, "the robot slowing to the new speed")
        from poulbot_msgs.msg import LedPattern

        from poulbot.tooling.qos import state_qos

        leds = []
        ros.node.create_subscription(LedPattern, "poulbot1/leds", leds.append, state_qos())
        ros.spin_until(lambda: leds, 10.0, "the LED pattern, sent again to a new subscriber")
        assert (leds[-1].colors[0].r, leds[-1].colors[0].b) == (1.0, 0.0)
        assert all(result.successful for result in _set(ros, led_red=0.0, led_blue=1.0, led_intensity=0.5))
        ros.spin_until(lambda: leds[-1].colors[71].b == 1.0 and leds[-1].colors[0].r == 0.0, 10.0, "the new colour")
        assert leds[-1].intensity == pytest.approx(0.5)


def test_emergency_stop_and_pause_over_dds_hold_the_motors_until_released(tmp_path):
    from std_srvs.srv import SetBool

    with _behavior(tmp_path), ros_node("behavior_estop") as ros:
        feed = FakePerception(ros)
        ros.spin_until(lambda: feed.speed() > 0.05, 30.0, f"the robot moving (log {tmp_path})")
        answer = _call(ros, SetBool, "behavior/emergency_stop", SetBool.Request(data=True))
        assert answer.success and "engaged" in answer.message
        # A command sent just before the answer may still arrive after it: wait for the zero one (the ten below
        # then show the stop holds).
        ros.spin_until(lambda: feed.commands and feed.commands[-1].linear.x == 0.0
                       and feed.commands[-1].angular.z == 0.0, 5.0, "a zero command after the stop")
        ros.spin_until(lambda: feed.statuses and feed.statuses[-1].safety_reason == "emergency stop", 5.0, "status")
        stopped = len(feed.commands)
        ros.spin_until(lambda: len(feed.commands) > stopped + 10, 5.0, "ten more commands")
        assert all(c.linear.x == 0.0 for c in feed.commands[stopped:])
        assert any(e.type == e.TYPE_SAFETY_STOP and "emergency" in e.description for e in feed.events)
        _call(ros, SetBool, "behavior/emergency_stop", SetBool.Request(data=False))
        ros.spin_until(lambda: feed.speed() > 0.05, 10.0, "the robot moving again")
        assert _call(ros, SetBool, "behavior/pause", SetBool.Request(data=True)).success
        ros.spin_until(lambda: feed.speed() == 0.0 and not feed.statuses[-1].running, 5.0, "the robot paused")
        assert any(e.type == e.TYPE_PAUSE for e in feed.events)
        assert _call(ros, SetBool, "behavior/pause", SetBool.Request(data=False)).success
        ros.spin_until(lambda: feed.speed() > 0.05, 10.0, "the robot moving after the pause")


def test_stale_tracking_stops_the_robot_within_0_2_s(tmp_path):
    with _behavior(tmp_path, "tracking_timeout_s:=0.5"), ros_node("behavior_stale") as ros:
        feed = FakePerception(ros)
        ros.spin_until(lambda: feed.speed() > 0.05, 30.0, f"the robot moving (log {tmp_path})")
        feed.group_on = False
        stale_from_s = feed.last_group_s + 0.5
        first = len(feed.statuses)

        def stopped():
            return next((s for s in feed.statuses[first:] if s.safety_reason == "tracking stale"), None)

        status = ros.spin_until(stopped, 10.0, "the tracking-stale stop")
        delay = stamp_to_s(status.header.stamp) - stale_from_s
        print(f"stale tracking -> stop: {delay * 1e3:.0f} ms after the data became stale")
        assert 0.0 <= delay <= 0.2
        index = feed.statuses.index(status)
        assert all(not s.safety_stop for s in feed.statuses[first:index])  # not stopped before it was stale
        ros.spin_until(lambda: feed.commands and feed.commands[-1].linear.x == 0.0, 2.0, "cmd_vel zero")


def test_events_are_kept_for_late_joiners_and_experiments_start_and_stop(tmp_path):
    from poulbot_msgs.msg import ExperimentEvent
    from poulbot_msgs.srv import SetBehavior, StartExperiment, StopExperiment

    from poulbot.tooling.qos import event_qos

    with _behavior(tmp_path, "trials:=2"), ros_node("behavior_feed") as ros:
        feed = FakePerception(ros, centre=(0.3, 0.3))  # lagging (1 m), so that waiting lasts
        ros.spin_until(lambda: feed.speed() > 0.05, 30.0, f"the robot moving (log {tmp_path})")
        late = []
        ros.node.create_subscription(ExperimentEvent, "experiment/events", late.append, event_qos())
        ros.spin_until(lambda: any(e.type == e.TYPE_SESSION_START for e in late), 10.0, "the kept session start")
        start = next(e for e in late if e.type == e.TYPE_SESSION_START)
        assert start.experiment == "leadership_test" and start.session_id.endswith("_leadership_test")
        assert "2 trial(s)" in start.description

        answer = _call(ros, SetBehavior, "behavior/set_behavior", SetBehavior.Request(behavior="waiting"))
        assert answer.success, answer.message
        ros.spin_until(lambda: feed.statuses[-1].phase == "waiting", 5.0, "the waiting state")
        bad = _call(ros, SetBehavior, "behavior/set_behavior", SetBehavior.Request(behavior="dance"))
        assert not bad.success and "unknown behaviour 'dance'" in bad.message and "random_walk" in bad.message
        from diagnostic_msgs.msg import KeyValue

        answer = _call(ros, SetBehavior, "behavior/set_behavior", SetBehavior.Request(
            behavior="goal_following", parameters=[KeyValue(key="target", value="centre"),
                                                   KeyValue(key="speed_mps", value="0.05")]))
        assert answer.success, answer.message
        ros.spin_until(lambda: feed.statuses[-1].experiment == "manual_goal_following"
                       and abs(feed.speed() - 0.05) < 1e-6, 10.0, "the robot heading for the centre at 5 cm/s")
        bad = _call(ros, SetBehavior, "behavior/set_behavior", SetBehavior.Request(
            behavior="rest", parameters=[KeyValue(key="speed_mps", value="0.1")]))
        assert not bad.success and "rest has no parameter 'speed_mps'" in bad.message
        # Issue 21: a request checks the same ranges and types as the parameters.
        bad = _call(ros, SetBehavior, "behavior/set_behavior", SetBehavior.Request(
            behavior="goal_following", parameters=[KeyValue(key="speed_mps", value="5.0")]))
        assert not bad.success and "speed_mps = 5.0 is outside its range [0, 0.3]" in bad.message, bad.message
        bad = _call(ros, SetBehavior, "behavior/set_behavior", SetBehavior.Request(
            behavior="goal_following", parameters=[KeyValue(key="speed_mps", value=".nan")]))
        assert not bad.success and "not a finite number" in bad.message, bad.message
        bad = _call(ros, SetBehavior, "behavior/set_behavior", SetBehavior.Request(
            behavior="goal_following", parameters=[KeyValue(key="speed_mps", value="[1, 2]")]))
        assert not bad.success and "is not a number, true/false or a text" in bad.message, bad.message
        assert abs(feed.speed() - 0.05) < 1e-6  # still the accepted behaviour
        bad = _call(ros, StartExperiment, "experiment/start", StartExperiment.Request(trials=20000))
        assert not bad.success and "trials = 20000 is outside the range" in bad.message and "10000" in bad.message
        bad = _call(ros, StartExperiment, "experiment/start", StartExperiment.Request(experiment="/etc/passwd"))
        assert not bad.success and "config/experiments" in bad.message, bad.message

        answer = _call(ros, StartExperiment, "experiment/start",
                       StartExperiment.Request(experiment="individual_test", operator_note="chick 7"))
        assert answer.success and answer.session_id.endswith("_individual_test"), answer.message
        ros.spin_until(lambda: feed.statuses[-1].experiment == "individual_test"
                       and feed.statuses[-1].active_primitive == "random_walk", 5.0, "the individual test")
        ros.spin_until(lambda: any(e.description == "operator note: chick 7" for e in feed.events), 5.0, "the note")
        answer = _call(ros, StopExperiment, "experiment/stop", StopExperiment.Request(reason="chick tired"))
        assert answer.success, answer.message
        ros.spin_until(lambda: any(e.type == e.TYPE_SESSION_END and "chick tired" in e.description
                                   for e in feed.events), 5.0, "the session end")
        ros.spin_until(lambda: not feed.statuses[-1].running and feed.speed() == 0.0, 5.0, "the robot idle")
        missing = _call(ros, StartExperiment, "experiment/start", StartExperiment.Request(experiment="nope"))
        assert not missing.success and "no such experiment file" in missing.message
        from diagnostic_msgs.msg import DiagnosticArray

        from poulbot.tooling.qos import state_qos

        refused = []
        ros.node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: refused.extend(
            int(kv.value) for s in m.status for kv in s.values if kv.key == "service request refused"), state_qos())
        ros.spin_until(lambda: refused and refused[-1] == 8, 5.0, "the refused requests counted in /diagnostics")


def test_a_bad_experiment_file_stops_the_node_with_the_reason(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("states:\n  a:\n    transitions: [{when: group_neer, to: a}]\n")
    result = subprocess.run(["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", "-p",
                             f"experiment:={bad}"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "unknown name 'group_neer'" in result.stderr and "group_near" in result.stderr, result.stderr
