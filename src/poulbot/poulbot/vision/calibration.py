"""Calibration of the overhead camera: intrinsics and lens distortion from checkerboard views, then the
camera's pose over the arena floor from surveyed points (Tsai-style), with its error measured honestly in
millimetres on surveyed points that the fit never saw.

The steps, each a plain function on numpy arrays and dataclasses (no ROS):

1. `detect_boards(images, board)`: checkerboard inner corners, found with cv2.findChessboardCornersSB, or
   cv2.findChessboardCorners refined with cv2.cornerSubPix.
2. `calibrate_intrinsics(detections, board)`: cv2.calibrateCamera over the views: camera matrix and plumb_bob
   distortion (k3 fixed at 0 unless asked), with the reprojection RMS in pixels.
3. `FloorPoints`: surveyed points, arena coordinates (x, y, z: on the floor or at a known height, e.g. a
   target on a post) and the pixel where each is seen, each flagged as fit or held out.
4. `calibrate(points, intrinsics, ...)`: the arena -> camera pose, by one of
     - "pnp":   cv2.solvePnP (SQPnP, global) then cv2.solvePnPRefineLM, intrinsics kept from the boards;
     - "joint": one bundle adjustment (cv2.calibrateCamera with the intrinsic guess) over the board views and
                the surveyed points together, so that the many floor points also correct the intrinsics
                where the boards left them uncertain (Tsai's idea of calibrating on the working plane);
     - "floor": intrinsics and pose from the surveyed points alone (Tsai's single-view calibration; needs
                points at two or more heights, or a fixed focal length);
     - "auto":  each available method scored by k-fold cross-validation *on the fit points only*, the best
                kept. The held-out points are never used to choose.
5. `evaluate(geometry, arena_m, pixels)`: held-out pixels back-projected with CameraGeometry.back_project at
   their surveyed heights, against their surveyed positions: mean / median / max horizontal error in mm, and
   the reprojection RMS in pixels.

Conventions are CameraGeometry's (OpenCV's): integer pixel coordinates at pixel centres, x_cam = R x_arena + t.
"""
from __future__ import annotations

import csv
import glob as globbing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from poulbot.vision.camera_geometry import CameraGeometry

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")
METHODS = ("auto", "pnp", "joint", "floor")
MIN_BOARD_VIEWS = 3
MIN_FIT_POINTS = 6
MIN_HELD_OUT_POINTS = 3


class CalibrationError(ValueError):
    """Calibration input that cannot give a calibration; the message says what was found and what is needed."""


def _criteria(count: int = 100, eps: float = 1e-12):
    import cv2

    return (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, count, eps)


# ---------------------------------------------------------------------------------------------------------
# Checkerboard and intrinsics
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BoardSpec:
    """A checkerboard by its inner corners: `columns` along a row, `rows` down a column (OpenCV's pattern
    size), squares `square_m` on a side."""

    columns: int = 9
    rows: int = 6
    square_m: float = 0.03

    def __post_init__(self) -> None:
        if self.columns < 2 or self.rows < 2:
            raise CalibrationError(f"a checkerboard needs at least 2 x 2 inner corners, got "
                                   f"{self.columns}x{self.rows}")
        if not (np.isfinite(self.square_m) and self.square_m > 0):
            raise CalibrationError(f"checkerboard square size must be positive, got {self.square_m} m")

    @classmethod
    def parse(cls, text: str, square_mm: float) -> "BoardSpec":
        """`"9x6"` (inner corners, columns x rows) and the square's side in millimetres."""
        try:
            columns, rows = (int(v) for v in str(text).lower().replace("*", "x").split("x"))
        except ValueError:
            raise CalibrationError(f"board size {text!r}: expected inner corners as COLUMNSxROWS, e.g. 9x6") from None
        return cls(columns, rows, float(square_mm) / 1000.0)

    @property
    def pattern_size(self) -> tuple[int, int]:
        return self.columns, self.rows

    @property
    def corner_count(self) -> int:
        return self.columns * self.rows

    def object_points(self) -> np.ndarray:
        """(rows * columns, 3) corners in the board's frame, in the order findChessboardCorners returns them."""
        j, i = np.meshgrid(np.arange(self.columns), np.arange(self.rows))
        return np.column_stack([j.ravel() * self.square_m, i.ravel() * self.square_m,
                                np.zeros(self.corner_count)]).astype(np.float64)


