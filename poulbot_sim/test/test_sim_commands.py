"""The simulators' command inputs (cmd_vel, leds, call) refuse what the real robot's bridge refuses, count it,
and go on obeying the next valid command: the nodes in-process, their subscription callbacks called as the
executor calls them."""
from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from poulbot_msgs.msg import LedPattern, SoundCall
from std_msgs.msg import ColorRGBA

from poulbot.tooling.node_health import health_of
from test.helpers.ros_testing import rclpy_context as own_rclpy_context


@pytest.fixture
def rclpy_context():
    with own_rclpy_context() as context:
        yield context


def _twist(linear: float, angular: float) -> Twist:
    message = Twist()
    message.linear.x, message.angular.z = linear, angular
    return message


def _led(intensity=1.0, blink_period_s=0.0, name="bad", green=1.0) -> LedPattern:
    return LedPattern(pattern_name=name, intensity=intensity, blink_period_s=blink_period_s,
                      colors=[ColorRGBA(r=0.0, g=green, b=0.0, a=1.0)] * 72)


def _call(**fields) -> SoundCall:
    values = dict(action=SoundCall.ACTION_PLAY, sound_name="maternal", duration_s=0.2, repetition_rate_hz=1.0,
                  repetitions=2, volume=0.5)
    return SoundCall(**{**values, **fields})


def test_mujoco_sim_refuses_bad_commands_counts_them_and_obeys_the_next(rclpy_context):
    from rclpy.parameter import Parameter

    from poulbot_sim.mujoco_sim_node import MujocoSimNode

    node = MujocoSimNode(context=rclpy_context, parameter_overrides=[
        Parameter("publish_images", value=False), Parameter("chick_count", value=0)])
    try:
        arena = node.arena
        robot_id = next(iter(arena.robots))
        robot = arena.robots[robot_id]
        node._on_cmd_vel(robot_id, _twist(0.2, 0.0))
        node._on_cmd_vel(robot_id, _twist(math.nan, 0.0))  # before: a NaN target, then NaN physics
        node._on_cmd_vel(robot_id, _twist(0.1, math.inf))
        for _ in range(20):
            arena.step_control()
        assert np.all(np.isfinite(arena.robot_poses())) and np.all(np.isfinite(arena.robot_velocities()))
        assert np.abs(arena.robot_velocities()[0, :2]).max() < 0.05  # stopped (decelerating to 0)

        node._on_leds(robot_id, _led(1.0, 0.0, "good"))
        for bad in (_led(1.0, 40.0), _led(1.0, math.nan), _led(math.nan), _led(2.0), _led(green=-0.5)):
            node._on_leds(robot_id, bad)
        assert robot.pattern_name == "good" and robot.led_intensity == 1.0
        node._on_leds(robot_id, _led(0.5, 1.0, "next"))
        assert robot.pattern_name == "next" and robot.led_intensity == 0.5

        for bad in (_call(volume=math.nan), _call(duration_s=100.0), _call(action=9), _call(repetitions=10**6)):
            node._on_call(robot_id, bad)
        assert not robot.sound.sound_name
        node._on_call(robot_id, _call())
        assert robot.sound.sound_name == "maternal"
        assert health_of(node).counts == {"cmd_vel not finite": 2, "leds out of range": 5, "call out of range": 4}
    finally:
        node.close()
        node.destroy_node()


def test_arena_sim_refuses_a_speed_that_is_not_finite_and_stops(rclpy_context):
    from poulbot_sim.arena_sim_node import ArenaSimNode

    node = ArenaSimNode(context=rclpy_context)
    try:
        robot = node.sim.robot
        node._on_cmd_vel(_twist(0.2, 0.5))
        node._on_cmd_vel(_twist(math.nan, 0.5))
        node._on_cmd_vel(_twist(0.2, -math.inf))
        for _ in range(50):
            node.sim.step(0.02)
        assert np.all(np.isfinite(robot.pose)) and np.allclose(robot.velocity, 0.0)
        for _ in range(100):
            node._on_cmd_vel(_twist(5.0, 0.0))  # finite: clamped to the limit
            node.sim.step(0.02)
        assert robot.velocity[0] == pytest.approx(robot.limits.max_linear_mps)
        assert health_of(node).counts == {"cmd_vel not finite": 2}
    finally:
        node.destroy_node()
