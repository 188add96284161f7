"""Calibration files in ROS's camera_info YAML format (camera_calibration_parsers), plus the camera's pose over
the arena floor in an extra `arena_to_camera` section that ROS's readers ignore:

    image_width: 1032
    image_height: 778
    camera_name: overhead
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}
    rectification_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}
    projection_matrix: {rows: 3, cols: 4, data: [...]}
    arena_to_camera: {rotation: [9 values, row-major], translation: [3 values, metres]}
    calibration_error_mm: {mean: 0.6, max: 1.9, held_out_points: 24}   # optional, written by the tool
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from poulbot.vision.camera_geometry import CameraGeometry
from poulbot.yaml_files import read_yaml


class CalibrationFileError(ValueError):
    pass


def _matrix(document: dict, key: str, rows: int, cols: int, path) -> np.ndarray:
    try:
        entry = document[key]
        data = np.asarray(entry["data"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise CalibrationFileError(f"{path}: '{key}' must be a mapping with rows, cols and data") from None
    if data.size != rows * cols:
        raise CalibrationFileError(f"{path}: '{key}' needs {rows * cols} values, has {data.size}")
    if not np.all(np.isfinite(data)):
        raise CalibrationFileError(f"{path}: '{key}' has values that are not finite numbers")
    return data.reshape(rows, cols)


def read_calibration(path: str | Path) -> tuple[CameraGeometry | None, dict]:
    """The camera geometry (None when the file has no arena pose) and the raw document."""
    path = Path(path)
    document = read_yaml(path, CalibrationFileError, "calibration")
    if not isinstance(document, dict):
        raise CalibrationFileError(f"{path}: expected a camera_info YAML mapping")
    try:
        width, height = int(document["image_width"]), int(document["image_height"])
    except (KeyError, TypeError, ValueError):
        raise CalibrationFileError(f"{path}: image_width and image_height are required integers") from None
    k = _matrix(document, "camera_matrix", 3, 3, path)
    distortion_entry = document.get("distortion_coefficients", {"data": [0.0] * 5})
    d = np.asarray(distortion_entry.get("data", []), dtype=float)
    if document.get("distortion_model", "plumb_bob") != "plumb_bob" or d.size not in (4, 5):
        raise CalibrationFileError(f"{path}: only plumb_bob distortion with 5 coefficients is supported")
    d = np.pad(d, (0, 5 - d.size))
    pose = document.get("arena_to_camera")
    if pose is None:
        return None, document
    try:
        rotation = np.asarray(pose["rotation"], dtype=float).reshape(3, 3)
        translation = np.asarray(pose["translation"], dtype=float).reshape(3)
        return CameraGeometry(k, d, rotation, translation, width, height), document
    except (KeyError, ValueError) as error:
        raise CalibrationFileError(f"{path}: arena_to_camera: {error}") from None


def read_arena_geometry(path: str | Path) -> CameraGeometry:
    """The camera geometry of a calibration that places the camera over the arena; a file without that pose
    is refused, saying how to make one."""
    geometry, _ = read_calibration(path)
    if geometry is None:
        raise CalibrationFileError(f"{path}: no arena_to_camera pose: calibrate the camera over the floor first "
                                   f"(`poulbot calibrate`)")
    return geometry


def write_calibration(path: str | Path, geometry: CameraGeometry, camera_name: str = "overhead",
                      error_mm: dict | None = None) -> Path:
    k = geometry.camera_matrix
    document = {
        "image_width": int(geometry.width_px),
        "image_height": int(geometry.height_px),
        "camera_name": camera_name,
        "camera_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in k.ravel()]},
        "distortion_model": "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 5, "data": [float(v) for v in geometry.distortion]},
        "rectification_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in np.eye(3).ravel()]},
        "projection_matrix": {"rows": 3, "cols": 4,
                              "data": [float(v) for v in np.hstack([k, np.zeros((3, 1))]).ravel()]},
        "arena_to_camera": {"rotation": [float(v) for v in geometry.rotation.ravel()],
                            "translation": [float(v) for v in geometry.translation]},
    }
    if error_mm is not None:
        document["calibration_error_mm"] = error_mm
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path
