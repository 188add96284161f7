"""What a robot hides from the overhead camera, on the plane of the chicks' backs.

The foreground detector masks each robot's body from the floor to its top as the camera sees it (the convex hull
of its foot ring and its top ring in the image, `poulbot.vision.foreground`) and maps the image onto the plane at
the chicks' feature height. On that plane the masked region is the convex hull of two discs: the foot ring and
the top ring, each projected from the camera onto the plane (the top one a little bigger and pushed away from
the camera). A chick's centre cannot be inside the foot disc (it would be in the robot); the rest of the hull is
the robot's shadow, where a chick is hidden from the camera.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# The hull of two discs is the union of the discs along the segment between their centres, radii interpolated
# linearly; a grid of positions along it is enough (the discs overlap: for a 16.6 cm robot 1.5 m from the axis
# of a camera 2.6 m up, their centres are about 10 cm apart, for radii of 8.5 and 9 cm).
_ALONG = np.linspace(0.0, 1.0, 9)


@dataclass(frozen=True)
class RobotOcclusion:
    camera_position_m: tuple[float, float, float]  # x, y, z in the arena frame
    robot_radius_m: float = 0.086  # as the foreground detector masks it
    robot_height_m: float = 0.166
    feature_height_m: float = 0.04  # the plane the detector maps the image onto (a chick's back)

    def __post_init__(self) -> None:
        camera = np.asarray(self.camera_position_m, dtype=float)
        if camera.shape != (3,) or not np.all(np.isfinite(camera)):
            raise ValueError(f"camera_position_m must be three finite numbers, got {self.camera_position_m!r}")
        if not camera[2] > self.robot_height_m > self.feature_height_m >= 0.0:
            raise ValueError(f"need camera height ({camera[2]} m) > robot height ({self.robot_height_m} m) > "
                             f"feature height ({self.feature_height_m} m) >= 0")

    def discs(self, robots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For robots at (M, 2): the centres (M, 2) and radii (M,) of their foot rings, then of their top rings,
        as the camera sees them on the feature plane."""
        robots = np.asarray(robots, dtype=float).reshape(-1, 2)
        camera = np.asarray(self.camera_position_m, dtype=float)
        out = []
        for z in (0.0, self.robot_height_m):
            scale = (camera[2] - self.feature_height_m) / (camera[2] - z)
            out += [camera[:2] + scale * (robots - camera[:2]), np.full(len(robots), scale * self.robot_radius_m)]
        return tuple(out)

    def hidden(self, points: np.ndarray, robots: np.ndarray) -> np.ndarray:
        """Which `points` (..., 2) on the feature plane some robot masks (bool, of shape points.shape[:-1])."""
        points = np.asarray(points, dtype=float)
        robots = np.asarray(robots, dtype=float).reshape(-1, 2)
        if len(robots) == 0:
            return np.zeros(points.shape[:-1], dtype=bool)
        foot, foot_r, top, top_r = self.discs(robots)
        centres = foot[:, None, :] + _ALONG[None, :, None] * (top - foot)[:, None, :]  # (M, T, 2)
        radii = foot_r[:, None] + _ALONG[None, :] * (top_r - foot_r)[:, None]  # (M, T)
        offsets = points[..., None, None, :] - centres  # (..., M, T, 2)
        return np.any(np.einsum("...i,...i->...", offsets, offsets) <= radii ** 2, axis=(-2, -1))