@dataclass
class BoardDetections:
    """Checkerboard corners found in a set of images of one camera."""

    board: BoardSpec
    image_size: tuple[int, int]  # (width, height) in pixels
    corners_px: list[np.ndarray] = field(default_factory=list)  # one (N, 2) per view where the board was found
    used: list[str] = field(default_factory=list)  # the names of those views
    rejected: list[str] = field(default_factory=list)  # views where it was not found

    @property
    def views(self) -> int:
        return len(self.corners_px)


def _grey(image: np.ndarray) -> np.ndarray:
    import cv2

    image = np.asarray(image)
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if image.dtype != np.uint8:
        image = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return image


def detect_board(image: np.ndarray, board: BoardSpec) -> np.ndarray | None:
    """(N, 2) sub-pixel inner corners of the checkerboard in a BGR or grey image, or None if not found whole.

    cv2.findChessboardCornersSB first (its corners were the more accurate on the simulated renders: 0.11 px
    mean against 0.18 px), else cv2.findChessboardCorners refined with cv2.cornerSubPix."""
    import cv2

    grey = _grey(image)
    found, corners = cv2.findChessboardCornersSB(grey, board.pattern_size, flags=cv2.CALIB_CB_EXHAUSTIVE)
    if found:
        return corners.reshape(-1, 2).astype(np.float64)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(grey, board.pattern_size, flags=flags)
    if not found:
        return None
    corners = corners.astype(np.float32).reshape(-1, 1, 2)
    # The search window: under half the smallest square's side in the image, so it never reaches a neighbour.
    grid = corners.reshape(board.rows, board.columns, 2)
    spacing = min(np.linalg.norm(np.diff(grid, axis=0), axis=2).min(),
                  np.linalg.norm(np.diff(grid, axis=1), axis=2).min())
    half = int(np.clip(spacing * 0.4, 2, 11))
    cv2.cornerSubPix(grey, corners, (half, half), (-1, -1), _criteria(60, 1e-4))
    return corners.reshape(-1, 2).astype(np.float64)


def list_images(spec: str | Path | Sequence[str | Path]) -> list[Path]:
    """The image files named by a folder, a glob pattern, a file, or a list of these, sorted."""
    if not isinstance(spec, (str, Path)):
        return [path for item in spec for path in list_images(item)]
    path = Path(spec)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    elif path.is_file():
        files = [path]
    else:
        files = sorted(Path(p) for p in globbing.glob(str(spec)) if Path(p).suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise CalibrationError(f"{spec}: no images (a folder, a glob pattern or a file; "
                               f"suffixes {', '.join(IMAGE_SUFFIXES)})")
    return files


def detect_boards(images: Iterable[np.ndarray | str | Path], board: BoardSpec,
                  names: Sequence[str] | None = None) -> BoardDetections:
    """Find the board in every image (arrays, or paths read with OpenCV); all must have the same size."""
    import cv2

    detections: BoardDetections | None = None
    for index, image in enumerate(images):
        if names is not None:
            name = names[index]
        else:
            name = str(image) if isinstance(image, (str, Path)) else f"view {index}"
        if isinstance(image, (str, Path)):
            loaded = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
            if loaded is None:
                raise CalibrationError(f"{image}: not an image OpenCV can read")
            image = loaded
        height, width = np.asarray(image).shape[:2]
        if detections is None:
            detections = BoardDetections(board, (width, height))
        elif detections.image_size != (width, height):
            raise CalibrationError(f"{name}: {width}x{height} px, but the first image is "
                                   f"{detections.image_size[0]}x{detections.image_size[1]} px: one camera, one size")
        corners = detect_board(image, board)
        if corners is None:
            detections.rejected.append(name)
        else:
            detections.corners_px.append(corners)
            detections.used.append(name)
    if detections is None:
        raise CalibrationError("no checkerboard images were given")
    return detections


@dataclass(frozen=True)
class Intrinsics:
    camera_matrix: np.ndarray  # (3, 3)
    distortion: np.ndarray  # (5,) k1 k2 p1 p2 k3
    width_px: int
    height_px: int
    rms_px: float = float("nan")  # reprojection RMS over the board corners
    views: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "camera_matrix", np.asarray(self.camera_matrix, float).reshape(3, 3))
        object.__setattr__(self, "distortion", np.pad(np.asarray(self.distortion, float).ravel(), (0, 5))[:5])

    @classmethod
    def nominal(cls, width_px: int, height_px: int, fovy_deg: float = 64.0) -> "Intrinsics":
        """A starting guess: centred principal point, square pixels, no distortion."""
        f = (height_px / 2.0) / np.tan(np.radians(fovy_deg) / 2.0)
        k = np.array([[f, 0, (width_px - 1) / 2.0], [0, f, (height_px - 1) / 2.0], [0, 0, 1.0]])
        return cls(k, np.zeros(5), width_px, height_px)


