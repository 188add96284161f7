"""An experiment YAML's rotating LED pattern, end to end over DDS: the behaviour node (its own process) runs a
colour primitive naming the pattern, sends it on poulbot1/leds, and the mujoco_sim node (in this process, so that
its arena can be read) shows it turning: at two times the LED geoms hold what led_patterns predicts from the YAML
alone, and the lit sector has moved counter-clockwise."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
import yaml

from poulbot.robot.body import LED_RING_COUNT, LEDS_PER_RING
from test.helpers.ros_testing import process
from test.helpers.ros_testing import rclpy_context as own_rclpy_context

pytestmark = pytest.mark.graph

PRIMITIVE_INTENSITY = 0.5
EXPERIMENT = {
    "experiment": {"name": "spinning_sector", "require_tracking": False},
    "led_patterns": {"spin": {
        "colour": [0.0, 0.0, 0.2],
        "rotation": {"speed_rps": 0.5, "direction": "counter_clockwise"},
        "sectors": [{"from_deg": -15, "to_deg": 15, "colour": [1.0, 0.0, 0.0]}],
        "rings": {2: {"rotation": {"speed_rps": 0.0}}},  # the bottom ring still: rotation per ring
    }},
    "primitives": {"show": {"primitive": "colour_pattern", "pattern_name": "spin",
                            "intensity": PRIMITIVE_INTENSITY}},
    "states": {"showing": {"do": ["show", "stop"]}},
}


def _spin_until(executor, predicate, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        if predicate():
            return
    raise TimeoutError(f"timed out after {timeout_s:g} s waiting for {what}")


def _robot_pose_publisher(node, pose=(1.0, 1.0, 0.0)):
    """vision/robots at 20 Hz, stamped now, as the detector would: the behaviour halts without a fresh pose."""
    from poulbot_msgs.msg import RobotDetection, RobotDetectionArray

    from poulbot import geometry
    from poulbot.tooling.qos import sensor_qos

    publisher = node.create_publisher(RobotDetectionArray, "vision/robots", sensor_qos())

    def publish():
        detection = RobotDetection(robot_id="poulbot1", status=RobotDetection.STATUS_OK)
        detection.pose.pose.position.x, detection.pose.pose.position.y = pose[0], pose[1]
        o = detection.pose.pose.orientation
        o.x, o.y, o.z, o.w = geometry.yaw_to_quaternion(pose[2])
        robots = RobotDetectionArray(robots=[detection])
        robots.header.stamp = node.get_clock().now().to_msg()
        publisher.publish(robots)

    node.create_timer(0.05, publish)


def test_a_rotating_sector_from_the_experiment_yaml_turns_on_the_simulated_robot(tmp_path):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from poulbot.behavior.experiment import Experiment
    from poulbot_sim.mujoco_sim_node import MujocoSimNode

    path = tmp_path / "spinning_sector.yaml"
    path.write_text(yaml.safe_dump(EXPERIMENT))
    declared = Experiment.load(path).led_patterns["spin"]
    behaviour = ["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", "-p", f"experiment:={path}"]
    with own_rclpy_context() as context, process(behaviour, tmp_path / "behavior.log"):
        sim = MujocoSimNode(context=context, parameter_overrides=[
            Parameter("publish_images", value=False), Parameter("chick_count", value=0)])
        feeder = Node("led_pattern_pose_feed", context=context)
        executor = SingleThreadedExecutor(context=context)
        try:
            _robot_pose_publisher(feeder)
            for node in (sim, feeder):
                executor.add_node(node)
            arena = sim.arena
            robot = arena.robots["poulbot1"]
            geoms = arena._led_geoms[list(arena.robots).index("poulbot1")]
            _spin_until(executor, lambda: robot.pattern_name == "spin" and robot.led_pattern is not None, 60.0,
                        f"the simulator showing the experiment's pattern (behaviour log {tmp_path})")
            assert robot.led_pattern.rotation_rps.tolist() == [0.5, 0.5, 0.0]
            intensity = declared.intensity * PRIMITIVE_INTENSITY
            assert robot.led_intensity == pytest.approx(intensity)

            seen = []
            for _ in range(2):
                start_s = arena.time_s
                _spin_until(executor, lambda start_s=start_s: arena.time_s >= start_s + 0.5, 30.0,
                            "half a second of sim time")
                seen.append((arena.time_s, arena.model.geom_rgba[geoms, :3].copy()))
            for time_s, shown in seen:  # an unlit LED is dark grey: 0.1 + 0.9 x colour x intensity
                expected = 0.1 + 0.9 * declared.colours_at(time_s) * intensity
                np.testing.assert_allclose(shown, expected, atol=1e-6, err_msg=f"the LEDs at t = {time_s:.3f} s")

            def red_leds(shown, ring):
                return np.flatnonzero(shown.reshape(LED_RING_COUNT, LEDS_PER_RING, 3)[ring, :, 0] > 0.5).tolist()

            (first_s, first), (second_s, second) = seen
            turned = (math.floor(0.5 * second_s * LEDS_PER_RING) - math.floor(0.5 * first_s * LEDS_PER_RING))
            assert turned >= 6  # half a second at 0.5 rev/s: 6 of 24 LEDs or more
            assert red_leds(second, 0) == sorted((i + turned) % LEDS_PER_RING for i in red_leds(first, 0))
            assert red_leds(first, 2) == red_leds(second, 2) == [0, 1, 23]  # the still ring: -15..15 deg
        finally:
            executor.shutdown()
            feeder.destroy_node()
            sim.close()
            sim.destroy_node()
