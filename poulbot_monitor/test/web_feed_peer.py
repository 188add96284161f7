"""A light camera-rate feed for the web monitor's rate test, in its own process: `tracking/chicks` (--chicks
tracks on circles of their own), `tracking/group`, `vision/robots`, `<robot>/state` and `<robot>/leds`, all
at --rate Hz on a wall timer (frame_number counts the frames), until SIGINT/SIGTERM.

    python poulbot_monitor/test/web_feed_peer.py --chicks 30 --rate 10
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import rclpy

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from poulbot import geometry  # noqa: E402
from poulbot.tooling.qos import sensor_qos, state_qos  # noqa: E402
from test.helpers.ros_testing import spin_until_stopped  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--chicks", type=int, default=30)
    parser.add_argument("--rate", type=float, default=10.0)
    parser.add_argument("--robot", default="poulbot1")
    args = parser.parse_args()

    from poulbot_msgs.msg import (GroupState, LedPattern, RobotDetection, RobotDetectionArray, RobotState,
                                  TrackedChick, TrackedChickArray)
    from std_msgs.msg import ColorRGBA

    rclpy.init()
    node = rclpy.create_node("web_feed_peer")
    chicks_pub = node.create_publisher(TrackedChickArray, "tracking/chicks", state_qos())
    group_pub = node.create_publisher(GroupState, "tracking/group", state_qos())
    robots_pub = node.create_publisher(RobotDetectionArray, "vision/robots", sensor_qos())
    state_pub = node.create_publisher(RobotState, f"{args.robot}/state", state_qos())
    leds_pub = node.create_publisher(LedPattern, f"{args.robot}/leds", state_qos())
    rng = np.random.default_rng(1)
    centres = rng.uniform(0.5, 2.5, size=(args.chicks, 2))
    radii = rng.uniform(0.05, 0.3, size=args.chicks)
    frame = [0]

    def tick() -> None:
        t = frame[0] / args.rate
        stamp = node.get_clock().now().to_msg()
        angles = 0.5 * t + np.arange(args.chicks)
        positions = centres + radii[:, None] * np.column_stack([np.cos(angles), np.sin(angles)])
        chicks = TrackedChickArray(frame_number=frame[0])
        chicks.header.stamp, chicks.header.frame_id = stamp, "arena"
        for index, (x, y) in enumerate(positions):
            chick = TrackedChick(id=index + 1, status=TrackedChick.STATUS_CONFIRMED, confidence=1.0)
            chick.pose.pose.position.x, chick.pose.pose.position.y = float(x), float(y)
            chicks.chicks.append(chick)
        robot_xy = (1.5 + math.cos(0.2 * t), 1.5 + math.sin(0.2 * t))
        robot = RobotDetection(robot_id=args.robot, status=RobotDetection.STATUS_OK, markers_seen=3)
        robot.pose.pose.position.x, robot.pose.pose.position.y = robot_xy
        qx, qy, qz, qw = geometry.yaw_to_quaternion(0.2 * t + math.pi / 2)
        robot.pose.pose.orientation.x, robot.pose.pose.orientation.y = qx, qy
        robot.pose.pose.orientation.z, robot.pose.pose.orientation.w = qz, qw
        robots = RobotDetectionArray(frame_number=frame[0], robots=[robot])
        robots.header = chicks.header
        centre = positions.mean(axis=0)
        group = GroupState(count=args.chicks, robot_ids=[args.robot],
                           dispersion_m=float(np.sqrt(((positions - centre) ** 2).sum(axis=1).mean())),
                           robot_group_distance_m=[float(math.dist(robot_xy, centre))])
        group.header = chicks.header
        group.centre.x, group.centre.y = float(centre[0]), float(centre[1])
        robots_pub.publish(robots)
        group_pub.publish(group)
        chicks_pub.publish(chicks)
        if frame[0] % int(args.rate) == 0:
            state_pub.publish(RobotState(robot_id=args.robot, link=RobotState.LINK_SIMULATED, behavior="random_walk",
                                         battery_voltage_v=4.0, battery_percentage=0.8, motors_enabled=True))
            leds = LedPattern(pattern_name="imprinting", intensity=1.0,
                              colors=[ColorRGBA(r=1.0, g=0.0, b=0.0, a=1.0)] * 72)
            leds.header.stamp = stamp
            leds_pub.publish(leds)
        frame[0] += 1

    node.create_timer(1.0 / args.rate, tick)
    spin_until_stopped(node)


if __name__ == "__main__":
    main()