def distortion_flags(model: str = "k1k2p") -> int:
    """calibrateCamera flags for a distortion model: 'none', 'k1', 'k1k2', 'k1k2p' (radial k1 k2 and
    tangential p1 p2: the default) or 'full' (k3 too)."""
    import cv2

    flags = {"none": cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
             "k1": cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
             "k1k2": cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
             "k1k2p": cv2.CALIB_FIX_K3,
             "full": 0}
    if model not in flags:
        raise CalibrationError(f"distortion model {model!r}: one of {', '.join(flags)}")
    return flags[model]


def calibrate_intrinsics(detections: BoardDetections, distortion_model: str = "k1k2p",
                         min_views: int = MIN_BOARD_VIEWS) -> Intrinsics:
    """Camera matrix and distortion from the board views (cv2.calibrateCamera)."""
    import cv2

    if detections.views < min_views:
        total = detections.views + len(detections.rejected)
        raise CalibrationError(
            f"checkerboard {detections.board.columns}x{detections.board.rows} (inner corners) found in "
            f"{detections.views} of {total} images, need at least {min_views}; check that the board size counts "
            f"inner corners (columns x rows), that the whole board is in view and sharp in each image"
            + (f"; not found in: {', '.join(detections.rejected[:5])}{' ...' if len(detections.rejected) > 5 else ''}"
               if detections.rejected else ""))
    objects = [detections.board.object_points().astype(np.float32)] * detections.views
    pixels = [c.astype(np.float32).reshape(-1, 1, 2) for c in detections.corners_px]
    rms, k, d, _, _ = cv2.calibrateCamera(objects, pixels, detections.image_size, None, None,
                                          flags=distortion_flags(distortion_model), criteria=_criteria(200, 1e-12))
    return Intrinsics(k, d.ravel(), *detections.image_size, rms_px=float(rms), views=detections.views)


