"""The decision's input stamp runs through the tracker: BehaviorStatus.input_stamp names the camera frame the
decision fully reflects, i.e. one whose tracking/group state the behaviour had used (not merely the robot pose,
which the detector answers sooner), so that the latency bench measures camera -> detector -> tracker ->
behaviour -> command.

1. The behaviour node alone, fed a pose that is newer than the group state (a tracker lagging 0.5 s): every
   status names a group state's stamp, never the newer pose's (once a group state has come).
2. The real graph (simulator camera -> detector -> tracker -> behaviour): every status names a camera frame
   the tracker answered on tracking/group.
"""
from __future__ import annotations

import math

import pytest

from poulbot.tooling.stamps import stamp_to_ns
from test.helpers.closed_loop import closed_loop
from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph

TRACKER_LAG_NS = 500_000_000


def test_the_status_names_the_group_states_frame_not_the_newer_pose(tmp_path):
    from poulbot_msgs.msg import BehaviorStatus, GroupState, RobotDetection, RobotDetectionArray

    from poulbot.tooling.qos import sensor_qos, state_qos

    pose_stamps, group_stamps, named = set(), set(), []
    behavior = ["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", "-p",
                "experiment:=leadership_test", "-p", "react_after_s:=1000.0"]
    with process(behavior, tmp_path / "behavior.log"), ros_node("stamp_feed") as ros:
        robots_pub = ros.node.create_publisher(RobotDetectionArray, "vision/robots", sensor_qos())
        group_pub = ros.node.create_publisher(GroupState, "tracking/group", state_qos())
        ros.node.create_subscription(BehaviorStatus, "behavior/status",
                                     lambda m: named.append(stamp_to_ns(m.input_stamp)), state_qos(depth=100))

        def publish():
            now = ros.node.get_clock().now()
            detection = RobotDetection(robot_id="poulbot1", status=RobotDetection.STATUS_OK)
            detection.pose.pose.position.x = detection.pose.pose.position.y = 1.0
            detection.pose.pose.orientation.w = 1.0
            robots = RobotDetectionArray(robots=[detection])
            robots.header.stamp = now.to_msg()
            robots_pub.publish(robots)
            pose_stamps.add(now.nanoseconds)
            group = GroupState(count=6, dispersion_m=0.1, robot_ids=["poulbot1"],
                               robot_group_distance_m=[math.hypot(0.1, 0.1)])
            group.centre.x = group.centre.y = 0.9
            group_stamp = now.nanoseconds - TRACKER_LAG_NS
            group.header.stamp.sec, group.header.stamp.nanosec = divmod(group_stamp, 1_000_000_000)
            group_pub.publish(group)
            group_stamps.add(group_stamp)

        ros.node.create_timer(0.05, publish)
        ros.spin_until(lambda: len([s for s in named if s in group_stamps]) >= 20, 60.0,
                       f"20 statuses naming a group state's frame (log {tmp_path / 'behavior.log'})")
        # Before its first group state the node has only the pose to go by (a robot without a tracker).
        first = next(i for i, s in enumerate(named) if s in group_stamps)
        answered = named[first:]
        assert not set(answered) & pose_stamps, "a status named the pose's newer frame"
        assert set(answered) <= group_stamps


def test_in_the_graph_every_status_names_a_frame_the_tracker_answered(tmp_path):
    from poulbot_msgs.msg import BehaviorStatus, GroupState

    from poulbot.tooling.qos import state_qos

    group_stamps: set[int] = set()
    named: list[int] = []
    with closed_loop(tmp_path, "group_test", {"react_after_s": 1000.0}, real_time_factor=1.0), \
            ros_node("full_loop_observer") as ros:
        ros.node.create_subscription(GroupState, "tracking/group",
                                     lambda m: group_stamps.add(stamp_to_ns(m.header.stamp)), state_qos(depth=50))
        ros.node.create_subscription(BehaviorStatus, "behavior/status",
                                     lambda m: named.append(stamp_to_ns(m.input_stamp)), state_qos(depth=50))
        # Statuses on group states published before this observer matched the tracker are left out.
        def seen_frames():
            return sorted({s for s in named if s and group_stamps and s >= min(group_stamps)})

        ros.spin_until(lambda: len(seen_frames()) >= 10, 180.0,
                       f"statuses naming 10 camera frames after the observer's first group state (logs in {tmp_path})")
        frames = seen_frames()
        # The observer's own copy of a group state may come a little after the status that used it.
        ros.spin_until(lambda: max(group_stamps, default=0) >= frames[-1], 10.0, "the tracker's newest answer")
        assert set(frames) <= group_stamps, f"frames never answered by the tracker: {set(frames) - group_stamps}"
