"""Calibration from a photo: printed ArUco markers at surveyed points, and ChArUco boards laid on the floor,
found automatically in a still or a short video of the overhead camera; then the Tsai-style calibration of
`poulbot.vision.calibration`, an undistorted check image with the arena grid drawn over it, and each target's
error in mm.

A targets file (YAML) says what was printed and where it was surveyed:

    dictionary: DICT_4X4_100          # OpenCV's predefined ArUco dictionary of the printed markers
    markers:                          # one marker per surveyed point: its centre, in arena metres
      - {id: 0, x_m: 0.30, y_m: 0.30}               # z_m: height of the printed face (default 0, the floor)
      - {id: 7, x_m: 1.20, y_m: 0.75, z_m: 0.165, held_out: true}
    boards:                           # optional: ChArUco boards lying flat, each corner a surveyed point
      - {squares: 7x5, square_mm: 100, marker_mm: 70, dictionary: DICT_5X5_100,
         origin_m: [0.5, 0.5], angle_deg: 0, z_m: 0.0}

`origin_m` is where the board's first chessboard corner (OpenCV's corner 0) lies, `angle_deg` the direction of
its x axis from the arena's x axis. Points at two or more heights (markers on posts or boxes) let the focal
length be found from the photo alone; board views (`--images`) may be added as before.

A marker's centre is where its diagonals cross: exact for a square seen through a pinhole, but a lens bends
it, so once a first calibration is known the corners are undistorted, the crossing taken there, and the fit
repeated.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from poulbot.vision.calibration import IMAGE_SUFFIXES, CalibrationError, CalibrationResult, FloorPoints
from poulbot.vision.camera_geometry import CameraGeometry

DEFAULT_DICTIONARY = "DICT_4X4_100"
MAX_VIDEO_FRAMES = 60
REFINEMENTS = 2  # centre re-estimates with the undistortion of the previous fit (the second changes < 0.01 px)


def aruco_dictionary(name: str, where: str = "dictionary"):
    import cv2

    code = getattr(cv2.aruco, str(name), None)
    if not str(name).startswith("DICT_") or not isinstance(code, int):
        known = sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_") and n.isupper())
        raise CalibrationError(f"{where}: unknown ArUco dictionary {name!r}; one of {', '.join(known)}")
    return cv2.aruco.getPredefinedDictionary(code)


# ---------------------------------------------------------------------------------------------------------
# The targets file
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MarkerTarget:
    marker_id: int
    position_m: tuple[float, float, float]
    held_out: bool | None = None  # None: the held-out draw decides


@dataclass(frozen=True)
class FloorBoard:
    """A ChArUco board lying flat, its corner 0 at `origin_m` and its x axis at `angle_deg` in the arena."""

    squares: tuple[int, int]  # squares along x, along y
    square_m: float
    marker_m: float
    dictionary: str
    origin_m: tuple[float, float]
    angle_deg: float = 0.0
    z_m: float = 0.0

    def charuco(self):
        import cv2

        return cv2.aruco.CharucoBoard(self.squares, self.square_m, self.marker_m,
                                      aruco_dictionary(self.dictionary))

    def corners_arena_m(self) -> np.ndarray:
        """(K, 3) the board's chessboard corners in the arena, in OpenCV's corner-id order."""
        local = np.asarray(self.charuco().getChessboardCorners(), float)[:, :2]
        local = local - local[0]
        angle = np.radians(self.angle_deg)
        rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        xy = local @ rotation.T + np.asarray(self.origin_m, float)
        return np.column_stack([xy, np.full(len(xy), self.z_m)])


@dataclass(frozen=True)
class TargetsFile:
    path: str
    dictionary: str
    markers: tuple[MarkerTarget, ...] = ()
    boards: tuple[FloorBoard, ...] = ()

    @classmethod
    def load(cls, path: str | Path) -> "TargetsFile":
        from poulbot.yaml_files import read_yaml

        document = read_yaml(path, CalibrationError, "targets")
        return cls.from_dict(document, str(path))

    @classmethod
    def from_dict(cls, document: Any, path: str = "targets") -> "TargetsFile":
        if not isinstance(document, dict):
            raise CalibrationError(f"{path}: expected a mapping with 'markers' and/or 'boards'")
        unknown = set(document) - {"dictionary", "markers", "boards"}
        if unknown:
            raise CalibrationError(f"{path}: unknown keys {sorted(unknown)}; known: boards, dictionary, markers")
        dictionary = str(document.get("dictionary", DEFAULT_DICTIONARY))
        aruco_dictionary(dictionary, f"{path}: dictionary")
        markers = tuple(_marker(entry, f"{path}: markers[{k}]") for k, entry in
                        enumerate(_list(document.get("markers"), f"{path}: markers")))
        seen: dict[int, int] = {}
        for k, marker in enumerate(markers):
            if marker.marker_id in seen:
                raise CalibrationError(f"{path}: markers[{k}]: id {marker.marker_id} is also markers"
                                       f"[{seen[marker.marker_id]}]: each printed marker is one surveyed point")
            seen[marker.marker_id] = k
        boards = tuple(_board(entry, f"{path}: boards[{k}]", dictionary) for k, entry in
                       enumerate(_list(document.get("boards"), f"{path}: boards")))
        if not markers and not boards:
            raise CalibrationError(f"{path}: no targets: give 'markers' (id, x_m, y_m[, z_m]) or 'boards'")
        return cls(path, dictionary, markers, boards)

    def to_dict(self) -> dict:
        markers = []
        for m in self.markers:
            entry = {"id": m.marker_id, "x_m": m.position_m[0], "y_m": m.position_m[1], "z_m": m.position_m[2]}
            if m.held_out is not None:
                entry["held_out"] = m.held_out
            markers.append(entry)
        return {"dictionary": self.dictionary, "markers": markers,
                "boards": [{"squares": f"{b.squares[0]}x{b.squares[1]}", "square_mm": b.square_m * 1000,
                            "marker_mm": b.marker_m * 1000, "dictionary": b.dictionary,
                            "origin_m": list(b.origin_m), "angle_deg": b.angle_deg, "z_m": b.z_m}
                           for b in self.boards]}

    def write(self, path: str | Path) -> Path:
        import yaml

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))
        return path


def _list(value, where: str) -> list:
    if value is None:
        return []
    if not isinstance(value, list):
        raise CalibrationError(f"{where}: expected a list")
    return value


def _number(entry: dict, key: str, where: str, default: float | None = None) -> float:
    value = entry.get(key, default)
    if value is None:
        raise CalibrationError(f"{where}: missing '{key}'")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise CalibrationError(f"{where}: {key}: expected a number, got {value!r}") from None
    if not np.isfinite(number):
        raise CalibrationError(f"{where}: {key}: expected a finite number, got {value!r}")
    return number


def _marker(entry, where: str) -> MarkerTarget:
    if not isinstance(entry, dict):
        raise CalibrationError(f"{where}: expected a mapping {{id, x_m, y_m[, z_m][, held_out]}}")
    unknown = set(entry) - {"id", "x_m", "y_m", "z_m", "held_out"}
    if unknown:
        raise CalibrationError(f"{where}: unknown keys {sorted(unknown)}; known: held_out, id, x_m, y_m, z_m")
    marker_id = _number(entry, "id", where)
    if marker_id != int(marker_id) or marker_id < 0:
        raise CalibrationError(f"{where}: id: expected a marker id >= 0, got {entry['id']!r}")
    held = entry.get("held_out")
    if held is not None and not isinstance(held, bool):
        raise CalibrationError(f"{where}: held_out: expected true or false, got {held!r}")
    return MarkerTarget(int(marker_id), (_number(entry, "x_m", where), _number(entry, "y_m", where),
                                         _number(entry, "z_m", where, 0.0)), held)


def _board(entry, where: str, dictionary: str) -> FloorBoard:
    if not isinstance(entry, dict):
        raise CalibrationError(f"{where}: expected a mapping {{squares, square_mm, marker_mm, origin_m, ...}}")
    known = {"squares", "square_mm", "marker_mm", "dictionary", "origin_m", "angle_deg", "z_m"}
    if set(entry) - known:
        raise CalibrationError(f"{where}: unknown keys {sorted(set(entry) - known)}; known: {sorted(known)}")
    try:
        columns, rows = (int(v) for v in str(entry.get("squares", "")).lower().split("x"))
    except ValueError:
        raise CalibrationError(f"{where}: squares: expected COLUMNSxROWS squares, e.g. 7x5") from None
    origin = entry.get("origin_m")
    if not (isinstance(origin, list) and len(origin) == 2):
        raise CalibrationError(f"{where}: origin_m: expected [x, y] in metres of the board's corner 0")
    square, marker = _number(entry, "square_mm", where) / 1000, _number(entry, "marker_mm", where) / 1000
    if columns < 2 or rows < 2 or not 0 < marker < square:
        raise CalibrationError(f"{where}: a ChArUco board needs 2x2 squares or more and 0 < marker_mm < square_mm")
    name = str(entry.get("dictionary", dictionary))
    aruco_dictionary(name, f"{where}: dictionary")
    return FloorBoard((columns, rows), square, marker, name,
                      (_number({"x": origin[0]}, "x", f"{where}: origin_m"),
                       _number({"y": origin[1]}, "y", f"{where}: origin_m")),
                      _number(entry, "angle_deg", where, 0.0), _number(entry, "z_m", where, 0.0))


# ---------------------------------------------------------------------------------------------------------
# Detection
# ---------------------------------------------------------------------------------------------------------
def _detector(dictionary: str):
    import cv2

    parameters = cv2.aruco.DetectorParameters()
    parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    parameters.cornerRefinementWinSize = 3  # markers of 5-6 px per cell in a 4 mm/px overhead view
    parameters.cornerRefinementMinAccuracy = 0.01
    return cv2.aruco.ArucoDetector(aruco_dictionary(dictionary), parameters)


def detect_markers(image: np.ndarray, dictionary: str = DEFAULT_DICTIONARY) -> dict[int, np.ndarray]:
    """marker id -> (4, 2) sub-pixel corners (OpenCV's order: clockwise from the printed top-left)."""
    from poulbot.vision.calibration import _grey

    corners, ids, _ = _detector(dictionary).detectMarkers(_grey(image))
    if ids is None:
        return {}
    found: dict[int, np.ndarray] = {}
    for marker_id, quad in zip(np.ravel(ids), corners):
        if int(marker_id) in found:  # the same id twice in view: neither can be trusted as the surveyed one
            found[int(marker_id)] = np.full((4, 2), np.nan)
        else:
            found[int(marker_id)] = np.asarray(quad, float).reshape(4, 2)
    return {k: v for k, v in found.items() if np.all(np.isfinite(v))}


def detect_charuco(image: np.ndarray, board: FloorBoard) -> dict[int, np.ndarray]:
    """corner id -> (2,) sub-pixel position of the ChArUco board's chessboard corners seen in `image`."""
    import cv2

    from poulbot.vision.calibration import _grey

    charuco_parameters = cv2.aruco.CharucoParameters()
    charuco_parameters.minMarkers = 1  # a corner counts when one of its two neighbouring markers is seen
    detector = cv2.aruco.CharucoDetector(board.charuco(), charuco_parameters)
    corners, ids, _, _ = detector.detectBoard(_grey(image))
    if ids is None or corners is None:
        return {}
    found = {int(i): np.asarray(c, float).reshape(2) for i, c in zip(np.ravel(ids), corners)}
    return consistent_corners(found, board.squares[0] - 1)


CORNER_TOLERANCE = (0.3, 0.02)  # px, and fraction of the local square side: a corner further from where its
# neighbours put it was pulled off by something over the board (a hand, a shadow edge, a cable)


def consistent_corners(corners: dict[int, np.ndarray], columns: int) -> dict[int, np.ndarray]:
    """The board corners (id -> pixel; ids row by row, `columns` a row) that sit where their neighbours put
    them: the midpoint of the two on either side, or two steps out along a row or a column. A corner with no
    neighbours to check it is kept."""
    def at(row: int, column: int) -> np.ndarray | None:
        return corners.get(row * columns + column) if 0 <= column < columns else None

    # (step a, step b, midpoint?) along a row or a column: between a and b, or extrapolated two steps out
    checks = ((-1, 1, True), (1, 2, False), (-1, -2, False))
    kept = {}
    for corner_id, pixel in corners.items():
        row, column = divmod(corner_id, columns)
        predictions, sides = [], []
        for dr, dc in ((0, 1), (1, 0)):
            for step_a, step_b, midpoint in checks:
                a, b = at(row + step_a * dr, column + step_a * dc), at(row + step_b * dr, column + step_b * dc)
                if a is None or b is None:
                    continue
                predictions.append((a + b) / 2 if midpoint else 2 * a - b)
                sides.append(np.linalg.norm(a - b) / (2 if midpoint else 1))
        if not predictions:
            kept[corner_id] = pixel
            continue
        deviation = np.linalg.norm(np.asarray(predictions) - pixel, axis=1)
        if np.any(deviation <= CORNER_TOLERANCE[0] + CORNER_TOLERANCE[1] * np.asarray(sides)):
            kept[corner_id] = pixel
    return kept


def diagonal_crossing(quads_px: np.ndarray) -> np.ndarray:
    """(N, 2) where the diagonals of quadrilaterals (N, 4, 2) cross: a planar square's projected centre."""
    q = np.asarray(quads_px, float).reshape(-1, 4, 2)
    p, r = q[:, 0], q[:, 2] - q[:, 0]
    s_start, s = q[:, 1], q[:, 3] - q[:, 1]
    cross = r[:, 0] * s[:, 1] - r[:, 1] * s[:, 0]
    diff = s_start - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (diff[:, 0] * s[:, 1] - diff[:, 1] * s[:, 0]) / cross
    return p + t[:, None] * r


EDGE_SAMPLES = 16  # points per side of a marker's outer edge


def marker_edges(image: np.ndarray, quads_px: np.ndarray, cells: int = 6) -> np.ndarray:
    """(N, 4, EDGE_SAMPLES, 2) sub-pixel points on each side of the markers' outer black square: along each
    side's normal, the centroid of the grey level's rise from the black border to the white quiet zone.
    Whole edges locate a marker more finely than its four corners (0.18 px on the simulated renders)."""
    import cv2
    from scipy.ndimage import map_coordinates

    from poulbot.vision.calibration import _grey

    grey = cv2.GaussianBlur(_grey(image).astype(np.float32), (0, 0), 0.7)
    quads = np.asarray(quads_px, float).reshape(-1, 4, 2)
    a, b = quads, np.roll(quads, -1, axis=1)
    side = np.linalg.norm(b - a, axis=2, keepdims=True)  # (N, 4, 1)
    along = (b - a) / side
    normal = np.stack([along[..., 1], -along[..., 0]], axis=-1)
    centre = quads.mean(axis=1, keepdims=True)
    flip = np.sign(np.sum(((a + b) / 2 - centre) * normal, axis=-1, keepdims=True))
    normal = normal * flip
    cell = side / (cells + 2)  # `cells` a side (border included): the profile spans under a cell either side
    t = np.linspace(0.15, 0.85, EDGE_SAMPLES)[None, None, :, None]
    on_side = a[:, :, None, :] + t * (b - a)[:, :, None, :]
    offsets = np.linspace(-1.0, 1.0, 17)[None, None, None, :, None] * cell[:, :, None, None, :]
    samples = on_side[:, :, :, None, :] + offsets * normal[:, :, None, None, :]
    flat = samples.reshape(-1, 2)
    profile = map_coordinates(grey, [flat[:, 1], flat[:, 0]], order=1, mode="nearest").reshape(samples.shape[:-1])
    rise = np.clip(np.diff(profile, axis=-1), 0.0, None)
    middle = (offsets[..., 1:, 0] + offsets[..., :-1, 0]) / 2.0
    with np.errstate(invalid="ignore", divide="ignore"):
        shift = np.sum(rise * middle, axis=-1) / np.sum(rise, axis=-1)
    shift = np.where(np.isfinite(shift), shift, 0.0)
    return on_side + shift[..., None] * normal[:, :, None, :]


def _line_corners(edges: np.ndarray) -> np.ndarray:
    """(N, 4, 2) corners where the lines fitted (total least squares) to consecutive sides meet."""
    mean = edges.mean(axis=2)  # (N, 4, 2)
    centred = edges - mean[:, :, None, :]
    _, _, vt = np.linalg.svd(centred)
    direction = vt[:, :, 0, :]  # (N, 4, 2)
    p, r = mean, direction
    q, s = np.roll(mean, -1, axis=1), np.roll(direction, -1, axis=1)
    cross = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
    diff = q - p
    with np.errstate(invalid="ignore", divide="ignore"):
        u = (diff[..., 0] * s[..., 1] - diff[..., 1] * s[..., 0]) / cross
    corners = p + u[..., None] * r  # corner between side i and side i+1: the quad's corner i+1
    return np.roll(corners, 1, axis=1)


def marker_centres(edges_px: np.ndarray, geometry: CameraGeometry | None = None) -> np.ndarray:
    """(N, 2) the pixels of the markers' centres from their edge points (N, 4, K, 2): lines fitted to the
    sides, their corners, the diagonals' crossing; all in the undistorted image when a calibration is known
    (lines are straight there), then distorted back."""
    import cv2

    edges = np.asarray(edges_px, float)
    if not len(edges):
        return np.empty((0, 2))
    if geometry is None or not np.any(geometry.distortion):
        return diagonal_crossing(_line_corners(edges))
    k, d = geometry.camera_matrix, geometry.distortion
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)
    normalised = cv2.undistortPoints(edges.reshape(-1, 1, 2), k, d, criteria=criteria).reshape(edges.shape)
    centre = diagonal_crossing(_line_corners(normalised))
    points = np.column_stack([centre, np.ones(len(centre))]).reshape(-1, 1, 3)
    pixels, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), k, d)
    return pixels.reshape(-1, 2)