# ---------------------------------------------------------------------------------------------------------
# Surveyed floor points
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FloorPoints:
    """Surveyed points: arena coordinates (N, 3) in metres (z = height above the floor) and the pixels (N, 2)
    where they are seen, each flagged held out (kept for the error report, never fitted) or not."""

    arena_m: np.ndarray
    pixels: np.ndarray
    held_out: np.ndarray
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        arena = np.asarray(self.arena_m, float)
        if arena.ndim == 2 and arena.shape[1] == 2:
            arena = np.column_stack([arena, np.zeros(len(arena))])
        arena = arena.reshape(-1, 3)
        pixels = np.asarray(self.pixels, float).reshape(-1, 2)
        held = np.asarray(self.held_out, bool).ravel()
        if held.size == 1 and len(arena) != 1:
            held = np.full(len(arena), bool(held[0]))
        if not (len(arena) == len(pixels) == len(held)):
            raise CalibrationError(f"floor points: {len(arena)} arena positions, {len(pixels)} pixels and "
                                   f"{len(held)} held-out flags: one of each per point")
        if not (np.all(np.isfinite(arena)) and np.all(np.isfinite(pixels))):
            raise CalibrationError("floor points: positions and pixels must be finite numbers")
        object.__setattr__(self, "arena_m", arena)
        object.__setattr__(self, "pixels", pixels)
        object.__setattr__(self, "held_out", held)
        names = tuple(self.names) or tuple(f"p{i:03d}" for i in range(len(arena)))
        if len(names) != len(arena):
            raise CalibrationError(f"floor points: {len(names)} names for {len(arena)} points")
        object.__setattr__(self, "names", names)

    def __len__(self) -> int:
        return len(self.arena_m)

    def subset(self, mask: np.ndarray) -> "FloorPoints":
        mask = np.asarray(mask)
        return FloorPoints(self.arena_m[mask], self.pixels[mask], self.held_out[mask],
                           tuple(np.asarray(self.names, dtype=object)[mask]))

    @property
    def fit(self) -> "FloorPoints":
        return self.subset(~self.held_out)

    @property
    def held(self) -> "FloorPoints":
        return self.subset(self.held_out)

    def with_holdout(self, fraction: float, seed: int = 0) -> "FloorPoints":
        """The same points with a random `fraction` held out, drawn within each height so that every height
        is represented in both sets where it can be."""
        if not 0.0 < fraction < 1.0:
            raise CalibrationError(f"held-out fraction {fraction} must be between 0 and 1")
        rng = np.random.default_rng(seed)
        held = np.zeros(len(self), bool)
        heights = np.round(self.arena_m[:, 2], 4)
        for height in np.unique(heights):
            index = np.flatnonzero(heights == height)
            count = int(round(fraction * len(index)))
            if len(index) >= 2:
                count = min(max(count, 1), len(index) - 1)
            held[rng.choice(index, count, replace=False)] = True
        return FloorPoints(self.arena_m, self.pixels, held, self.names)

    # CSV: x_m,y_m,z_m,u_px,v_px[,held_out][,name]; z_m may be left out (0: on the floor).
    def to_csv(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as stream:
            writer = csv.writer(stream)
            writer.writerow(["name", "x_m", "y_m", "z_m", "u_px", "v_px", "held_out"])
            for name, (x, y, z), (u, v), held in zip(self.names, self.arena_m, self.pixels, self.held_out):
                writer.writerow([name, f"{x:.6f}", f"{y:.6f}", f"{z:.6f}", f"{u:.4f}", f"{v:.4f}", int(held)])
        return path

    @classmethod
    def from_csv(cls, path: str | Path) -> tuple["FloorPoints", bool]:
        """The points, and whether the file said which are held out (a `held_out` column)."""
        path = Path(path)
        try:
            text = path.read_text()
        except FileNotFoundError:
            raise CalibrationError(f"{path}: no such floor-points file") from None
        rows = list(csv.DictReader(line for line in text.splitlines() if line.strip() and not line.startswith("#")))
        if not rows:
            raise CalibrationError(f"{path}: no floor points (expected a header x_m,y_m,z_m,u_px,v_px[,held_out])")
        columns = {c.strip() for c in rows[0] if c is not None}
        missing = {"x_m", "y_m", "u_px", "v_px"} - columns
        if missing:
            raise CalibrationError(f"{path}: missing columns {sorted(missing)}; expected x_m,y_m,z_m,u_px,v_px"
                                   f"[,held_out][,name], got {sorted(columns)}")
        has_held = "held_out" in columns
        arena, pixels, held, names = [], [], [], []
        for line, row in enumerate(rows, start=2):
            row = {k.strip(): (v or "").strip() for k, v in row.items() if k is not None}
            try:
                arena.append([float(row["x_m"]), float(row["y_m"]), float(row.get("z_m") or 0.0)])
                pixels.append([float(row["u_px"]), float(row["v_px"])])
            except ValueError as error:
                raise CalibrationError(f"{path}:{line}: {error}") from None
            flag = row.get("held_out", "0").lower()
            if flag not in ("0", "1", "true", "false", "yes", "no", ""):
                raise CalibrationError(f"{path}:{line}: held_out must be 0/1 or true/false, got {flag!r}")
            held.append(flag in ("1", "true", "yes"))
            names.append(row.get("name") or f"p{line - 2:03d}")
        return cls(np.array(arena), np.array(pixels), np.array(held), tuple(names)), has_held


def check_points(points: FloorPoints) -> None:
    fit, held = int((~points.held_out).sum()), int(points.held_out.sum())
    if fit < MIN_FIT_POINTS:
        raise CalibrationError(f"{fit} surveyed floor points to fit the pose ({held} held out), need at least "
                               f"{MIN_FIT_POINTS}: survey more points spread over the arena")
    if held < MIN_HELD_OUT_POINTS:
        raise CalibrationError(f"{held} held-out surveyed points, need at least {MIN_HELD_OUT_POINTS} to report an "
                               f"honest error: hold some out (a held_out column, or a held-out fraction)")


# ---------------------------------------------------------------------------------------------------------
# Error report
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ErrorReport:
    """Horizontal errors of back-projected points against their surveyed positions, and the reprojection."""

    errors_mm: np.ndarray  # (N,) per point, Euclidean in the floor plane
    residuals_px: np.ndarray  # (N, 2) projected minus observed pixels
    heights_m: np.ndarray  # (N,)

    @property
    def count(self) -> int:
        return len(self.errors_mm)

    @property
    def mean_mm(self) -> float:
        return float(np.mean(self.errors_mm))

    @property
    def median_mm(self) -> float:
        return float(np.median(self.errors_mm))

    @property
    def max_mm(self) -> float:
        return float(np.max(self.errors_mm))

    @property
    def rms_mm(self) -> float:
        return float(np.sqrt(np.mean(self.errors_mm ** 2)))

    @property
    def reprojection_rms_px(self) -> float:
        return float(np.sqrt(np.mean(np.sum(self.residuals_px ** 2, axis=1))))

    def by_height(self) -> dict[float, tuple[int, float, float]]:
        """height_m -> (count, mean_mm, max_mm)."""
        heights = np.round(self.heights_m, 4)
        return {float(h): (int((heights == h).sum()), float(self.errors_mm[heights == h].mean()),
                           float(self.errors_mm[heights == h].max())) for h in np.unique(heights)}

    def summary(self) -> str:
        return (f"mean {self.mean_mm:.3f} mm, median {self.median_mm:.3f} mm, max {self.max_mm:.3f} mm over "
                f"{self.count} points; reprojection RMS {self.reprojection_rms_px:.3f} px")


def evaluate(geometry: CameraGeometry, arena_m: np.ndarray, pixels: np.ndarray) -> ErrorReport:
    """Back-project `pixels` (N, 2) at the surveyed heights arena_m[:, 2] and compare with arena_m[:, :2]."""
    arena = np.asarray(arena_m, float).reshape(-1, 3)
    pixels = np.asarray(pixels, float).reshape(-1, 2)
    if len(arena) == 0:
        raise CalibrationError("no points to evaluate the calibration on")
    estimated = geometry.back_project(pixels, arena[:, 2])
    errors = np.linalg.norm(estimated - arena[:, :2], axis=1) * 1000.0
    errors = np.where(np.isfinite(errors), errors, np.inf)
    residuals = geometry.project(arena) - pixels
    return ErrorReport(errors, residuals, arena[:, 2].copy())


# ---------------------------------------------------------------------------------------------------------
# Pose (and intrinsics) over the floor
# ---------------------------------------------------------------------------------------------------------
def _geometry(k, d, rvec, tvec, width, height) -> CameraGeometry:
    import cv2

    rotation, _ = cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))
    return CameraGeometry(k, np.pad(np.asarray(d, float).ravel(), (0, 5))[:5], rotation,
                          np.asarray(tvec, float).ravel(), int(width), int(height))


