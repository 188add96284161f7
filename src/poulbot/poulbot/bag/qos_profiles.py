"""QoS in bags: the offered profiles stored in metadata (rosbags' Qos), and the rules that pick the recorder's
and the player's profile from them. Enum values are rmw's, shared by rclpy and rosbags, so any object with
rclpy QoSProfile's attributes converts without importing rclpy here (the way back is tooling.qos.bag_profile)."""
from __future__ import annotations

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from poulbot.tooling.stamps import split_ns

# Depth of the recorder's and player's queues: deep enough that a burst (a disk stall, a slow callback) is
# absorbed instead of dropped; DDS allocates samples only as they are used.
RECORD_DEPTH = 100


def _time(nanoseconds: int) -> QosTime:
    sec, nsec = split_ns(nanoseconds)
    return QosTime(sec=sec, nsec=nsec)


def offered_qos(profile) -> Qos:
    """rosbags' Qos of an rclpy QoSProfile (e.g. TopicEndpointInfo.qos_profile of a publisher)."""
    return Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)),
               deadline=_time(profile.deadline.nanoseconds), lifespan=_time(profile.lifespan.nanoseconds),
               liveliness=QosLiveliness(int(profile.liveliness)),
               liveliness_lease_duration=_time(profile.liveliness_lease_duration.nanoseconds),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def matching_qos(offered: list[Qos], depth: int = RECORD_DEPTH) -> Qos:
    """A subscription profile that connects to every one of these publishers (topic_tools' rule): reliable only
    if all of them are reliable, transient local only if all of them are; otherwise best effort, volatile."""
    reliable = bool(offered) and all(q.reliability == QosReliability.RELIABLE for q in offered)
    transient = bool(offered) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)
    return Qos(history=QosHistory.KEEP_LAST, depth=depth,
               reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               durability=QosDurability.TRANSIENT_LOCAL if transient else QosDurability.VOLATILE,
               deadline=QosTime(0, 0), lifespan=QosTime(0, 0), liveliness=QosLiveliness.SYSTEM_DEFAULT,
               liveliness_lease_duration=QosTime(0, 0), avoid_ros_namespace_conventions=False)


def playback_qos(offered: list[Qos], depth: int = RECORD_DEPTH) -> Qos:
    """The player offers what the recorded publishers offered: reliable and transient local when they all
    did, so that reliable and late-joining subscribers of the original graph still connect."""
    return matching_qos(offered, depth)
