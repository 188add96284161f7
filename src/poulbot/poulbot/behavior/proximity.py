"""Reading the 24 IR ranges: which sensors look ahead or to a side, and which readings are only the arena's
walls (known from the robot's pose), so that what is left is an animal or another robot."""
from __future__ import annotations

import numpy as np

from poulbot.arena import Arena


def bearing_offsets(bearings_rad: np.ndarray, centre_rad: float) -> np.ndarray:
    """Signed angle of each sensor from `centre_rad` in (-pi, pi] (0 = forward, +pi/2 = left)."""
    delta = np.asarray(bearings_rad, dtype=float) - centre_rad
    return np.arctan2(np.sin(delta), np.cos(delta))


def sector(bearings_rad: np.ndarray, centre_rad: float, half_width_rad: float) -> np.ndarray:
    """Mask of the sensors within `half_width_rad` of `centre_rad`."""
    return np.abs(bearing_offsets(bearings_rad, centre_rad)) <= half_width_rad + 1e-9


def wall_ranges(pose: np.ndarray, bearings_rad: np.ndarray, arena: Arena, body_radius_m: float) -> np.ndarray:
    """Range each sensor would read (from the bumper) if the walls were the only thing around."""
    x, y, heading = pose
    angles = heading + np.asarray(bearings_rad, dtype=float)
    dx, dy = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # a far wall is +inf: the other one wins
        tx = np.where(dx > 1e-12, (arena.size_m - x) / dx, np.where(dx < -1e-12, -x / dx, np.inf))
        ty = np.where(dy > 1e-12, (arena.size_m - y) / dy, np.where(dy < -1e-12, -y / dy, np.inf))
    return np.maximum(np.minimum(tx, ty) - body_radius_m, 0.0)


def non_wall_ranges(ranges_m: np.ndarray, bearings_rad: np.ndarray, pose: np.ndarray | None, arena: Arena,
                    body_radius_m: float, tolerance_m: float) -> np.ndarray:
    """The ranges with readings explained by a wall (within `tolerance_m`) set to +inf. Without a pose nothing
    can be explained, so every reading counts."""
    ranges = np.asarray(ranges_m, dtype=float).copy()
    if pose is None:
        return ranges
    expected = wall_ranges(pose, bearings_rad, arena, body_radius_m)
    ranges[ranges >= expected - tolerance_m] = np.inf
    return ranges
