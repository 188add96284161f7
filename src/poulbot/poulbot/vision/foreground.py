"""The animals' foreground: which pixels are animal, where they are on the floor, and the connected blobs.

Two modes. "colour" (the default): chicks are white-yellow on a black floor, so a pixel is foreground when it
is bright, yellow ((R + G) / 2 - B above a threshold, which leaves out the grey robot body and walls) and not
strongly coloured (colour subtraction below a threshold, which leaves out the robots' markers and lit LEDs).
"background": for other animals and floors, a pixel is foreground when its grey level differs from a
background model (poulbot.vision.background: a given image, the median of frames, or a slowly updated running
model) by more than a threshold, in the animals' direction (`contrast`: dark, bright, either, or auto). With
contrast "auto" or no threshold, `fit(frames)` (offline) or `partial_fit(frame)` (live, frame by frame)
decides them from the data; the values chosen are `contrast_` and `threshold_` (`settings_of` writes them out).
The walls (pixels whose floor point at the animals' height lies outside the arena), whatever lies outside the
region of interest (`roi_px`, `roi_polygon_px`) and each robot's footprint (its body from the floor to its top,
as the camera sees it, from the robot detector's pose) are masked out.

The image is downsampled first (`downsample`, 2 by default: a chick still covers about 30 pixels), the
foreground pixels are looked up in per-pixel arena maps computed once from the calibration at the feature
height, and accumulated into square bins (`bin_size_m`, 1 cm by default): the tracker gets a few hundred to a
few thousand weighted points per frame, not a million pixels. Weights are in full-resolution pixels.

Blobs smaller than `min_blob_fraction` of one animal are left out of the blobs; in background mode their
pixels are left out of the points too (texture and specks are not animal). One animal is what the tracker says
(`set_animal_pixels`); until it has, in background mode the typical blob of the frames the detector was fitted
on (`blob_pixels_`: the blob size that holds the lower quarter of the foreground pixels), in colour mode
`min_blob_pixels` (full-resolution pixels, the simulated chicks' floor). In background mode no size is written in
pixels, so that the same clip at two scales gives the same animals: besides that rule, the mask is opened by a
disc `open_thickness_fraction` of the animals' thickness across (`thickness_px_`, measured on the fit frames), on
the difference image enlarged until the animals are FINE_THICKNESS_PX thick (a fixed 3x3 opening would eat a fish
3 px wide in small footage and hardly touch it in large footage). Colour mode (the simulated chicks, measured so)
keeps a 3x3 opening.

`foreground_from_settings` builds a detector from a plain dict with the detector node's parameter names
(FOREGROUND_PARAMETERS), and `settings_of` gives that dict back with the automatic choices resolved.
"""
from __future__ import annotations

import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from poulbot.arena import Arena
from poulbot.robot.body import ROBOT_TOP_HEIGHT_M
from poulbot.tooling.ros_params import ParamSpec, did_you_mean
from poulbot.vision.background import (
    CONTRASTS,
    ImageBackground,
    MedianBackground,
    RunningBackground,
    as_grey,
    choose_contrast,
    evenly_spaced,
    otsu_threshold,
    signed_difference,
)
from poulbot.vision.camera_geometry import CameraGeometry

MODES = ("colour", "background")
BACKGROUND_SOURCES = ("median", "file", "running")
# Frames (of those given to fit) on which the automatic contrast and threshold are decided: a histogram's worth.
AUTO_FRAMES = 20
# Background mode: thinner animals are measured and opened on the difference image enlarged to this thickness
# (a binary mask a pixel or two across cannot be opened by a fraction of it).
FINE_THICKNESS_PX = 8.0


@dataclass
class Blob:
    x_m: float
    y_m: float
    u_px: float
    v_px: float
    area_m2: float
    pixel_count: int
    covariance_m2: np.ndarray  # [xx, xy, yy]
    orientation_rad: float
    compactness: float


@dataclass
class ForegroundResult:
    x_m: np.ndarray  # (B,) bin centres
    y_m: np.ndarray
    weight: np.ndarray  # (B,) full-resolution pixels in the bin
    pixel_count: int  # foreground pixels (full resolution) before binning
    blobs: list[Blob]
    mask: np.ndarray  # (H / downsample, W / downsample) uint8 foreground, for debugging


