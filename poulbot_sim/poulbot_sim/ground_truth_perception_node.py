"""ground_truth_perception: an ideal perception stage for tests and rehearsals. It turns the simulator's
ground truth into what vision and tracking would publish (`vision/robots`, `tracking/chicks`, and the
`tracking/group` that group_stats computes from them), optionally blurred by position noise, so that behaviour
and analysis can be exercised without the camera pipeline."""
from __future__ import annotations

import numpy as np
from poulbot_msgs.msg import (GroundTruthAgent, GroundTruthAgentArray, GroupState, RobotDetectionArray,
                              TrackedChickArray)
from rclpy.node import Node

from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import sensor_qos, state_qos
from poulbot.tooling.ros_params import ParamSpec, ParameterNode
from poulbot.tracking.group_stats import group_statistics
from poulbot_sim.conversions import perceived_chick, perceived_robot
from poulbot_tracking.conversions import group_state_message, robot_positions, tracked_positions

PARAMETERS = [
    ParamSpec("position_noise_m", 0.0, "standard deviation of the noise added to chick positions",
              range=(0.0, 0.2)),
    ParamSpec("seed", 0, "seed of the noise", range=(0, 2**31 - 1), read_only=True),
    ParamSpec("publish_robots", True, "publish vision/robots too (off when the real detector runs)",
              read_only=True),
    ParamSpec("publish_chicks", True, "publish tracking/chicks too (off when the real tracker runs)",
              read_only=True),
    ParamSpec("publish_group", True, "publish tracking/group from the perceived chicks and robots too (off when "
              "group_stats runs)", read_only=True),
]


class GroundTruthPerceptionNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("ground_truth_perception", PARAMETERS, **node_kwargs)
        self.rng = np.random.default_rng(self.params.values["seed"])
        self.frame_number = 0
        self.robots_pub = self.create_publisher(RobotDetectionArray, "vision/robots", sensor_qos())
        self.chicks_pub = self.create_publisher(TrackedChickArray, "tracking/chicks", state_qos())
        self.group_pub = self.create_publisher(GroupState, "tracking/group", state_qos())
        self.create_subscription(GroundTruthAgentArray, "sim/ground_truth", self._on_truth, state_qos())

    def _on_truth(self, truth: GroundTruthAgentArray) -> None:
        sigma = self.params.values["position_noise_m"]
        robots = RobotDetectionArray(header=truth.header, frame_number=self.frame_number)
        chicks = TrackedChickArray(header=truth.header, frame_number=self.frame_number)
        for agent in truth.agents:
            if agent.kind == GroundTruthAgent.KIND_ROBOT:
                robots.robots.append(perceived_robot(agent))
            elif agent.visible:
                chicks.chicks.append(perceived_chick(agent, sigma, self.rng))
        if self.params.values["publish_robots"]:
            self.robots_pub.publish(robots)
        if self.params.values["publish_chicks"]:
            self.chicks_pub.publish(chicks)
        if self.params.values["publish_group"]:
            robot_ids, robot_xy = robot_positions(robots)
            stats = group_statistics(tracked_positions(chicks), robot_xy)
            self.group_pub.publish(group_state_message(stats, robot_ids, truth.header))
        self.frame_number += 1


main = main_for(GroundTruthPerceptionNode)