def _check_above(geometry: CameraGeometry, method: str) -> CameraGeometry:
    if not geometry.centre_m[2] > 0:
        raise CalibrationError(f"{method}: the solved camera is not above the floor "
                               f"(centre at {np.round(geometry.centre_m, 3)} m): check the surveyed points' pixels")
    return geometry


def solve_floor_pose(intrinsics: Intrinsics, points: FloorPoints) -> CameraGeometry:
    """Arena -> camera pose from the (fit) surveyed points with fixed intrinsics: SQPnP (global, planar or
    not) then Levenberg-Marquardt refinement (cv2.solvePnPRefineLM)."""
    import cv2

    objects = np.ascontiguousarray(points.arena_m, np.float64).reshape(-1, 1, 3)
    pixels = np.ascontiguousarray(points.pixels, np.float64).reshape(-1, 1, 2)
    k, d = intrinsics.camera_matrix, intrinsics.distortion
    ok, rvec, tvec = cv2.solvePnP(objects, pixels, k, d, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        ok, rvec, tvec = cv2.solvePnP(objects, pixels, k, d, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise CalibrationError("solvePnP found no pose for the surveyed points")
    rvec, tvec = cv2.solvePnPRefineLM(objects, pixels, k, d, rvec, tvec, _criteria(100, 1e-12))
    return _check_above(_geometry(k, d, rvec, tvec, intrinsics.width_px, intrinsics.height_px), "pnp")


def _bundle(views_objects, views_pixels, intrinsics: Intrinsics, flags: int):
    import cv2

    objects = [np.ascontiguousarray(o, np.float32).reshape(-1, 1, 3) for o in views_objects]
    pixels = [np.ascontiguousarray(p, np.float32).reshape(-1, 1, 2) for p in views_pixels]
    return cv2.calibrateCamera(objects, pixels, (intrinsics.width_px, intrinsics.height_px),
                               intrinsics.camera_matrix.copy(), intrinsics.distortion.copy().reshape(1, 5),
                               flags=flags | cv2.CALIB_USE_INTRINSIC_GUESS, criteria=_criteria(200, 1e-12))


def solve_joint(intrinsics: Intrinsics, detections: BoardDetections, points: FloorPoints,
                distortion_model: str = "k1k2p") -> CameraGeometry:
    """Intrinsics, distortion and the floor pose in one bundle adjustment over the board views and the
    surveyed points (the floor points are one more, non-planar view), started from `intrinsics`."""
    board = detections.board.object_points()
    start = solve_floor_pose(intrinsics, points)  # calibrateCamera's own start for a non-planar view is DLT
    _, k, d, rvecs, tvecs = _bundle([board] * detections.views + [points.arena_m],
                                    detections.corners_px + [points.pixels], intrinsics,
                                    distortion_flags(distortion_model))
    geometry = _geometry(k, d, rvecs[-1], tvecs[-1], intrinsics.width_px, intrinsics.height_px)
    if np.linalg.norm(geometry.centre_m - start.centre_m) > 0.5:  # the bundle fell into another minimum
        raise CalibrationError("joint: the bundle adjustment moved the camera by more than 0.5 m from the PnP pose")
    return _check_above(geometry, "joint")


def solve_floor_only(intrinsics: Intrinsics, points: FloorPoints, distortion_model: str = "k1") -> CameraGeometry:
    """Tsai's single-view calibration from the surveyed points alone: focal length, principal point, radial
    distortion and pose, started from `intrinsics` (e.g. Intrinsics.nominal). With all points on one plane the
    focal length cannot be told from the camera's height: it is then kept fixed."""
    import cv2

    flags = distortion_flags(distortion_model) | cv2.CALIB_FIX_ASPECT_RATIO
    if np.ptp(points.arena_m[:, 2]) < 0.02:
        flags |= cv2.CALIB_FIX_FOCAL_LENGTH
    start = solve_floor_pose(intrinsics, points)
    rvec, _ = cv2.Rodrigues(start.rotation)
    objects = [np.ascontiguousarray(points.arena_m, np.float32).reshape(-1, 1, 3)]
    pixels = [np.ascontiguousarray(points.pixels, np.float32).reshape(-1, 1, 2)]
    _, k, d, rvecs, tvecs = cv2.calibrateCamera(
        objects, pixels, (intrinsics.width_px, intrinsics.height_px), intrinsics.camera_matrix.copy(),
        intrinsics.distortion.copy().reshape(1, 5), flags=flags | cv2.CALIB_USE_INTRINSIC_GUESS,
        criteria=_criteria(200, 1e-12))
    return _check_above(_geometry(k, d, rvecs[0], tvecs[0], intrinsics.width_px, intrinsics.height_px), "floor")


@dataclass
class CalibrationResult:
    geometry: CameraGeometry
    method: str
    intrinsics: Intrinsics  # from the boards (or the starting guess when there were none)
    fit: ErrorReport  # on the points fitted
    held_out: ErrorReport  # on the held-out points: the honest figure
    cross_validation_mm: dict[str, float] = field(default_factory=dict)  # method -> k-fold mean error (fit points)

    def error_mm(self) -> dict:
        """The `calibration_error_mm` section of the calibration YAML."""
        held = self.held_out
        return {"mean": round(held.mean_mm, 4), "median": round(held.median_mm, 4), "max": round(held.max_mm, 4),
                "held_out_points": held.count, "fit_points": self.fit.count,
                "held_out_reprojection_rms_px": round(held.reprojection_rms_px, 4),
                "board_reprojection_rms_px": (round(self.intrinsics.rms_px, 4)
                                              if np.isfinite(self.intrinsics.rms_px) else None),
                "board_views": self.intrinsics.views, "method": self.method}

    def summary(self) -> str:
        lines = []
        if self.intrinsics.views:
            lines.append(f"boards: {self.intrinsics.views} views, reprojection RMS {self.intrinsics.rms_px:.3f} px")
        else:
            lines.append("boards: none; intrinsics from the surveyed points alone")
        if self.cross_validation_mm:
            lines.append("cross-validation on the fit points: " + ", ".join(
                f"{m} {e:.3f} mm" for m, e in self.cross_validation_mm.items()))
        k = self.geometry.camera_matrix
        lines.append(f"method {self.method}: fx {k[0, 0]:.2f} fy {k[1, 1]:.2f} cx {k[0, 2]:.2f} cy {k[1, 2]:.2f} px, "
                     f"distortion {np.array2string(self.geometry.distortion, precision=5)}, camera at "
                     f"{np.array2string(self.geometry.centre_m, precision=4)} m")
        lines.append(f"fit ({self.fit.count} points): {self.fit.summary()}")
        lines.append(f"HELD OUT ({self.held_out.count} points): {self.held_out.summary()}")
        for height, (count, mean, worst) in self.held_out.by_height().items():
            lines.append(f"  held out at z = {height * 1000:5.1f} mm: {count:3d} points, mean {mean:.3f} mm, "
                         f"max {worst:.3f} mm")
        return "\n".join(lines)


def _solve(method: str, intrinsics: Intrinsics, detections: BoardDetections | None, points: FloorPoints,
           distortion_model: str) -> CameraGeometry:
    if method == "pnp":
        return solve_floor_pose(intrinsics, points)
    if method == "joint":
        if detections is None:
            raise CalibrationError("method 'joint' needs checkerboard views: give the board images")
        return solve_joint(intrinsics, detections, points, distortion_model)
    if method == "floor":
        return solve_floor_only(intrinsics, points, "k1" if detections is None else distortion_model)
    raise CalibrationError(f"method {method!r}: one of {', '.join(METHODS)}")


def cross_validate(method: str, intrinsics: Intrinsics, detections: BoardDetections | None, points: FloorPoints,
                   distortion_model: str, folds: int = 5, seed: int = 0) -> float:
    """Mean back-projection error (mm) of `method` over k folds of the points given (the fit points)."""
    import cv2

    rng = np.random.default_rng(seed)
    order = rng.permutation(len(points))
    folds = max(2, min(folds, len(points) // MIN_FIT_POINTS))
    errors = []
    for fold in np.array_split(order, folds):
        test = np.zeros(len(points), bool)
        test[fold] = True
        try:
            geometry = _solve(method, intrinsics, detections, points.subset(~test), distortion_model)
        except (CalibrationError, cv2.error):  # a method that fails on a fold scores infinity
            return float("inf")
        errors.append(evaluate(geometry, points.arena_m[test], points.pixels[test]).errors_mm)
    return float(np.mean(np.concatenate(errors)))


def calibrate(points: FloorPoints, intrinsics: Intrinsics | None = None, detections: BoardDetections | None = None,
              method: str = "auto", distortion_model: str = "k1k2p", image_size: tuple[int, int] | None = None,
              seed: int = 0) -> CalibrationResult:
    """The full calibration from surveyed points (flagged fit / held out) and, if any, the board views and the
    intrinsics found on them. Reports the error on the held-out points only."""
    if method not in METHODS:
        raise CalibrationError(f"method {method!r}: one of {', '.join(METHODS)}")
    check_points(points)
    if intrinsics is None and detections is not None:
        intrinsics = calibrate_intrinsics(detections, distortion_model)
    if intrinsics is None:
        if image_size is None:
            raise CalibrationError("without checkerboard views the image size must be given")
        if np.ptp(points.fit.arena_m[:, 2]) < 0.02:
            raise CalibrationError("without checkerboard views the surveyed points must be at two or more heights "
                                   "(e.g. targets on posts) to find the focal length; all the fit points are on "
                                   "one plane")
        intrinsics = Intrinsics.nominal(*image_size)
        boards = False
    else:
        boards = True
    fit = points.fit
    if method == "auto":
        candidates = ["pnp", "joint", "floor"] if detections is not None and detections.views else (
            ["pnp", "floor"] if boards else ["floor"])
        scores = {m: cross_validate(m, intrinsics, detections, fit, distortion_model, seed=seed) for m in candidates}
        chosen = min(scores, key=lambda m: scores[m])
        if not np.isfinite(scores[chosen]):
            raise CalibrationError(f"no method could calibrate from these points (cross-validation: {scores})")
    else:
        if method == "joint" and (detections is None or not detections.views):
            raise CalibrationError("method joint needs checkerboard views")
        if method == "pnp" and not boards:
            raise CalibrationError("method pnp needs intrinsics (checkerboard views)")
        scores, chosen = {}, method
    geometry = _solve(chosen, intrinsics, detections, fit, distortion_model)
    return CalibrationResult(geometry, chosen, intrinsics, evaluate(geometry, fit.arena_m, fit.pixels),
                             evaluate(geometry, points.held.arena_m, points.held.pixels), scores)


def parse_image_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise CalibrationError(f"image size {text!r}: expected WIDTHxHEIGHT in pixels, e.g. 1032x778") from None
    return width, height


def calibrate_from_files(images, board: BoardSpec | None, floor_points: str | Path, holdout: float | None = None,
                         seed: int = 0, method: str = "auto", distortion_model: str = "k1k2p",
                         image_size: tuple[int, int] | None = None) -> tuple[CalibrationResult, FloorPoints]:
    """The calibration of a real session: checkerboard images (a folder, a glob, files; may be None for a
    floor-only calibration with `image_size`) and a CSV of surveyed points x_m,y_m,z_m,u_px,v_px[,held_out].
    The held-out set is the CSV's `held_out` column, or a random `holdout` fraction (0.3 when neither)."""
    points, has_held = FloorPoints.from_csv(floor_points)
    if holdout is not None or not has_held:
        points = points.with_holdout(0.3 if holdout is None else holdout, seed=seed)
    detections = None
    if images:
        if board is None:
            raise CalibrationError("checkerboard images need the board's size (inner corners) and square size")
        detections = detect_boards(list_images(images), board)
        if image_size is not None and tuple(image_size) != detections.image_size:
            raise CalibrationError(f"image size {image_size} given, but the images are {detections.image_size}")
    result = calibrate(points, detections=detections, method=method, distortion_model=distortion_model,
                       image_size=image_size, seed=seed)
    return result, points
