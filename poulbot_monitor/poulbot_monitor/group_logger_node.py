"""group_logger: writes every `tracking/group` message to a CSV file, one row per frame, flushed as it goes
so that a killed run keeps what it logged."""
from __future__ import annotations

import csv
import os
from pathlib import Path

from poulbot_msgs.msg import GroupState
from rclpy.node import Node

from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import state_qos
from poulbot.tooling.ros_params import ParamSpec, ParameterNode
from poulbot.tooling.stamps import stamp_to_s

PARAMETERS = [
    ParamSpec("output_csv", "", "CSV file to write; empty = group.csv in the run folder ($POULBOT_RUN_DIR) or "
              "the current directory", read_only=True),
]
COLUMNS = ["stamp_s", "count", "centre_x_m", "centre_y_m", "dispersion_m", "max_distance_to_centre_m",
           "robot_id", "robot_group_distance_m"]


class GroupLoggerNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("group_logger", PARAMETERS, **node_kwargs)
        p = self.params.values
        path = Path(p["output_csv"] or Path(os.environ.get("POULBOT_RUN_DIR", ".")) / "group.csv")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.file = open(path, "w", newline="")
        self.writer = csv.writer(self.file)
        self.writer.writerow(COLUMNS)
        self.rows = 0
        self.create_subscription(GroupState, "tracking/group", self._on_group, state_qos(depth=50))
        self.get_logger().info(f"writing {path}")

    def _on_group(self, message: GroupState) -> None:
        stamp_s = stamp_to_s(message.header.stamp)
        robot_id = message.robot_ids[0] if message.robot_ids else ""
        distance = message.robot_group_distance_m[0] if len(message.robot_group_distance_m) else float("nan")
        self.writer.writerow([f"{stamp_s:.3f}", message.count, f"{message.centre.x:.4f}", f"{message.centre.y:.4f}",
                              f"{message.dispersion_m:.4f}", f"{message.max_distance_to_centre_m:.4f}", robot_id,
                              f"{distance:.4f}"])
        self.file.flush()
        self.rows += 1

    def close(self) -> None:
        self.file.close()
        print(f"{self.rows} rows in {self.path}", flush=True)  # the ROS context may be shut down by now


main = main_for(GroupLoggerNode)
