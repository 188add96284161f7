"""The behaviour's perception inputs, checked where they enter: a value the control loop cannot use (NaN where a
number is needed, infinities, positions far beyond any arena, arrays of the wrong length) raises InputRefused,
naming the field and the value, and the node counts it and keeps what it knew (whose age then keeps growing, so
the safety layer stops the robot when nothing good arrives). Plain Python on plain values; the node's message
conversions (poulbot_behavior.conversions) call these with the message fields.

Why each check: a NaN compares false, so a NaN IR range would hide a chick in front and a NaN pose or group
centre would turn every threshold off; an infinite or huge coordinate overflows the geometry into NaN."""
from __future__ import annotations

import math

import numpy as np

from poulbot import geometry
from poulbot.behavior.types import IR_SENSOR_COUNT

# Farther than this from the arena's origin is no position in any arena (and squares of it stay finite).
REACH_M = 1000.0


class InputRefused(ValueError):
    """An input value refused: `kind` is the category counted in /diagnostics, the message says what and why."""

    def __init__(self, kind: str, detail: str):
        super().__init__(detail)
        self.kind = kind
        self.detail = detail


def _coordinate(value, what: str, kind: str) -> float:
    value = float(value)
    if not math.isfinite(value) or abs(value) > REACH_M:
        raise InputRefused(kind, f"{what} = {value!r} m is not a position in the arena (finite, within "
                                 f"{REACH_M:g} m of its origin)")
    return value


def pose(x_m, y_m, qx, qy, qz, qw, robot_id: str) -> np.ndarray:
    """(x, y, heading) of a fitted robot pose, the heading from a quaternion about z."""
    kind = "bad robot pose"
    x, y = _coordinate(x_m, f"{robot_id} x", kind), _coordinate(y_m, f"{robot_id} y", kind)
    q = np.array([qx, qy, qz, qw], dtype=float)
    norm = math.hypot(*q) if np.all(np.isfinite(q)) else math.nan  # hypot: no overflow on the way
    if not (math.isfinite(norm) and 1e-6 < norm < 1e6):
        raise InputRefused(kind, f"{robot_id} orientation {q.tolist()} is not a rotation (a quaternion of finite, "
                                 f"non-zero norm)")
    return np.array([x, y, geometry.quaternion_to_yaw(*(q / norm))])


def group(count, centre_x_m, centre_y_m, dispersion_m, robot_ids, robot_group_distance_m,
          robot_id: str) -> tuple[int, np.ndarray, float, float]:
    """(count, centre (2,), dispersion, this robot's distance to the group: NaN if the frame did not see it)."""
    kind = "bad tracking/group"
    count = int(count)
    if count < 0:
        raise InputRefused(kind, f"count = {count} chicks is negative")
    if count > 0:
        centre = np.array([_coordinate(centre_x_m, "centre.x", kind), _coordinate(centre_y_m, "centre.y", kind)])
    else:
        centre = np.full(2, np.nan)  # no group: whatever the centre says
    dispersion = float(dispersion_m)
    if not (0.0 <= dispersion <= REACH_M or (count == 0 and math.isnan(dispersion))):
        raise InputRefused(kind, f"dispersion_m = {dispersion!r} m with {count} chicks (expected a distance "
                                 f"within {REACH_M:g} m{', or NaN' if count == 0 else ''})")
    robot_ids, distances = list(robot_ids), list(robot_group_distance_m)
    if len(robot_ids) != len(distances):
        raise InputRefused(kind, f"{len(robot_ids)} robot_ids but {len(distances)} robot_group_distance_m: one "
                                 f"distance per robot")
    mine = [float(d) for name, d in zip(robot_ids, distances) if name == robot_id]
    if len(mine) > 1:
        raise InputRefused(kind, f"{robot_id} listed {len(mine)} times in robot_ids")
    distance = mine[0] if mine else math.nan
    if not (math.isnan(distance) or 0.0 <= distance <= REACH_M):
        raise InputRefused(kind, f"robot_group_distance_m of {robot_id} = {distance!r} m (expected a distance "
                                 f"within {REACH_M:g} m, or NaN when unknown)")
    return count, centre, dispersion, distance


def proximity(ranges_m, bearings_rad) -> tuple[np.ndarray, np.ndarray]:
    """(24,) IR ranges (+inf = nothing in range) and (24,) bearings."""
    kind = "bad proximity"
    ranges, bearings = np.asarray(ranges_m, dtype=float).ravel(), np.asarray(bearings_rad, dtype=float).ravel()
    if len(ranges) != IR_SENSOR_COUNT or len(bearings) != IR_SENSOR_COUNT:
        raise InputRefused(kind, f"{len(ranges)} ranges and {len(bearings)} bearings: the base has "
                                 f"{IR_SENSOR_COUNT} sensors")
    bad = np.flatnonzero(np.isnan(ranges) | (ranges < 0))
    if len(bad):
        raise InputRefused(kind, f"ranges_m of sensors {bad.tolist()} = {ranges[bad].tolist()}: a range is a "
                                 f"distance >= 0, or +inf for nothing in range")
    bad = np.flatnonzero(~np.isfinite(bearings))
    if len(bad):
        raise InputRefused(kind, f"bearings_rad of sensors {bad.tolist()} are not finite")
    return ranges, bearings


def call_position(x_m, y_m) -> np.ndarray | None:
    """(x, y) of a localised call; None if it was not localised (NaN)."""
    if math.isnan(float(x_m)) or math.isnan(float(y_m)):
        return None
    kind = "bad distress call"
    return np.array([_coordinate(x_m, "position.x", kind), _coordinate(y_m, "position.y", kind)])


def chick_positions(positions_m) -> tuple[np.ndarray, int]:
    """(N, 2) finite positions within reach, and how many were dropped."""
    positions = np.asarray(positions_m, dtype=float).reshape(-1, 2)
    keep = np.all(np.isfinite(positions), axis=1) & np.all(np.abs(positions) <= REACH_M, axis=1)
    return positions[keep], int(np.count_nonzero(~keep))
