"""Issue 21: one message stamped in the future must not switch the stale-data stop off. Real processes over DDS:
arena_sim (the robot, /clock) and the behaviour node (the leadership test); this test is the perception, relaying
the simulator's truth as `vision/robots` and `tracking/group`. Once the robot leads, one `vision/robots` and one
`tracking/group` stamped an hour ahead, then silence: `cmd_vel` must be zero within 0.7 s and stay zero, and the
two messages are counted in /diagnostics as "stamp in the future". On the wall clock and on sim time."""
from __future__ import annotations

import math
import time

import pytest

from poulbot.tooling.stamps import stamp_to_s
from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph

STOP_WITHIN_S = 0.7
FUTURE_S = 3600.0


class TruthRelay:
    """Ideal perception from sim/ground_truth, stamped with the truth's sim time or with this node's wall clock."""

    def __init__(self, ros, sim_time: bool):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Twist
        from poulbot_msgs.msg import BehaviorStatus, GroundTruthAgentArray, GroupState, RobotDetectionArray

        from poulbot.tooling.qos import sensor_qos, state_qos

        self.ros, self.sim_time, self.on = ros, sim_time, True
        self.last_stamp = None
        self.commands, self.statuses, self.diagnostics = [], [], []  # (monotonic receive time, message)
        self.robots_pub = ros.node.create_publisher(RobotDetectionArray, "vision/robots", sensor_qos())
        self.group_pub = ros.node.create_publisher(GroupState, "tracking/group", state_qos())
        ros.node.create_subscription(GroundTruthAgentArray, "sim/ground_truth", self._on_truth, state_qos())
        ros.node.create_subscription(Twist, "poulbot1/cmd_vel", lambda m: self.commands.append((time.monotonic(), m)),
                                     state_qos(depth=100))
        ros.node.create_subscription(BehaviorStatus, "behavior/status",
                                     lambda m: self.statuses.append((time.monotonic(), m)), state_qos(depth=100))
        ros.node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, state_qos(depth=20))

    def _on_truth(self, truth) -> None:
        robot = next(a for a in truth.agents if a.kind == a.KIND_ROBOT)
        self.pose = (robot.x_m, robot.y_m, robot.heading_rad)
        stamp = truth.header.stamp if self.sim_time else self.ros.node.get_clock().now().to_msg()
        self.last_stamp = stamp
        if self.on:
            self.publish(stamp)

    def publish(self, stamp) -> None:
        from poulbot_msgs.msg import GroupState, RobotDetection, RobotDetectionArray

        from poulbot import geometry

        x, y, heading = self.pose
        detection = RobotDetection(robot_id="poulbot1", status=RobotDetection.STATUS_OK)
        detection.pose.pose.position.x, detection.pose.pose.position.y = x, y
        o = detection.pose.pose.orientation
        o.x, o.y, o.z, o.w = geometry.yaw_to_quaternion(heading)
        robots = RobotDetectionArray(robots=[detection])
        robots.header.stamp = stamp
        # The group just behind the robot: it leads, and never has to wait.
        group = GroupState(count=6, dispersion_m=0.1, robot_ids=["poulbot1"], robot_group_distance_m=[0.1])
        group.centre.x, group.centre.y = x - 0.07, y - 0.07
        group.header.stamp = stamp
        self.robots_pub.publish(robots)
        self.group_pub.publish(group)

    def speed(self) -> float:
        return self.commands[-1][1].linear.x if self.commands else math.nan

    def future_refusals(self) -> int:
        counts = [int(kv.value) for d in self.diagnostics for s in d.status if s.name.startswith("/behavior")
                  for kv in s.values if kv.key == "stamp in the future"]
        return max(counts, default=0)


@pytest.mark.parametrize("sim_time", [False, True], ids=["wall_clock", "sim_time"])
def test_one_future_stamped_message_then_silence_stops_the_robot_within_0_7_s(tmp_path, sim_time):
    from builtin_interfaces.msg import Time

    clock = ["-p", f"use_sim_time:={str(sim_time).lower()}"]
    sim = ["poulbot", "run", "poulbot_sim", "arena_sim", "--ros-args", "-p", "chick_count:=0", "-p",
           "publish_rate_hz:=20.0"]
    behavior = ["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", "-p", "experiment:=leadership_test",
                "-p", "react_after_s:=1000.0", "-p", "pose_timeout_s:=0.5", "-p", "tracking_timeout_s:=0.5", *clock]
    with process(sim, tmp_path / "sim.log"), process(behavior, tmp_path / "behavior.log"), \
            ros_node("stale_stop_probe") as ros:
        feed = TruthRelay(ros, sim_time)
        ros.spin_until(lambda: feed.speed() > 0.05, 60.0, f"the robot leading (logs in {tmp_path})")

        feed.on = False
        last = feed.last_stamp
        future = Time(sec=last.sec + int(FUTURE_S), nanosec=last.nanosec)
        feed.publish(future)
        sent_s = time.monotonic()
        sent_node_s = stamp_to_s(last)  # the node clock's time when it was sent (about)

        def first_zero():
            return next((t for t, c in feed.commands if t >= sent_s and c.linear.x == 0.0), None)

        zero_s = ros.spin_until(first_zero, 10.0, "cmd_vel at zero after the future-stamped messages and silence")
        status = ros.spin_until(lambda: next((s for t, s in feed.statuses if t >= sent_s and s.safety_stop), None),
                                5.0, "the safety stop in behavior/status")
        stop_node_s = stamp_to_s(status.header.stamp)
        print(f"{'sim time' if sim_time else 'wall clock'}: cmd_vel zero {(zero_s - sent_s) * 1e3:.0f} ms (wall) "
              f"after one +1 h vision/robots and tracking/group then silence; safety stop "
              f"'{status.safety_reason}' at {(stop_node_s - sent_node_s) * 1e3:.0f} ms on the node's clock")
        assert status.safety_reason in ("robot pose stale", "tracking stale")
        # Judged on the node's clock (the status it stamped when it stopped, against the last good stamp before
        # the future one): under sim time the 0.5 s timeouts are sim seconds, and on the wall clock this leaves
        # out how late this test's own loop takes the command on a loaded machine.
        assert stop_node_s - sent_node_s <= STOP_WITHIN_S

        # And it stays stopped (the bug drove on for the 23 s watched): 40 more commands (2 s), all zero.
        stopped = next(i for i, (t, c) in enumerate(feed.commands) if t == zero_s)
        ros.spin_until(lambda: len(feed.commands) > stopped + 40, 10.0, "40 more commands")
        assert all(c.linear.x == 0.0 for _t, c in feed.commands[stopped:])
        ros.spin_until(lambda: feed.future_refusals() >= 2, 5.0, "the two refusals counted in /diagnostics")
        assert feed.future_refusals() == 2
