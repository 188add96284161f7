"""The project's QoS classes (DESIGN.md "Topics"): sensor data best effort, state and commands reliable,
events transient local so that a late joiner (a recorder, the monitor) still gets the session's history."""
from __future__ import annotations


def sensor_qos(depth: int = 5):
    from rclpy.qos import QoSProfile, qos_profile_sensor_data

    return QoSProfile(depth=depth, reliability=qos_profile_sensor_data.reliability,
                      durability=qos_profile_sensor_data.durability, history=qos_profile_sensor_data.history)


def state_qos(depth: int = 10):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST)


def command_qos():
    """Commands (cmd_vel): reliable, depth 1: only the newest command matters."""
    return state_qos(depth=1)


def event_qos(depth: int = 100):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)


def bag_profile(qos):
    """rclpy QoSProfile of a rosbags Qos from a bag's metadata (reliability, durability, history, depth: the
    policies that decide matching and delivery); rmw's enum values are the same on both sides."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    keep_all = qos.history.value == HistoryPolicy.KEEP_ALL.value
    return QoSProfile(history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST, depth=max(1, qos.depth),
                      reliability=ReliabilityPolicy(qos.reliability.value),
                      durability=DurabilityPolicy(qos.durability.value))
