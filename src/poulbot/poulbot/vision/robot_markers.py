"""Robots from their three colour markers: saturated colour spots are found by colour subtraction and a
threshold (as in the paper), classified by hue, back-projected at the markers' height, and fitted to each
robot's rigid three-point model, which gives x, y, heading and the fit residual. A robot with a marker
missing is reported as partly hidden, with the markers that were seen: its pose is not guessed.

Colour subtraction: a marker's "colourfulness" is max(R, G, B) - min(R, G, B) (the chicks, white-yellow, and
the grey robot body score low; the markers score near 255). Spots are then labelled by their mean hue.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import product

import numpy as np

from poulbot.robot.body import MARKER_HEIGHT_M, MARKER_OFFSETS_M
from poulbot.vision.camera_geometry import CameraGeometry

STATUS_OK, STATUS_PARTIAL, STATUS_NOT_FOUND = 0, 1, 2  # poulbot_msgs/RobotDetection


def rgb_to_hue_deg(rgb: np.ndarray) -> np.ndarray:
    """Hue in degrees (0..360) of RGB rows in 0..1 (or 0..255)."""
    rgb = np.asarray(rgb, dtype=float).reshape(-1, 3)
    r, g, b = rgb.T
    high, low = rgb.max(axis=1), rgb.min(axis=1)
    chroma = np.where(high - low > 1e-12, high - low, 1.0)
    hue = np.where(high == r, ((g - b) / chroma) % 6, np.where(high == g, (b - r) / chroma + 2, (r - g) / chroma + 4))
    return (hue * 60.0) % 360.0


@dataclass(frozen=True)
class RobotModel:
    robot_id: str
    marker_colours: np.ndarray  # (3, 3) RGB 0..1: front, rear-left, rear-right
    marker_offsets_m: np.ndarray = field(default_factory=MARKER_OFFSETS_M.copy)  # in base_link
    marker_height_m: float = MARKER_HEIGHT_M

    @property
    def marker_hues_deg(self) -> np.ndarray:
        return rgb_to_hue_deg(self.marker_colours)


@dataclass
class RobotDetectionResult:
    robot_id: str
    status: int
    pose: np.ndarray  # (3,) x, y, heading; NaN unless STATUS_OK
    fit_residual_m: float
    marker_visible: np.ndarray  # (3,) bool
    marker_positions_m: np.ndarray  # (3, 2), NaN where hidden
    centre_px: np.ndarray  # (2,) NaN unless STATUS_OK

    @property
    def markers_seen(self) -> int:
        return int(self.marker_visible.sum())


def fit_rigid_2d(model_points: np.ndarray, observed: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares rotation + translation taking `model_points` (K, 2) onto `observed` (K, 2) (Kabsch):
    returns (x, y, heading) and the RMS residual."""
    model_centre, observed_centre = model_points.mean(axis=0), observed.mean(axis=0)
    a, b = model_points - model_centre, observed - observed_centre
    cross = (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()
    dot = (a * b).sum()
    heading = np.arctan2(cross, dot)
    c, s = np.cos(heading), np.sin(heading)
    rotation = np.array([[c, -s], [s, c]])
    translation = observed_centre - rotation @ model_centre
    residual = observed - (model_points @ rotation.T + translation)
    return np.array([translation[0], translation[1], heading]), float(np.sqrt((residual ** 2).sum(axis=1).mean()))


@dataclass
class RobotMarkerDetector:
    """Configure with the camera and the robots' models; `detect(image)` returns one result per robot."""

    geometry: CameraGeometry
    robots: list[RobotModel]
    min_colourfulness: int = 110  # 0..255, colour subtraction threshold
    min_spot_area_px: int = 12
    max_spot_area_px: int = 2000
    hue_tolerance_deg: float = 28.0
    max_residual_m: float = 0.012  # a triple that fits worse is not this robot
    search_radius_m: float = 0.35  # around the last pose, before searching the whole frame
    last_poses: dict = field(default_factory=dict)

    def _spots(self, image: np.ndarray, offset=(0, 0)) -> tuple[np.ndarray, np.ndarray]:
        """Centroids (S, 2) in full-image pixels and hues (S,) of the saturated colour spots of `image`."""
        import cv2

        blue, green, red = cv2.split(image)
        colourful = cv2.subtract(cv2.max(cv2.max(blue, green), red), cv2.min(cv2.min(blue, green), red))
        _, mask = cv2.threshold(colourful, self.min_colourfulness, 255, cv2.THRESH_BINARY)
        count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        centroids, hues = [], []
        for label in range(1, count):  # one iteration per colour spot (a handful), not per pixel
            x, y, w, h, area = stats[label]
            if not self.min_spot_area_px <= area <= self.max_spot_area_px:
                continue
            inside = labels[y:y + h, x:x + w] == label
            # Weighted by colourfulness: a sub-pixel centroid that the anti-aliased rim does not bias.
            weight = colourful[y:y + h, x:x + w] * inside
            total = float(weight.sum())
            rows, cols = np.mgrid[y:y + h, x:x + w]
            centroids.append(((weight * cols).sum() / total, (weight * rows).sum() / total))
            patch = image[y:y + h, x:x + w].reshape(-1, 3)[inside.ravel()].astype(float)
            hues.append(rgb_to_hue_deg(patch.mean(axis=0)[::-1])[0])
        if not centroids:
            return np.empty((0, 2)), np.empty(0)
        return np.asarray(centroids) + np.asarray(offset, dtype=float), np.asarray(hues)

    def _window(self, robot_id: str, shape) -> tuple[slice, slice] | None:
        pose = self.last_poses.get(robot_id)
        if pose is None:
            return None
        centre = np.array([[pose[0], pose[1], self.robots[0].marker_height_m]])
        corners = np.array([[pose[0] + dx, pose[1] + dy, self.robots[0].marker_height_m]
                            for dx in (-self.search_radius_m, self.search_radius_m)
                            for dy in (-self.search_radius_m, self.search_radius_m)])
        pixels = self.geometry.project(np.vstack([centre, corners]))
        (u0, v0), (u1, v1) = np.floor(pixels.min(axis=0)).astype(int), np.ceil(pixels.max(axis=0)).astype(int)
        h, w = shape[:2]
        u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1 + 1, w), min(v1 + 1, h)
        if u1 - u0 < 4 or v1 - v0 < 4:
            return None
        return slice(v0, v1), slice(u0, u1)

    def _match(self, model: RobotModel, centroids: np.ndarray, hues: np.ndarray) -> RobotDetectionResult:
        hue_error = np.abs((hues[None, :] - model.marker_hues_deg[:, None] + 180.0) % 360.0 - 180.0)
        candidates = [np.nonzero(hue_error[k] <= self.hue_tolerance_deg)[0] for k in range(3)]
        arena = self.geometry.back_project(centroids, model.marker_height_m) if len(centroids) else np.empty((0, 2))
        visible = np.array([len(c) > 0 for c in candidates])
        nan3 = np.full(3, np.nan)
        if visible.all():
            best = None
            for triple in product(*candidates):
                if len(set(triple)) < 3:
                    continue
                pose, residual = fit_rigid_2d(model.marker_offsets_m, arena[list(triple)])
                if best is None or residual < best[1]:
                    best = (pose, residual, triple)
            if best is not None and best[1] <= self.max_residual_m:
                pose, residual, triple = best
                centre_px = self.geometry.project(np.array([[pose[0], pose[1], model.marker_height_m]]))[0]
                return RobotDetectionResult(model.robot_id, STATUS_OK, pose, residual, np.ones(3, bool),
                                            arena[list(triple)], centre_px)
        # Not all three found (or no consistent triple): report what was seen, never a guessed pose.
        positions = np.full((3, 2), np.nan)
        for k, found in enumerate(candidates):
            if len(found) == 1:
                positions[k] = arena[found[0]]
        status = STATUS_NOT_FOUND if not visible.any() else STATUS_PARTIAL
        return RobotDetectionResult(model.robot_id, status, nan3, float("nan"), visible, positions,
                                    np.full(2, np.nan))

    def detect(self, image: np.ndarray) -> list[RobotDetectionResult]:
        """`image`: BGR uint8 (H, W, 3)."""
        results = []
        full = None
        for model in self.robots:
            result = None
            window = self._window(model.robot_id, image.shape)
            if window is not None:
                rows, cols = window
                result = self._match(model, *self._spots(image[rows, cols], (cols.start, rows.start)))
            if result is None or result.status != STATUS_OK:
                if full is None:
                    full = self._spots(image)
                result = self._match(model, *full)
            if result.status == STATUS_OK:
                self.last_poses[model.robot_id] = result.pose
            else:
                self.last_poses.pop(model.robot_id, None)
            results.append(result)
        return results
