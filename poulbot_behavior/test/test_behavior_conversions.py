"""The behaviour node reads its own robot's pose, and only a fitted one."""
import math

from poulbot_msgs.msg import RobotDetection, RobotDetectionArray

from poulbot import geometry
from poulbot_behavior.conversions import robot_pose, twist


def _detection(robot_id, x, y, yaw, status=RobotDetection.STATUS_OK):
    detection = RobotDetection(robot_id=robot_id, status=status)
    detection.pose.pose.position.x, detection.pose.pose.position.y = x, y
    o = detection.pose.pose.orientation
    o.x, o.y, o.z, o.w = geometry.yaw_to_quaternion(yaw)
    return detection


def test_robot_pose_picks_the_named_robot():
    message = RobotDetectionArray(robots=[_detection("poulbot2", 2.0, 2.0, 0.0), _detection("poulbot1", 1.0, 0.5, -1.0)])
    x, y, heading = robot_pose(message, "poulbot1")
    assert (x, y) == (1.0, 0.5) and math.isclose(heading, -1.0)


def test_a_partly_hidden_robot_gives_no_pose():
    message = RobotDetectionArray(robots=[_detection("poulbot1", 1.0, 1.0, 0.0, RobotDetection.STATUS_PARTIAL)])
    assert robot_pose(message, "poulbot1") is None
    assert robot_pose(RobotDetectionArray(), "poulbot1") is None


def test_twist_sets_linear_x_and_angular_z_only():
    message = twist(0.08, -0.5)
    assert (message.linear.x, message.linear.y, message.angular.z) == (0.08, 0.0, -0.5)


def test_led_message_carries_an_experiment_pattern_that_the_simulator_reads_back():
    import numpy as np
    from builtin_interfaces.msg import Time

    from poulbot.behavior.types import LedCommand
    from poulbot.robot.led_patterns import pattern_from_dict, pattern_from_message
    from poulbot_behavior.conversions import led_message

    declared = pattern_from_dict("spin", {
        "intensity": 0.5, "rotation": {"speed_rps": 0.25, "direction": "clockwise"},
        "rings": {1: {"blink_period_s": 2.0}}, "leds": [{"ring": 0, "led": 3, "colour": [0.0, 1.0, 0.0]}]})
    message = led_message(LedCommand("spin", intensity=0.5, pattern=declared), Time())
    assert message.blink_period_s == 0.0 and list(message.ring_blink_period_s) == [0.0, 2.0, 0.0]
    read = pattern_from_message(message)
    assert read.intensity == 0.25 and read.rotation_rps.tolist() == [-0.25] * 3  # the command's 0.5 x the pattern's
    assert read.blink_period_s.tolist() == [0.0, 2.0, 0.0]
    np.testing.assert_array_equal(read.colours, declared.colours)
    plain = pattern_from_message(led_message(LedCommand("imprinting", blink_period_s=0.5), Time()))
    assert plain.blink_period_s.tolist() == [0.5] * 3 and not plain.rotation_rps.any()