@dataclass
class ForegroundDetector:
    geometry: CameraGeometry
    arena: Arena = field(default_factory=Arena)
    feature_height_m: float = 0.04
    downsample: int = 2
    mode: str = "colour"  # "colour" or "background"
    min_brightness: int = 100  # colour mode: max(R, G, B), 0..255
    min_yellowness: int = 30  # colour mode: (R + G) / 2 - B; a chick scores 60-90, grey surfaces about 0
    max_colourfulness: int = 150  # colour mode: max(R,G,B) - min(R,G,B): markers and LEDs are above, chicks below
    background: np.ndarray | None = None  # background mode, source "file": BGR or grey scene without animals
    min_difference: int | None = 25  # background mode: grey levels 0..255; None: chosen by fit (Otsu)
    bin_size_m: float = 0.01
    wall_margin_m: float = 0.0
    robot_mask_radius_m: float = 0.086  # footprint masked around each robot: its radius, 8.5 cm, and 1 mm
    robot_height_m: float = ROBOT_TOP_HEIGHT_M  # its top, with the markers
    min_blob_pixels: float = 16.0  # full-resolution pixels (4 downsampled pixels at downsample 2)
    contrast: str = "either"  # background mode: "dark", "bright", "either" or "auto" (decided by fit)
    background_source: str = "file"  # "file" (the given `background`), "median" or "running" (fit on frames)
    background_frames: int = 50  # median and running sources: frames of the median
    background_time_s: float = 120.0  # running source: time constant of its update
    roi_px: Sequence[float] | None = None  # (x0, y0, x1, y1) full-resolution pixels, x1 and y1 excluded
    roi_polygon_px: np.ndarray | None = None  # (K, 2) corners in full-resolution pixels
    min_blob_fraction: float = 0.25  # of one animal's pixels (set_animal_pixels), when known
    # Background mode: parts of the foreground thinner than this fraction of the animals' thickness are cut off
    # (an opening by a disc of that width; 0: none): specks, and the thin threads that join neighbours.
    open_thickness_fraction: float = 0.8
    animal_thickness_px: float = 0.0  # background mode: the animals' thickness (full-res px) if known; 0 = measure
    background_file: str = ""  # where `background` was read from (kept for settings_of)

    def __post_init__(self) -> None:
        import cv2

        self._check_settings()
        small = self._scaled_geometry()
        self._map_x, self._map_y = small.floor_maps(self.feature_height_m)
        on_floor = ((self._map_x >= self.wall_margin_m) & (self._map_x <= self.arena.size_m - self.wall_margin_m)
                    & (self._map_y >= self.wall_margin_m) & (self._map_y <= self.arena.size_m - self.wall_margin_m))
        self._arena_mask = (on_floor & self._roi_mask(small.width_px, small.height_px)).astype(np.uint8) * 255
        if not self._arena_mask.any():
            raise ValueError("no pixel lies both on the arena's floor and inside the region of interest: check "
                             "the calibration, the arena size and roi_px / roi_polygon_px")
        # Local area of a downsampled pixel on the floor (m^2), for blob areas.
        dx = np.gradient(self._map_x, axis=1)
        dy = np.gradient(self._map_y, axis=0)
        self._pixel_area_m2 = np.abs(dx * dy).astype(np.float32)
        self._small_geometry = small
        # Work only inside the bounding box of the floor and the region of interest.
        rows, cols = np.nonzero(self._arena_mask)
        self._roi = (slice(int(rows.min()), int(rows.max()) + 1), slice(int(cols.min()), int(cols.max()) + 1))
        self._bins_per_side = int(np.ceil(self.arena.size_m / self.bin_size_m))
        self._kernel = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))  # colour mode only (see above)
        # Around the animals, where the running background is not updated: their faint edges lie below threshold.
        self._margin_kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
        self.animal_pixels_: float | None = None
        self.blob_pixels_: float | None = None  # background mode: the fit frames' typical blob (full-res pixels)
        self.thickness_px_: float | None = None  # background mode: the fit frames' foreground thickness (small px)
        self.fine_factor_ = 1.0  # background mode: the enlargement at which thin animals are opened
        if self.animal_thickness_px > 0:
            self._set_thickness(self.animal_thickness_px / self.downsample)
        self.background_model = self._background_model()
        self.contrast_: str | None = None if self.contrast == "auto" else self.contrast
        self.threshold_: int | None = self.min_difference
        self.contrast_tails_: tuple[float, float] | None = None  # (dark, bright) evidence of an automatic contrast
        self._pending: list[np.ndarray] = []
        self._last_time_s: float | None = None

    def _check_settings(self) -> None:
        if self.downsample < 1:
            raise ValueError(f"downsample must be >= 1, got {self.downsample}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be 'colour' or 'background', got {self.mode!r}")
        if self.contrast not in CONTRASTS:
            raise ValueError(f"contrast must be one of {', '.join(CONTRASTS)}, got {self.contrast!r}")
        if self.background_source not in BACKGROUND_SOURCES:
            raise ValueError(f"background_source must be one of {', '.join(BACKGROUND_SOURCES)}, "
                             f"got {self.background_source!r}")
        if self.mode == "background" and self.background_source == "file" and self.background is None:
            raise ValueError("background mode needs a background image (give `background`), or background_source "
                             "'median' or 'running' and frames to fit")
        if self.background is not None:
            size = np.shape(self.background)[:2]
            if size != (self.geometry.height_px, self.geometry.width_px):
                raise ValueError(f"the background image is {size[1]}x{size[0]} px, the camera's frames are "
                                 f"{self.geometry.width_px}x{self.geometry.height_px}: give an image of the "
                                 f"empty scene from this camera")
        if self.min_difference is not None and not 0 <= self.min_difference <= 255:
            raise ValueError(f"the threshold (min_difference) must be 0..255 grey levels, got {self.min_difference}")
        if not 0.0 <= self.min_blob_fraction <= 1.0:
            raise ValueError(f"min_blob_fraction must be 0..1 (of one animal's pixels), got {self.min_blob_fraction}")
        if not self.min_blob_pixels >= 0:
            raise ValueError(f"min_blob_pixels must be >= 0 pixels, got {self.min_blob_pixels}")
        if not (self.open_thickness_fraction >= 0 and self.animal_thickness_px >= 0):
            raise ValueError(f"open_thickness_fraction ({self.open_thickness_fraction}) and animal_thickness_px "
                             f"({self.animal_thickness_px}) must be >= 0 (0: no opening; 0: measured)")
        if self.background_frames < 1:
            raise ValueError(f"background_frames must be >= 1, got {self.background_frames}")

    def _roi_mask(self, width: int, height: int) -> np.ndarray:
        """(height, width) bool: the downsampled pixels whose centres lie in the rectangle and the polygon."""
        import cv2

        f, full_width, full_height = self.downsample, self.geometry.width_px, self.geometry.height_px
        inside = np.ones((height, width), bool)
        if self.roi_px is not None:
            x0, y0, x1, y1 = check_rectangle(self.roi_px, full_width, full_height)
            cols, rows = (np.arange(width) + 0.5) * f - 0.5, (np.arange(height) + 0.5) * f - 0.5
            inside &= ((rows >= y0) & (rows < y1))[:, None] & ((cols >= x0) & (cols < x1))[None, :]
        if self.roi_polygon_px is not None:
            corners = check_polygon(self.roi_polygon_px, full_width, full_height)
            polygon = np.zeros((height, width), np.uint8)
            cv2.fillPoly(polygon, [np.round((corners + 0.5) / f - 0.5).astype(np.int32)], 1)
            inside &= polygon > 0
        return inside

    def _background_model(self):
        if self.background_source == "median":
            return MedianBackground(self.background_frames)
        if self.background_source == "running":
            return RunningBackground(time_constant_s=self.background_time_s, frame_count=self.background_frames)
        if self.background is None:
            return None
        return ImageBackground(as_grey(self._shrink(np.asarray(self.background), self._roi)))

    def _scaled_geometry(self) -> CameraGeometry:
        f = float(self.downsample)
        k = self.geometry.camera_matrix.copy()
        # Pixel centres: full-resolution (u + 0.5) / f - 0.5 is the downsampled coordinate.
        k[0, 0] /= f
        k[1, 1] /= f
        k[0, 2] = (k[0, 2] + 0.5) / f - 0.5
        k[1, 2] = (k[1, 2] + 0.5) / f - 0.5
        return CameraGeometry(k, self.geometry.distortion, self.geometry.rotation, self.geometry.translation,
                              self.geometry.width_px // self.downsample, self.geometry.height_px // self.downsample)

    def _shrink(self, image: np.ndarray, roi: tuple[slice, slice] | None = None) -> np.ndarray:
        """Downsampled image, or the downsampled region `roi` (in downsampled pixels) of it."""
        import cv2

        f = self.downsample
        if roi is None:
            roi = (slice(0, self.geometry.height_px // f), slice(0, self.geometry.width_px // f))
        rows, cols = roi
        region = image[rows.start * f:rows.stop * f, cols.start * f:cols.stop * f]
        if f == 1:
            return region
        return cv2.resize(region, (cols.stop - cols.start, rows.stop - rows.start), interpolation=cv2.INTER_AREA)

    # --- the animal model and the fitted state -------------------------------------------------------------

    def set_animal_pixels(self, pixels: float | None) -> None:
        """One animal's foreground weight (full-resolution pixels), from the tracker's animal model; None: not
        known (the minimum blob is then `min_blob_pixels`)."""
        if pixels is not None and not (np.isfinite(pixels) and pixels > 0):
            raise ValueError(f"an animal's pixel weight must be a number > 0, got {pixels}")
        self.animal_pixels_ = None if pixels is None else float(pixels)

    @property
    def effective_min_blob_pixels(self) -> float:
        """The smallest blob kept (full-resolution pixels): a fraction of one animal once known, else (background
        mode) of the fit frames' typical blob, else the floor `min_blob_pixels`."""
        animal = self.animal_pixels_ if self.animal_pixels_ is not None else self.blob_pixels_
        if animal is None:
            return float(self.min_blob_pixels)
        return self.min_blob_fraction * animal

    @property
    def fitted(self) -> bool:
        """Whether `detect` can run: always in colour mode; in background mode once the background is known and
        the contrast and threshold are chosen."""
        if self.mode != "background":
            return True
        return (self.background_model is not None and self.background_model.ready and self.contrast_ is not None
                and self.threshold_ is not None)

    @property
    def frames_collected(self) -> int:
        """Frames `partial_fit` holds towards the fit (0 once fitted)."""
        return 0 if self.fitted else len(self._pending)

    @property
    def frames_to_fit(self) -> int:
        """How many frames `partial_fit` collects before the detector is fitted (0 if it needs none)."""
        if self.fitted:
            return 0
        if self.background_source == "file":
            return min(self.background_frames, AUTO_FRAMES)
        return self.background_frames

    def fit(self, frames: Sequence[np.ndarray]) -> "ForegroundDetector":
        """Background mode: the background (sources median and running: the median of `frames`, sampled evenly
        down to `background_frames`), then the automatic contrast and threshold from `frames` (BGR or grey, the
        camera's size). Colour mode: nothing to fit."""
        if self.mode != "background":
            return self
        if not len(frames):
            raise ValueError("fit needs at least one frame")
        greys = [self._small_grey(frame) for frame in evenly_spaced(frames, max(self.background_frames,
                                                                                 AUTO_FRAMES))]
        if self.background_source != "file":
            self.background_model.fit(greys)
        self._resolve_automatic(evenly_spaced(greys, AUTO_FRAMES))
        self._pending = []
        return self

    def partial_fit(self, image: np.ndarray) -> bool:
        """Live: one more frame towards `fit` (the first `frames_to_fit` frames are collected, then fitted);
        True once fitted."""
        if self.fitted:
            return True
        self._pending.append(self._small_grey(image))
        if len(self._pending) >= self.frames_to_fit:
            greys, self._pending = self._pending, []
            if self.background_source != "file":
                self.background_model.fit(greys)
            self._resolve_automatic(evenly_spaced(greys, AUTO_FRAMES))
        return self.fitted

    def _resolve_automatic(self, greys: Sequence[np.ndarray]) -> None:
        """The automatic contrast and threshold, then what the fit frames say of the animals' size."""
        import cv2

        background, region = self.background_model.background_, self._arena_mask[self._roi]
        if self.contrast == "auto":
            self.contrast_, dark, bright = choose_contrast(greys, background, region)
            self.contrast_tails_ = (dark, bright)
        if self.min_difference is None:
            contrast = self.contrast_
            assert contrast is not None  # the given one, or chosen just above
            self.threshold_ = otsu_threshold([signed_difference(g, background, contrast) for g in greys], region)
        masks = [self._threshold_mask(g) for g in greys]
        typical = typical_blob_pixels(masks)
        if not self.animal_thickness_px:  # else given (a settings file), as the run that wrote it measured it
            self._measure_thickness(greys, foreground_thickness(masks))
        if self.thickness_px_:  # the running background's margin round the animals: half their thickness
            self._margin_kernel = cv2.getStructuringElement(
                cv2.MORPH_ELLIPSE, (2 * int(np.ceil(0.5 * self.thickness_px_)) + 1,) * 2)
        self.blob_pixels_ = None if typical is None else typical * self.downsample ** 2

    def _set_thickness(self, thickness_px: float | None) -> None:
        self.thickness_px_ = thickness_px
        self.fine_factor_ = max(1.0, FINE_THICKNESS_PX / thickness_px) if thickness_px else 1.0

    def _measure_thickness(self, greys: Sequence[np.ndarray], coarse_px: float | None) -> None:
        """The animals' thickness (`thickness_px_`), measured where they are at least FINE_THICKNESS_PX thick
        (the difference images enlarged by `fine_factor_`), since a binary mask cannot tell 1.6 px from 2."""
        self.thickness_px_, self.fine_factor_ = coarse_px, 1.0
        if coarse_px and coarse_px < FINE_THICKNESS_PX:
            self.fine_factor_ = FINE_THICKNESS_PX / coarse_px
            fine = foreground_thickness([self._fine_mask(g) for g in greys])
            self._set_thickness(None if fine is None else fine / self.fine_factor_)

    def _fine_mask(self, grey: np.ndarray) -> np.ndarray:
        """The threshold mask of the difference image enlarged by `fine_factor_` (bilinear)."""
        import cv2

        difference = self._difference(grey)
        if self.fine_factor_ > 1.0:
            difference = cv2.resize(difference, None, fx=self.fine_factor_, fy=self.fine_factor_,
                                    interpolation=cv2.INTER_LINEAR)
        assert self.threshold_ is not None  # fitted
        return cv2.threshold(difference, self.threshold_, 255, cv2.THRESH_BINARY)[1]

    def _difference(self, grey: np.ndarray) -> np.ndarray:
        assert self.contrast_ is not None  # fitted
        return signed_difference(grey, self.background_model.background_, self.contrast_)

    def _threshold_mask(self, grey: np.ndarray) -> np.ndarray:
        """Background mode: 255 where the (downsampled, region) grey image differs from the background by more
        than the threshold in the animals' direction, inside the arena and the region of interest."""
        import cv2

        assert self.threshold_ is not None  # fitted
        _, mask = cv2.threshold(self._difference(grey), self.threshold_, 255, cv2.THRESH_BINARY)
        return cv2.bitwise_and(mask, self._arena_mask[self._roi])

    def _opened_mask(self, grey: np.ndarray) -> np.ndarray:
        """Background mode: the threshold mask less what is thinner than `open_thickness_fraction` of the
        animals' thickness, the opening made on the fine mask (`_measure_thickness`) and brought back to the
        working resolution, inside the arena and the region of interest."""
        import cv2

        if not (self.thickness_px_ and self.open_thickness_fraction > 0):
            return self._threshold_mask(grey)
        fine = open_by_width(self._fine_mask(grey), self.open_thickness_fraction * self.thickness_px_
                             * self.fine_factor_)
        if self.fine_factor_ > 1.0:
            fine = cv2.resize(fine, (grey.shape[1], grey.shape[0]), interpolation=cv2.INTER_AREA)
            fine = cv2.threshold(fine, 127, 255, cv2.THRESH_BINARY)[1]
        return cv2.bitwise_and(fine, self._arena_mask[self._roi])

    def background_image(self) -> np.ndarray:
        """The background model now, as a full-resolution grey image (0 outside the region worked on), e.g. to
        be written as a `background_file`."""
        import cv2

        if self.background_model is None or not self.background_model.ready:
            raise ValueError("no background yet: fit the detector first")
        rows, cols = self._roi
        f = self.downsample
        image = np.zeros((self.geometry.height_px, self.geometry.width_px), np.uint8)
        region = self.background_model.background_
        if f > 1:
            region = cv2.resize(region, (region.shape[1] * f, region.shape[0] * f), interpolation=cv2.INTER_LINEAR)
        image[rows.start * f:rows.stop * f, cols.start * f:cols.stop * f] = region
        return image

    def _small_grey(self, image: np.ndarray) -> np.ndarray:
        image = np.asarray(image)
        if image.shape[:2] != (self.geometry.height_px, self.geometry.width_px):
            raise ValueError(f"image of shape {image.shape}, expected ({self.geometry.height_px}, "
                             f"{self.geometry.width_px}) as calibrated")
        return as_grey(self._shrink(image, self._roi))

    # --- detection -----------------------------------------------------------------------------------------

    def robot_footprint(self, robot_poses: np.ndarray) -> np.ndarray:
        """Downsampled mask (255 = robot) of the robots' bodies from the floor to their top."""
        import cv2

        mask = np.zeros(self._map_x.shape, np.uint8)
        angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ring = np.column_stack([np.cos(angles), np.sin(angles)]) * self.robot_mask_radius_m
        for x, y, _ in np.asarray(robot_poses, dtype=float).reshape(-1, 3):
            if not (np.isfinite(x) and np.isfinite(y)):
                continue
            points = np.vstack([np.column_stack([ring + (x, y), np.full(24, z)]) for z in (0.0, self.robot_height_m)])
            pixels = self._small_geometry.project(points)
            hull = cv2.convexHull(np.round(pixels).astype(np.int32))
            cv2.fillConvexPoly(mask, hull, 255)
        return mask

    def detect(self, image: np.ndarray, robot_poses: np.ndarray | None = None,
               time_s: float | None = None) -> ForegroundResult:
        """`image`: BGR uint8 (H, W, 3) at the calibrated size; `robot_poses`: (M, 3) to mask out; `time_s`: the
        frame's time, needed by the running background (its update follows the time between frames)."""
        import cv2

        if image.shape[:2] != (self.geometry.height_px, self.geometry.width_px) or image.ndim != 3:
            raise ValueError(f"image of shape {image.shape}, expected ({self.geometry.height_px}, "
                             f"{self.geometry.width_px}, 3) as calibrated")
        if not self.fitted:
            raise ValueError(f"the background detector is not fitted yet: call fit(frames) (or partial_fit on "
                             f"{self.frames_to_fit} frames) first")
        small = self._shrink(image, self._roi)
        robots = None
        if robot_poses is not None and len(robot_poses):
            robots = self.robot_footprint(robot_poses)[self._roi]
        if self.mode == "background":
            grey = as_grey(small)
            mask = self._opened_mask(grey)
            if robots is not None:
                mask = cv2.bitwise_and(mask, cv2.bitwise_not(robots))
        else:
            mask = cv2.bitwise_and(self._colour_mask(small), self._arena_mask[self._roi])
            if robots is not None:
                mask = cv2.bitwise_and(mask, cv2.bitwise_not(robots))
            # Single pixels are noise, not chicks (background mode opens by the animals' thickness instead).
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._kernel)
        contours = self._contours(mask)
        if self.mode == "background":
            self._update_background(grey, mask, robots, time_s)
        return self._result(mask, contours)

    def _colour_mask(self, small: np.ndarray) -> np.ndarray:
        import cv2

        blue, green, red = cv2.split(small)
        high = cv2.max(cv2.max(blue, green), red)
        colourful = cv2.subtract(high, cv2.min(cv2.min(blue, green), red))
        yellow = cv2.subtract(cv2.addWeighted(red, 0.5, green, 0.5, 0.0), blue)
        _, bright = cv2.threshold(high, self.min_brightness, 255, cv2.THRESH_BINARY)
        _, pale = cv2.threshold(colourful, self.max_colourfulness, 255, cv2.THRESH_BINARY_INV)
        _, yellowish = cv2.threshold(yellow, self.min_yellowness, 255, cv2.THRESH_BINARY)
        return cv2.bitwise_and(cv2.bitwise_and(bright, pale), yellowish)

    def _update_background(self, grey: np.ndarray, mask: np.ndarray, robots: np.ndarray | None,
                           time_s: float | None) -> None:
        """The running model learns from this frame where no animal (nor robot) is, a margin around them too."""
        import cv2

        if self.background_source != "running":
            return
        exclude = mask if robots is None else cv2.bitwise_or(mask, robots)
        if time_s is None:
            raise ValueError("the running background needs each frame's time: detect(image, time_s=...)")
        dt_s = 0.0 if self._last_time_s is None else max(0.0, time_s - self._last_time_s)
        self._last_time_s = time_s
        self.background_model.update(grey, cv2.dilate(exclude, self._margin_kernel), dt_s)

    def _contours(self, mask: np.ndarray) -> list[tuple[np.ndarray, dict]]:
        """The outer contours of the blobs large enough to keep, with their moments. In background mode the
        smaller ones are erased from `mask` too (specks and texture are not animal weight for the tracker); in
        colour mode their pixels stay (the simulator's chicks were measured so)."""
        import cv2

        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        scale, smallest = self.downsample ** 2, self.effective_min_blob_pixels
        moments = [cv2.moments(contour) for contour in contours]
        kept = [(c, m) for c, m in zip(contours, moments) if m["m00"] > 0 and m["m00"] * scale >= smallest]
        if self.mode == "background" and len(kept) < len(contours):
            small = [c for c, m in zip(contours, moments) if not (m["m00"] > 0 and m["m00"] * scale >= smallest)]
            cv2.drawContours(mask, small, -1, 0, thickness=cv2.FILLED)
        return kept

    def _result(self, mask: np.ndarray, contours: list[tuple[np.ndarray, dict]]) -> ForegroundResult:
        import cv2

        roi_rows, roi_cols = self._roi
        points = cv2.findNonZero(mask)
        points = np.empty((0, 2), np.int64) if points is None else points.reshape(-1, 2)
        cols, rows = points[:, 0] + roi_cols.start, points[:, 1] + roi_rows.start
        scale = float(self.downsample ** 2)
        xs, ys = self._map_x[rows, cols], self._map_y[rows, cols]
        # Bins: integer cell of each pixel, accumulated (no loop per pixel).
        cell_x = np.clip((xs / self.bin_size_m).astype(np.int64), 0, self._bins_per_side - 1)
        cell_y = np.clip((ys / self.bin_size_m).astype(np.int64), 0, self._bins_per_side - 1)
        cells, counts = np.unique(cell_x * self._bins_per_side + cell_y, return_counts=True)
        bin_x = ((cells // self._bins_per_side) + 0.5) * self.bin_size_m
        bin_y = ((cells % self._bins_per_side) + 0.5) * self.bin_size_m
        blobs = self._blobs(contours, (roi_cols.start, roi_rows.start))
        full_mask = np.zeros(self._map_x.shape, np.uint8)
        full_mask[self._roi] = mask
        return ForegroundResult(x_m=bin_x.astype(np.float32), y_m=bin_y.astype(np.float32),
                                weight=(counts * scale).astype(np.float32), pixel_count=int(len(rows) * scale),
                                blobs=blobs, mask=full_mask)

    def _blobs(self, contours: list[tuple[np.ndarray, dict]], offset: tuple[int, int]) -> list[Blob]:
        """Connected regions from their outer contours: image moments give the centroid, area and shape, mapped
        to the floor through the local scale of the calibration at the centroid."""
        import cv2

        if not contours:
            return []
        f = self.downsample
        centres = np.array([[m["m10"] / m["m00"] + offset[0], m["m01"] / m["m00"] + offset[1]] for _, m in contours])
        floor = self._small_geometry.back_project(centres, self.feature_height_m)  # all blobs in one call
        blobs = []
        for (contour, m), (u, v), (x_m, y_m) in zip(contours, centres, floor):  # a few dozen blobs at most
            pixels = m["m00"]
            row, col = min(int(round(v)), self._map_x.shape[0] - 1), min(int(round(u)), self._map_x.shape[1] - 1)
            # Local linear map pixel -> floor (image down is arena -y for a camera looking down).
            step = np.sqrt(self._pixel_area_m2[row, col])
            cov_uu, cov_uv, cov_vv = m["mu20"] / pixels, m["mu11"] / pixels, m["mu02"] / pixels
            covariance = np.array([cov_uu, -cov_uv, cov_vv]) * step ** 2
            perimeter = cv2.arcLength(contour, True)
            blobs.append(Blob(
                x_m=float(x_m), y_m=float(y_m), u_px=float((u + 0.5) * f - 0.5), v_px=float((v + 0.5) * f - 0.5),
                area_m2=float(pixels * step ** 2), pixel_count=int(round(pixels * f * f)),
                covariance_m2=covariance,
                orientation_rad=float(0.5 * np.arctan2(2 * covariance[1], covariance[0] - covariance[2])),
                compactness=float(min(1.0, 4 * np.pi * pixels / max(perimeter, 1.0) ** 2))))
        return blobs


def typical_blob_pixels(masks: Sequence[np.ndarray], mass_quantile: float = 0.25) -> float | None:
    """The size (pixels) of the blob at `mass_quantile` of the foreground pixels of `masks`, blobs sorted by size:
    the blobs of most pixels are animals (specks hold few pixels, however many they are), and the lower quarter
    is a lone animal where some touch. None when the masks hold no foreground."""
    import cv2

    areas = np.concatenate([cv2.connectedComponentsWithStats(mask, connectivity=8)[2][1:, cv2.CC_STAT_AREA]
                            for mask in masks] or [np.zeros(0)]).astype(float)
    if not areas.size:
        return None
    areas.sort()
    held = np.cumsum(areas)
    return float(areas[np.searchsorted(held, mass_quantile * held[-1])])


def _inside_distance(mask: np.ndarray) -> np.ndarray:
    """(H, W) float32: each foreground pixel's centre's distance to the edge of the foreground (px), 0 outside."""
    import cv2

    distance = cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.where(mask > 0, distance - 0.5, 0.0).astype(np.float32)


def foreground_thickness(masks: Sequence[np.ndarray]) -> float | None:
    """The foreground's thickness (px): 4 times its pixels' mean distance to its edge (a strip w wide: w). None
    when the masks hold no foreground."""
    inside = [_inside_distance(mask)[mask > 0] for mask in masks]
    values = np.concatenate(inside) if inside else np.zeros(0)
    return 4.0 * float(values.mean()) if values.size else None


def open_by_width(mask: np.ndarray, width_px: float) -> np.ndarray:
    """`mask` opened by a disc `width_px` across (any real width): the pixels within half of it of a pixel at
    least half of it inside the foreground; what is thinner is cut off."""
    import cv2

    half = 0.5 * width_px
    core = (_inside_distance(mask) >= half).astype(np.uint8)
    if not core.any():
        return np.zeros_like(mask)
    to_core = cv2.distanceTransform(1 - core, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.where((to_core <= half + 0.5) & (mask > 0), 255, 0).astype(np.uint8)


def check_rectangle(roi_px: Sequence[float], width_px: int, height_px: int) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) of a region of interest inside a width x height image, or ValueError saying why not."""
    values = [float(v) for v in roi_px]
    if len(values) != 4:
        raise ValueError(f"roi_px needs 4 values [x0, y0, x1, y1] (full-resolution pixels), got {list(roi_px)}")
    x0, y0, x1, y1 = values
    if not (0 <= x0 < x1 <= width_px and 0 <= y0 < y1 <= height_px):
        raise ValueError(f"roi_px {[x0, y0, x1, y1]} is not a rectangle inside the {width_px}x{height_px} image: "
                         f"give 0 <= x0 < x1 <= {width_px} and 0 <= y0 < y1 <= {height_px} (pixels)")
    return x0, y0, x1, y1


def check_polygon(corners_px, width_px: float, height_px: float) -> np.ndarray:
    """(K, 2) corners of a polygonal region of interest inside the image, or ValueError saying why not."""
    corners = np.asarray(corners_px, dtype=float)
    if corners.ndim == 1 and corners.size % 2 == 0:
        corners = corners.reshape(-1, 2)
    if corners.ndim != 2 or corners.shape[1] != 2 or len(corners) < 3 or not np.all(np.isfinite(corners)):
        raise ValueError(f"roi_polygon_px needs at least 3 corners x, y (full-resolution pixels), got "
                         f"{np.asarray(corners_px).tolist()}")
    if np.any(corners < 0) or np.any(corners[:, 0] > width_px) or np.any(corners[:, 1] > height_px):
        raise ValueError(f"roi_polygon_px has corners outside the {width_px}x{height_px} image: "
                         f"{corners.tolist()}")
    return corners


# The detector's settings, with the detector node's parameter names (the node declares these from this table).
FOREGROUND_PARAMETERS = [
    ParamSpec("foreground_mode", "colour", "colour: white-yellow chicks on a dark floor; background: whatever "
              "differs from the background model", choices=MODES),
    ParamSpec("arena_size_m", 3.0, "side of the square arena floor, in the calibration's unit (on a pixel "
              "camera: pixels, at least the image's larger side)", range=(0.001, 1e7)),
    ParamSpec("chick_height_m", 0.04, "height of an animal's back, where its pixels are back-projected",
              range=(0.0, 0.3)),
    ParamSpec("downsample", 2, "foreground image downsampling factor", range=(1, 8)),
    ParamSpec("bin_size_m", 0.01, "side of the square bins of foreground points, in the calibration's unit "
              "(metres; pixels on a pixel camera, poulbot.vision.footage)", range=(0.0001, 1000.0)),
    ParamSpec("min_brightness", 100, "colour mode: least max(R, G, B)", range=(0, 255)),
    ParamSpec("min_yellowness", 30, "colour mode: least (R + G) / 2 - B", range=(0, 255)),
    ParamSpec("max_colourfulness", 150, "colour mode: most max-min of RGB (markers and LEDs score above)",
              range=(0, 255)),
    ParamSpec("robot_mask_radius_m", 0.086, "radius of the robot footprint masked out of the foreground",
              range=(0.0, 0.5)),
    ParamSpec("contrast", "auto", "background mode: animals darker (dark) or lighter (bright) than the "
              "background, either way (either), or decided from the first frames (auto)", choices=CONTRASTS),
    ParamSpec("background_source", "median", "background mode: median of the first background_frames frames, "
              "an image file (background_file), or running (a median, then updated slowly where no animal is)",
              choices=BACKGROUND_SOURCES),
    ParamSpec("background_file", "", "background_source file: image of the empty scene, the camera's size"),
    ParamSpec("background_frames", 50, "median and running sources: frames of the median (the node collects "
              "them before it publishes)", range=(1, 1000)),
    ParamSpec("background_time_s", 120.0, "running source: time constant of the background's update, seconds",
              range=(0.1, 86400.0)),
    ParamSpec("threshold", 0, "background mode: least grey-level difference of an animal pixel, 1..255; 0 = "
              "chosen from the first frames (Otsu)", range=(0, 255)),
    ParamSpec("roi_px", [0, 0, 0, 0], "region of interest [x0, y0, x1, y1], full-resolution pixels, x1 and y1 "
              "excluded; all zeros = the whole image", constraints="4 values, 0 <= x0 < x1 <= width, "
              "0 <= y0 < y1 <= height"),
    ParamSpec("roi_polygon_px", [0.0] * 6, "polygonal region of interest x, y, x, y, ... (at least 3 corners), "
              "full-resolution pixels; all zeros = none"),
    ParamSpec("min_blob_fraction", 0.25, "smallest blob, as a fraction of one animal's pixels once known "
              "(animal_pixels; before, min_blob_pixels)", range=(0.0, 1.0)),
    ParamSpec("min_blob_pixels", 16, "smallest blob, full-resolution pixels, until one animal's size is known "
              "(animal_pixels; then min_blob_fraction of it)", range=(0, 10_000_000)),
    ParamSpec("open_thickness_fraction", 0.8, "background mode: foreground parts thinner than this fraction of "
              "the animals' thickness are cut off (specks, threads between neighbours); 0 = none", range=(0.0, 2.0)),
    ParamSpec("animal_thickness_px", 0.0, "background mode: the animals' thickness, full-resolution pixels (4x "
              "the mean distance of their pixels to their edge); 0 = measured on the first frames",
              range=(0.0, 1e6)),
    ParamSpec("animal_pixels", 0.0, "one animal's foreground weight, full-resolution pixels, from the tracker's "
              "animal model; 0 = not known yet", range=(0.0, 1e9)),
]
FOREGROUND_SETTING_NAMES = tuple(spec.name for spec in FOREGROUND_PARAMETERS)
_SPECS = {spec.name: spec for spec in FOREGROUND_PARAMETERS}


def _given(values: Sequence[float]) -> bool:
    """A list setting where empty or all zeros means 'none'."""
    return len(values) > 0 and any(float(v) != 0.0 for v in values)


def _value_problem(spec: ParamSpec, value: Any) -> str | None:
    """Why `value` does not suit `spec` (its type, choices and range), or None. Numbers of numpy or rclpy's
    arrays are taken as the plain Python values they stand for."""
    kind = type(spec.default)
    if kind is list:
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__") or not all(
                isinstance(v, numbers.Real) and not isinstance(v, bool) for v in value):
            return f"setting '{spec.name}' must be a list of numbers (e.g. {spec.default}), got {value!r}"
        return None
    if kind is bool:
        ok = isinstance(value, (bool, np.bool_))
    elif kind is int:
        ok = isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))
    elif kind is float:
        ok = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    else:
        ok = isinstance(value, kind)
    if not ok:
        return f"setting '{spec.name}' must be a {kind.__name__} (e.g. {spec.default!r}), got {value!r}"
    if spec.choices is not None and value not in spec.choices:
        return f"setting '{spec.name}' = {value!r} is not one of {', '.join(spec.choices)}"
    if spec.range is not None and not spec.range[0] <= value <= spec.range[1]:
        return f"setting '{spec.name}' = {value!r} is outside {spec.range[0]}..{spec.range[1]}"
    return None


def settings_problem(settings: Mapping[str, Any], width_px: int | None = None,
                     height_px: int | None = None) -> str | None:
    """Why `settings` (foreground setting names, FOREGROUND_PARAMETERS) cannot build a detector for frames of
    width x height (if given), or None. Checks names, types, choices, ranges, the region of interest and the
    background file."""
    for name, value in settings.items():
        spec = _SPECS.get(name)
        if spec is None:
            return (f"unknown foreground setting '{name}'{did_you_mean(name, _SPECS)}; the settings: "
                    f"{', '.join(FOREGROUND_SETTING_NAMES)}")
        problem = _value_problem(spec, value)
        if problem:
            return problem
    values = {**{spec.name: spec.default for spec in FOREGROUND_PARAMETERS}, **settings}
    try:
        if _given(values["roi_px"]) and width_px is not None and height_px is not None:
            check_rectangle(values["roi_px"], width_px, height_px)
        elif _given(values["roi_px"]) and len(values["roi_px"]) != 4:
            return f"roi_px needs 4 values [x0, y0, x1, y1], got {list(values['roi_px'])}"
        if _given(values["roi_polygon_px"]):
            check_polygon(values["roi_polygon_px"], width_px or np.inf, height_px or np.inf)
        if values["foreground_mode"] == "background" and values["background_source"] == "file":
            read_background_file(values["background_file"], width_px, height_px)
    except ValueError as error:
        return str(error)
    return None


def read_background_file(path: str, width_px: int | None = None, height_px: int | None = None) -> np.ndarray:
    """The image of the empty scene (grey or BGR, 8-bit), checked against the frames' size if given."""
    import cv2

    if not path:
        raise ValueError("background_source 'file' needs background_file: an image of the empty scene")
    if not Path(path).is_file():
        raise ValueError(f"background_file {path!r} does not exist")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError(f"background_file {path!r} is not an image OpenCV can read")
    if width_px is not None and image.shape[:2] != (height_px, width_px):
        raise ValueError(f"background_file {path!r} is {image.shape[1]}x{image.shape[0]} px, the camera's frames "
                         f"are {width_px}x{height_px}")
    return image


def foreground_from_settings(settings: Mapping[str, Any], geometry: CameraGeometry,
                             arena: Arena | None = None) -> ForegroundDetector:
    """A detector from a plain dict of foreground settings (FOREGROUND_PARAMETERS' names, the detector node's
    parameters; the missing ones take their defaults), for frames seen through `geometry` on `arena` (if not
    given: a square of side `arena_size_m`). ValueError names a bad setting. Call `fit(frames)` (or `partial_fit`)
    when `fitted` is False."""
    problem = settings_problem(settings, geometry.width_px, geometry.height_px)
    if problem:
        raise ValueError(problem)
    v = {**{spec.name: spec.default for spec in FOREGROUND_PARAMETERS}, **settings}
    background = None
    if v["foreground_mode"] == "background" and v["background_source"] == "file":
        background = read_background_file(v["background_file"], geometry.width_px, geometry.height_px)
    detector = ForegroundDetector(
        geometry, arena=arena if arena is not None else Arena(size_m=float(v["arena_size_m"])),
        feature_height_m=float(v["chick_height_m"]),
        downsample=int(v["downsample"]), mode=v["foreground_mode"], min_brightness=int(v["min_brightness"]),
        min_yellowness=int(v["min_yellowness"]), max_colourfulness=int(v["max_colourfulness"]),
        background=background, min_difference=int(v["threshold"]) or None, bin_size_m=float(v["bin_size_m"]),
        robot_mask_radius_m=float(v["robot_mask_radius_m"]), min_blob_pixels=float(v["min_blob_pixels"]),
        contrast=v["contrast"], background_source=v["background_source"],
        background_frames=int(v["background_frames"]), background_time_s=float(v["background_time_s"]),
        roi_px=[float(x) for x in v["roi_px"]] if _given(v["roi_px"]) else None,
        roi_polygon_px=np.asarray(v["roi_polygon_px"], float).reshape(-1, 2) if _given(v["roi_polygon_px"]) else None,
        min_blob_fraction=float(v["min_blob_fraction"]), background_file=str(v["background_file"]),
        open_thickness_fraction=float(v["open_thickness_fraction"]),
        animal_thickness_px=float(v["animal_thickness_px"]))
    if v["animal_pixels"] > 0:
        detector.set_animal_pixels(float(v["animal_pixels"]))
    return detector


def settings_of(detector: ForegroundDetector) -> dict[str, Any]:
    """The settings that rebuild `detector` with `foreground_from_settings`, the automatic contrast and
    threshold resolved once fitted (a later run then skips those choices and makes the same ones)."""
    polygon = [] if detector.roi_polygon_px is None else np.asarray(detector.roi_polygon_px, float).ravel().tolist()
    return {
        "foreground_mode": detector.mode, "arena_size_m": float(detector.arena.size_m),
        "chick_height_m": float(detector.feature_height_m),
        "downsample": int(detector.downsample), "bin_size_m": float(detector.bin_size_m),
        "min_brightness": int(detector.min_brightness), "min_yellowness": int(detector.min_yellowness),
        "max_colourfulness": int(detector.max_colourfulness),
        "robot_mask_radius_m": float(detector.robot_mask_radius_m),
        "contrast": detector.contrast_ or detector.contrast, "background_source": detector.background_source,
        "background_file": detector.background_file, "background_frames": int(detector.background_frames),
        "background_time_s": float(detector.background_time_s), "threshold": int(detector.threshold_ or 0),
        "roi_px": [int(round(x)) for x in detector.roi_px] if detector.roi_px is not None else [0, 0, 0, 0],
        "roi_polygon_px": [float(x) for x in polygon] or [0.0] * 6,
        "min_blob_fraction": float(detector.min_blob_fraction), "min_blob_pixels": int(round(detector.min_blob_pixels)),
        "open_thickness_fraction": float(detector.open_thickness_fraction),
        "animal_thickness_px": float((detector.thickness_px_ or 0.0) * detector.downsample),
        "animal_pixels": float(detector.animal_pixels_ or 0.0),
    }


def fit_background(frames, downsample: int = 1) -> np.ndarray:
    """The background of a scene with moving animals: the per-pixel median of frames (BGR or grey)."""
    import cv2

    stack = [f if f.ndim == 2 else cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames]
    if not stack:
        raise ValueError("fit_background needs at least one frame")
    return np.median(np.stack(stack), axis=0).astype(np.uint8)