def read_frames(path: str | Path, max_frames: int = MAX_VIDEO_FRAMES) -> list[np.ndarray]:
    """A still (one frame) or the first `max_frames` frames of a short video."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"{path}: no such image or video")
    if path.suffix.lower() in IMAGE_SUFFIXES:
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise CalibrationError(f"{path}: not an image OpenCV can read")
        return [image]
    capture = cv2.VideoCapture(str(path))
    frames: list[np.ndarray] = []
    while capture.isOpened() and len(frames) < max_frames:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    if not frames:
        raise CalibrationError(f"{path}: neither an image ({', '.join(IMAGE_SUFFIXES)}) nor a video OpenCV can read")
    return frames


@dataclass
class PhotoDetections:
    """The targets found in a photo (or the median over a video's frames)."""

    image_size: tuple[int, int]  # (width, height)
    frames: int
    marker_edges_px: dict[int, np.ndarray] = field(default_factory=dict)  # marker id -> (4, K, 2)
    board_corners_px: list[dict[int, np.ndarray]] = field(default_factory=list)  # per board: corner id -> (2,)


def _median_over(frames_found: list[dict[int, np.ndarray]], minimum: int) -> dict[int, np.ndarray]:
    """Per id, the median position over the frames it was found in (at least `minimum` of them)."""
    ids = sorted({i for found in frames_found for i in found})
    merged = {}
    for i in ids:
        seen = [found[i] for found in frames_found if i in found]
        if len(seen) >= minimum:
            merged[i] = np.median(np.stack(seen), axis=0)
    return merged


def detect_photo(frames: list[np.ndarray], targets: TargetsFile) -> PhotoDetections:
    """Markers and board corners in every frame; an id must be found in at least half of the frames."""
    height, width = frames[0].shape[:2]
    minimum = max(1, len(frames) // 2)
    cells = aruco_dictionary(targets.dictionary).markerSize + 2
    per_frame = []
    for frame in frames:
        quads = detect_markers(frame, targets.dictionary)
        ids = sorted(quads)
        edges = marker_edges(frame, np.stack([quads[i] for i in ids]), cells) if ids else np.empty((0, 4, 1, 2))
        per_frame.append(dict(zip(ids, edges)))
    markers = _median_over(per_frame, minimum)
    boards = [_median_over([detect_charuco(f, b) for f in frames], minimum) for b in targets.boards]
    return PhotoDetections((width, height), len(frames), markers, boards)


def floor_points(targets: TargetsFile, found: PhotoDetections,
                 geometry: CameraGeometry | None = None) -> tuple[FloorPoints, list[str], np.ndarray]:
    """The surveyed points that were seen (FloorPoints, held_out as the file says, else False), the names of
    those not seen, and which points had their held_out set by the file (mask)."""
    names, arena, pixels, held, fixed, missed = [], [], [], [], [], []
    seen = [m for m in targets.markers if m.marker_id in found.marker_edges_px]
    missed += [f"marker_{m.marker_id}" for m in targets.markers if m.marker_id not in found.marker_edges_px]
    if seen:
        centres = marker_centres(np.stack([found.marker_edges_px[m.marker_id] for m in seen]), geometry)
        for marker, centre in zip(seen, centres):
            names.append(f"marker_{marker.marker_id}")
            arena.append(marker.position_m)
            pixels.append(centre)
            held.append(bool(marker.held_out))
            fixed.append(marker.held_out is not None)
    for index, (board, corners) in enumerate(zip(targets.boards, found.board_corners_px)):
        positions = board.corners_arena_m()
        for corner_id, position in enumerate(positions):
            if corner_id not in corners:
                missed.append(f"board{index}_corner{corner_id}")
                continue
            names.append(f"board{index}_corner{corner_id}")
            arena.append(tuple(position))
            pixels.append(corners[corner_id])
            held.append(False)
            fixed.append(False)
    points = FloorPoints(np.array(arena, float).reshape(-1, 3), np.array(pixels, float).reshape(-1, 2),
                         np.array(held, bool), tuple(names))
    return points, missed, np.array(fixed, bool)


# ---------------------------------------------------------------------------------------------------------
# Calibration, check image and residuals
# ---------------------------------------------------------------------------------------------------------
@dataclass
class PhotoCalibration:
    result: CalibrationResult
    points: FloorPoints  # every target seen, flagged fit / held out
    missed: list[str]
    detections: PhotoDetections

    def residual_rows(self) -> list[dict]:
        """One row per target seen: where it was surveyed, where it was seen, and its error in mm."""
        from poulbot.vision.calibration import evaluate

        report = evaluate(self.result.geometry, self.points.arena_m, self.points.pixels)
        return [{"name": name, "x_m": x, "y_m": y, "z_m": z, "u_px": u, "v_px": v,
                 "held_out": int(held), "error_mm": error, "residual_u_px": du, "residual_v_px": dv}
                for name, (x, y, z), (u, v), held, error, (du, dv) in
                zip(self.points.names, self.points.arena_m, self.points.pixels, self.points.held_out,
                    report.errors_mm, report.residuals_px)]

    def write_residuals(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        rows = self.residual_rows()
        with path.open("w", newline="") as stream:
            writer = csv.writer(stream)
            writer.writerow(list(rows[0]) if rows else ["name"])
            for row in rows:
                writer.writerow([f"{v:.4f}" if isinstance(v, float) else v for v in row.values()])
        return path


def _split(points: FloorPoints, fixed: np.ndarray, holdout: float | None, seed: int) -> FloorPoints:
    """The file's held_out flags where it gave them; a random `holdout` fraction (0.3) of the others."""
    if fixed.all() and holdout is None:
        return points
    drawn = points.with_holdout(0.3 if holdout is None else holdout, seed=seed)
    held = np.where(fixed, points.held_out, drawn.held_out)
    return FloorPoints(points.arena_m, points.pixels, held, points.names)


def calibrate_photo(frames: list[np.ndarray], targets: TargetsFile, holdout: float | None = None, seed: int = 0,
                    method: str = "auto", distortion_model: str = "k1", board_detections=None) -> PhotoCalibration:
    """Detect the targets, calibrate, then re-estimate the markers' centres through the found lens and
    calibrate again (REFINEMENTS times). The held-out split is drawn once and kept."""
    from poulbot.vision.calibration import calibrate

    found = detect_photo(frames, targets)
    geometry = None
    held: np.ndarray | None = None
    for _ in range(REFINEMENTS + 1):
        points, missed, fixed = floor_points(targets, found, geometry)
        if len(points) == 0:
            raise CalibrationError(f"{targets.path}: none of the targets was found in the photo "
                                   f"(dictionary {targets.dictionary}): check the dictionary, focus and light")
        if held is None:
            held = _split(points, fixed, holdout, seed).held_out
        points = FloorPoints(points.arena_m, points.pixels, held, points.names)
        result = calibrate(points, detections=board_detections, method=method, distortion_model=distortion_model,
                           image_size=found.image_size if board_detections is None else None, seed=seed)
        geometry = result.geometry
    return PhotoCalibration(result, points, missed, found)


def arena_grid_lines(size_m: float, spacing_m: float = 0.25, samples: int = 60) -> list[np.ndarray]:
    """(samples, 3) floor polylines: lines every `spacing_m` in x and y, walls included."""
    ticks = np.linspace(0.0, size_m, int(round(size_m / spacing_m)) + 1)
    along = np.linspace(0.0, size_m, samples)
    lines = []
    for tick in ticks:
        lines.append(np.column_stack([np.full(samples, tick), along, np.zeros(samples)]))
        lines.append(np.column_stack([along, np.full(samples, tick), np.zeros(samples)]))
    return lines


def check_image(image: np.ndarray, calibration: PhotoCalibration, arena_size_m: float = 3.0,
                spacing_m: float = 0.25) -> np.ndarray:
    """The photo undistorted (same camera matrix), the arena grid projected onto it every `spacing_m` (green),
    and each target: where it was seen (red cross for a held-out one, blue for a fit one) and its error."""
    import cv2

    geometry = calibration.result.geometry
    k = geometry.camera_matrix
    undistorted = cv2.undistort(image, k, geometry.distortion)
    pinhole = CameraGeometry(k, np.zeros(5), geometry.rotation, geometry.translation, geometry.width_px,
                             geometry.height_px)
    for line in arena_grid_lines(arena_size_m, spacing_m):
        pixels = np.round(pinhole.project(line)).astype(np.int32)
        cv2.polylines(undistorted, [pixels.reshape(-1, 1, 2)], False, (0, 200, 0), 1, cv2.LINE_AA)
    seen = cv2.undistortPoints(calibration.points.pixels.reshape(-1, 1, 2), k, geometry.distortion, P=k)
    for row, pixel in zip(calibration.residual_rows(), seen.reshape(-1, 2)):
        colour = (0, 0, 255) if row["held_out"] else (255, 80, 0)
        centre = tuple(int(v) for v in np.round(pixel))
        cv2.drawMarker(undistorted, centre, colour, cv2.MARKER_CROSS, 9, 1)
        cv2.putText(undistorted, f"{row['error_mm']:.1f}", (centre[0] + 5, centre[1] - 4), cv2.FONT_HERSHEY_PLAIN,
                    0.8, colour, 1, cv2.LINE_AA)
    return undistorted
