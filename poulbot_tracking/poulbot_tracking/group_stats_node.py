"""group_stats: the group's centre of mass, dispersion and distance to each robot, for every tracked frame."""
from __future__ import annotations

from poulbot_msgs.msg import GroupState, RobotDetectionArray, TrackedChickArray
from rclpy.node import Node

from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import sensor_qos, state_qos
from poulbot.tooling.ros_params import ParamSpec, ParameterNode
from poulbot.tooling.stamps import stamp_to_ns
from poulbot.tracking.group_stats import group_statistics
from poulbot_tracking.conversions import group_state_message, robot_positions, tracked_positions

PARAMETERS = [
    ParamSpec("robot_pose_timeout_s", 0.5, "a robot pose older than this is not used for the robot-group distance",
              range=(0.05, 10.0)),
]


class GroupStatsNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("group_stats", PARAMETERS, **node_kwargs)
        self.last_robots: RobotDetectionArray | None = None
        self.group_pub = self.create_publisher(GroupState, "tracking/group", state_qos())
        self.create_subscription(RobotDetectionArray, "vision/robots", self._on_robots, sensor_qos())
        self.create_subscription(TrackedChickArray, "tracking/chicks", self._on_chicks, state_qos())

    def _on_robots(self, message: RobotDetectionArray) -> None:
        self.last_robots = message

    def _fresh_robots(self, stamp) -> RobotDetectionArray | None:
        if self.last_robots is None:
            return None
        age_s = (stamp_to_ns(stamp) - stamp_to_ns(self.last_robots.header.stamp)) * 1e-9
        return self.last_robots if abs(age_s) <= self.params.values["robot_pose_timeout_s"] else None

    def _on_chicks(self, message: TrackedChickArray) -> None:
        robot_ids, robots = robot_positions(self._fresh_robots(message.header.stamp))
        stats = group_statistics(tracked_positions(message), robots)
        self.group_pub.publish(group_state_message(stats, robot_ids, message.header))


main = main_for(GroupStatsNode)
