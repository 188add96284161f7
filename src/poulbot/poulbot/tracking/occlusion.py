"""What a robot hides from the overhead camera, on the plane of the chicks' backs.

The foreground detector masks each robot's body from the floor to its top as the camera sees it (the convex hull
of its foot ring and its top ring in the image, `poulbot.vision.foreground`) and maps the image onto the plane at
the chicks' feature height. On that plane the masked region is the convex hull of two discs: the foot ring and
the top ring, each projected from the camera onto the plane (the top one a little bigger and pushed away from
the camera). A chick's centre cannot be inside the foot disc (it would be in the robot); the rest of the hull is
the robot's shadow, where a chick is hidden from the camera.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from poulbot.robot.body import ROBOT_RADIUS_M, ROBOT_TOP_HEIGHT_M

# The hull of two discs is the union of the discs along the segment between their centres, radii interpolated
# linearly; a grid of positions along it is enough (the discs overlap: for a 16.6 cm robot 1.5 m from the axis
# of a camera 2.6 m up, their centres are about 10 cm apart, for radii of 8.5 and 9 cm).
_ALONG = np.linspace(0.0, 1.0, 9)


@dataclass(frozen=True)
class RobotOcclusion:
    camera_position_m: tuple[float, float, float]  # x, y, z in the arena frame
    robot_radius_m: float = ROBOT_RADIUS_M + 0.001  # as the foreground detector masks it (1 mm beyond)
    robot_height_m: float = ROBOT_TOP_HEIGHT_M
    feature_height_m: float = 0.04  # the plane the detector maps the image onto (a chick's back)
    _camera_xy: np.ndarray = field(init=False, repr=False, compare=False)  # set by __post_init__
    _scales: tuple[float, ...] = field(init=False, repr=False, compare=False)  # foot ring's, top ring's

    def __post_init__(self) -> None:
        camera = np.asarray(self.camera_position_m, dtype=float)
        if camera.shape != (3,) or not np.all(np.isfinite(camera)):
            raise ValueError(f"camera_position_m must be three finite numbers, got {self.camera_position_m!r}")
        if not camera[2] > self.robot_height_m > self.feature_height_m >= 0.0:
            raise ValueError(f"need camera height ({camera[2]} m) > robot height ({self.robot_height_m} m) > "
                             f"feature height ({self.feature_height_m} m) >= 0")
        # The projection's constants, once (the tracker asks for the discs several times a frame; the dataclass
        # is frozen, hence object.__setattr__).
        scales = tuple((camera[2] - self.feature_height_m) / (camera[2] - z) for z in (0.0, self.robot_height_m))
        object.__setattr__(self, "_camera_xy", camera[:2].copy())
        object.__setattr__(self, "_scales", scales)

    def discs(self, robots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For robots at (M, 2): the centres (M, 2) and radii (M,) of their foot rings, then of their top rings,
        as the camera sees them on the feature plane."""
        robots = np.asarray(robots, dtype=float).reshape(-1, 2)
        camera = self._camera_xy
        out = []
        for scale in self._scales:
            out += [camera + scale * (robots - camera), np.full(len(robots), scale * self.robot_radius_m)]
        return tuple(out)

    def hidden(self, points: np.ndarray, robots: np.ndarray) -> np.ndarray:
        """Which `points` (..., 2) on the feature plane some robot masks (bool, of shape points.shape[:-1])."""
        points = np.asarray(points, dtype=float)
        robots = np.asarray(robots, dtype=float).reshape(-1, 2)
        if len(robots) == 0:
            return np.zeros(points.shape[:-1], dtype=bool)
        foot, foot_r, top, top_r = self.discs(robots)
        flat = points.reshape(-1, 2)
        hidden = np.zeros(len(flat), dtype=bool)
        # Only the points within reach of a robot's hull (a disc round the robot holding both rings) are tested:
        # most points the tracker asks about are of chicks far from every robot.
        reach = np.maximum(np.linalg.norm(foot - robots, axis=1) + foot_r, np.linalg.norm(top - robots, axis=1) + top_r)
        dx = flat[:, 0:1] - robots[:, 0]
        dy = flat[:, 1:2] - robots[:, 1]
        near = np.flatnonzero(np.any(dx * dx + dy * dy <= (reach + 1e-9) ** 2, axis=1))
        if len(near):
            centres = (foot[:, None, :] + _ALONG[None, :, None] * (top - foot)[:, None, :]).reshape(-1, 2)  # (M T, 2)
            radii = (foot_r[:, None] + _ALONG[None, :] * (top_r - foot_r)[:, None]).reshape(-1)  # (M T,)
            dx = flat[near, 0:1] - centres[:, 0]
            dy = flat[near, 1:2] - centres[:, 1]
            hidden[near] = np.any(dx * dx + dy * dy <= radii * radii, axis=1)
        return hidden.reshape(points.shape[:-1])
