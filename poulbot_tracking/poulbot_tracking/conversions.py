"""Messages <-> core types for the tracking nodes."""
from __future__ import annotations

import numpy as np
from poulbot_msgs.msg import GroupState, RobotDetection, RobotDetectionArray, TrackedChick, TrackedChickArray

from poulbot.tooling.stamps import stamp_to_s
from poulbot.tracking.group_stats import GroupStatistics
from poulbot.tracking.retrack import foreground_arrays  # noqa: F401  (the same fields live and in bags)


def tracked_positions(message: TrackedChickArray) -> np.ndarray:
    """(N, 2) positions of the chicks that count for the group: confirmed and coasting tracks."""
    counted = (TrackedChick.STATUS_CONFIRMED, TrackedChick.STATUS_COASTING)
    points = [(c.pose.pose.position.x, c.pose.pose.position.y) for c in message.chicks if c.status in counted]
    return np.array(points, dtype=float).reshape(-1, 2)


def robot_positions(message: RobotDetectionArray | None) -> tuple[list[str], np.ndarray]:
    if message is None:
        return [], np.empty((0, 2))
    # A pose that is not finite is no sighting (the tracker refuses frames with non-finite robot positions).
    found = [r for r in message.robots if r.status == RobotDetection.STATUS_OK
             and np.isfinite((r.pose.pose.position.x, r.pose.pose.position.y)).all()]
    return [r.robot_id for r in found], np.array(
        [(r.pose.pose.position.x, r.pose.pose.position.y) for r in found], dtype=float).reshape(-1, 2)


def group_state_message(stats: GroupStatistics, robot_ids: list[str], header) -> GroupState:
    message = GroupState(header=header, count=stats.count, dispersion_m=float(stats.dispersion_m),
                         max_distance_to_centre_m=float(stats.max_distance_to_centre_m),
                         robot_ids=list(robot_ids),
                         robot_group_distance_m=[float(d) for d in stats.robot_group_distance_m])
    message.centre.x, message.centre.y = (float(v) for v in stats.centre_m)
    message.centre.z = 0.0
    cov = stats.covariance_m2
    message.covariance_m2 = [float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 1])]
    return message


def tracked_chicks_message(tracks, header, frame_number: int, feature_height_m: float) -> TrackedChickArray:
    from poulbot import geometry

    message = TrackedChickArray(header=header, frame_number=frame_number)
    now = stamp_to_s(header.stamp)
    for track in tracks:
        chick = TrackedChick(id=track.track_id, status=track.status, age_s=float(now - track.born_s),
                             time_since_seen_s=float(max(0.0, now - track.last_seen_s)),
                             confidence=float(track.confidence), u_px=float("nan"), v_px=float("nan"),
                             area_m2=float(track.area_m2))
        position = chick.pose.pose.position
        position.x, position.y, position.z = float(track.position[0]), float(track.position[1]), feature_height_m
        heading = float(np.arctan2(track.velocity[1], track.velocity[0]))
        o = chick.pose.pose.orientation
        o.x, o.y, o.z, o.w = geometry.yaw_to_quaternion(heading)
        chick.pose.covariance[0] = float(track.covariance[0, 0])
        chick.pose.covariance[1] = chick.pose.covariance[6] = float(track.covariance[0, 1])
        chick.pose.covariance[7] = float(track.covariance[1, 1])
        chick.velocity.twist.linear.x, chick.velocity.twist.linear.y = (float(v) for v in track.velocity)
        message.chicks.append(chick)
    return message
