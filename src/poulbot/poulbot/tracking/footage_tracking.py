"""Tracking recorded footage (a video file or a folder of frames) with the live graph's detector and tracker,
offline: frames -> foreground -> tracker -> tracks per frame, with every setting resolved and recorded.

The run, in order:
1. the camera: a calibration (camera_info YAML with arena_to_camera) gives positions in metres; without one,
   a pixel camera (`poulbot.vision.footage.pixel_camera`) and the tracker works in pixels;
2. the background: the per-pixel median of `background_frames` frames spread over the whole clip (animals that
   move are left out), or a given image; the median is saved as an image and the settings name it, so that the
   run (and the live detector) use that very image again;
3. the contrast (animals darker or brighter than the background, `auto`: decided from the same frames) and
   the threshold (0: Otsu's on the same frames), by the foreground detector (`poulbot.vision.foreground`);
4. one animal's weight, from the blobs of the same frames (`estimate_animal`, by the tracker's AnimalModel): the
   detector then leaves out the blobs below `min_blob_fraction` of it (`animal_pixels`); with `animals` given,
   a clear error when far fewer animals were ever seen (the tracker learns its own animal model as it tracks);
5. every frame through the detector and the tracker, in order; per frame the tracks that are not lost, and a
   last row for each track the frame it is lost.

`FootageTracking(footage, settings, ...)` is configured in its constructor; `prepare()` resolves the automatic
settings (steps 1-4) and `run()` tracks (step 5). Settings use the live nodes' parameter names.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from poulbot.tracking.settings_file import Settings, check_keys
from poulbot.tracking.tracker import COASTING, CONFIRMED, LOST, TENTATIVE, TrackerConfig
from poulbot.vision.camera_geometry import CameraGeometry
from poulbot.vision.footage import PIXEL_CAMERA_NAME, Footage, pixel_camera
from poulbot.vision.foreground import FOREGROUND_PARAMETERS, foreground_from_settings, settings_of

STATUS_NAMES = {TENTATIVE: "tentative", CONFIRMED: "confirmed", COASTING: "coasting", LOST: "lost"}

# The detector node's foreground parameters, at their footage defaults: the background mode, no robots in view,
# the animals' backs on the floor, full resolution; bin_size_m 0 is resolved to one pixel's side on the floor.
FOOTAGE_DETECTOR = {"foreground_mode": "background", "chick_height_m": 0.0, "downsample": 1, "bin_size_m": 0.0,
                    "robot_mask_radius_m": 0.0}
DETECTOR_DEFAULTS: dict[str, Any] = {"calibration_file": "",
                                     **{spec.name: spec.default for spec in FOREGROUND_PARAMETERS},
                                     **FOOTAGE_DETECTOR}
# The tracker node's parameters beside TrackerConfig's fields: its particle filters' (their size-dependent noise
# is TrackerConfig's, in body lengths).
FILTER_DEFAULTS: dict[str, Any] = {"particles": 200, "alpha_per_s": 0.05, "seed": 0}


class FootageTrackingError(ValueError):
    """Footage and settings that cannot be tracked together; the message says what was seen and what to do."""


def tracker_defaults() -> dict[str, Any]:
    """The tracker node's parameters: TrackerConfig's fields (new ones flow in by themselves; the camera's
    position comes from `calibration_file` in the node, and footage has no robots to cast shadows) and the
    particle filters'."""
    values = {key: (list(value) if isinstance(value, tuple) else value)
              for key, value in dataclasses.asdict(TrackerConfig()).items() if key != "camera_position_m"}
    return {**values, **FILTER_DEFAULTS, "calibration_file": ""}


@dataclass
class TrackPoint:
    track_id: int
    status: str  # tentative, confirmed, coasting, lost
    x_px: float
    y_px: float
    x_m: float | None  # None without a calibration
    y_m: float | None


@dataclass
class TrackedFrame:
    frame: int
    time_s: float
    tracks: list[TrackPoint]


@dataclass
class AnimalEstimate:
    """One animal as the frames sampled over the clip show it (the tracker's AnimalModel, with the number of
    animals not assumed): its foreground weight (full-resolution pixels) and body length (the camera's unit)."""
    weight_px: float
    length: float | None
    most_blobs: int  # the most blobs of at least half an animal in one of the frames looked at
    most_animals: int  # the most animals in one of them, each blob counting as the animals its weight holds
    frames: int  # frames looked at


@dataclass
class FootageRun:
    frames: list[TrackedFrame]  # every frame's tracks (empty when not kept: see `FootageTracking.run`)
    frame_count: int  # frames tracked
    track_ids: set[int]  # the tracks ever confirmed
    settings: Settings
    animal: AnimalEstimate | None
    calibrated: bool
    frame_rate_hz: float
    # One animal as the tracker learnt it by the end (weight in pixels, body length in the camera's unit), when
    # it exposes its animal model; it is learnt again from the footage on every run.
    learnt_weight_px: float | None = None
    learnt_length: float | None = None


def parse_roi(text: str, width_px: int, height_px: int) -> list[int]:
    """'x0,y0,x1,y1' (pixels, x1 and y1 excluded) inside a width x height image."""
    try:
        roi = [int(v) for v in text.split(",")]
    except ValueError:
        roi = []
    if len(roi) != 4:
        raise FootageTrackingError(f"--roi {text!r}: give four whole numbers of pixels x0,y0,x1,y1 (the region's "
                                   f"top-left corner, then its bottom-right one, excluded)")
    x0, y0, x1, y1 = roi
    if not (0 <= x0 < x1 <= width_px and 0 <= y0 < y1 <= height_px):
        raise FootageTrackingError(f"--roi {text}: the region of interest must be x0,y0,x1,y1 with 0 <= x0 < x1 <= "
                                   f"{width_px} and 0 <= y0 < y1 <= {height_px} (the image is {width_px}x{height_px} "
                                   f"px)")
    return roi


def read_camera(path: str | Path, footage: Footage) -> tuple[CameraGeometry, bool]:
    """(geometry, calibrated) from a calibration file for this footage's image size."""
    from poulbot.vision.camera_info_yaml import CalibrationFileError, read_calibration

    geometry, document = read_calibration(path)
    if geometry is None:
        raise CalibrationFileError(f"{path}: no arena_to_camera pose: calibrate the camera over the floor first "
                                   f"(`poulbot calibrate`), or track in pixels without --calibration")
    if (geometry.width_px, geometry.height_px) != (footage.width_px, footage.height_px):
        raise CalibrationFileError(f"{path}: calibrated for {geometry.width_px}x{geometry.height_px} px images, the "
                                   f"footage is {footage.width_px}x{footage.height_px} px: give this camera's "
                                   f"calibration at this resolution")
    return geometry, document.get("camera_name") != PIXEL_CAMERA_NAME


def grey(image: np.ndarray) -> np.ndarray:
    import cv2

    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


def estimate_animal(frames: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]]) -> AnimalEstimate | None:
    """One animal from a few frames' (time, points, weights, blob rows), by the tracker's own AnimalModel with
    the number of animals unknown (so that a wrong number given can be told), remembering every frame given;
    None when no frame has a blob."""
    from poulbot.tracking.animal_model import AnimalModel

    if not any(len(blobs) for _, _, _, blobs in frames):
        return None
    span_s = max(t for t, _, _, _ in frames) - min(t for t, _, _, _ in frames)
    model = AnimalModel(animals=0, memory_s=span_s + 1.0)
    for time_s, points, weights, blobs in frames:
        model.update(time_s, points, weights, blobs)
    if model.weight_ is None:
        return None
    counts = [model.animals_in(blobs[:, 2]) for _, _, _, blobs in frames]
    most_blobs = max(int(np.count_nonzero(c >= 0.5)) for c in counts)
    most_animals = max(int(np.sum(np.maximum(1, np.round(c[c >= model.noise_fraction])))) for c in counts)
    return AnimalEstimate(model.weight_, model.length_, most_blobs, most_animals, len(frames))


def make_tracker(tracker: dict[str, Any]):
    """A ChickTracker from the tracker node's parameters (adapter: the node builds it the same way)."""
    from poulbot.tracking.particle_filter import ParticleFilterBank
    from poulbot.tracking.tracker import ChickTracker

    fields = {f.name for f in dataclasses.fields(TrackerConfig)}
    values: dict[str, Any] = {key: (tuple(value) if isinstance(value, list) else value)
                              for key, value in tracker.items() if key in fields}
    config = TrackerConfig(**values)
    filters = ParticleFilterBank(n_particles=tracker["particles"], alpha_per_s=tracker["alpha_per_s"],
                                 seed=tracker["seed"])
    return ChickTracker(config, filters=filters)


def observation_arrays(result) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points, weights, blob rows (x, y, pixel count, major-axis sigma, angle)) of a ForegroundResult, as the
    tracker node converts the detector's message."""
    rows = []
    for b in result.blobs:
        xx, xy, yy = b.covariance_m2
        major = np.sqrt(max(0.5 * (xx + yy) + np.sqrt(max(0.25 * (xx - yy) ** 2 + xy * xy, 0.0)), 0.0))
        rows.append((b.x_m, b.y_m, float(b.pixel_count), major, b.orientation_rad))
    points = np.column_stack([result.x_m, result.y_m]).astype(float)
    return points, np.asarray(result.weight, dtype=float), np.array(rows, dtype=float).reshape(-1, 5)


@dataclass
class FootageTracking:
    """Track `footage` with `settings` (the nodes' parameters; missing ones at their footage defaults,
    automatic ones resolved by `prepare`). `output_dir` receives the computed background image and, without a
    calibration, the pixel camera's calibration file, both named in the resolved settings."""
    footage: Footage
    settings: Settings = field(default_factory=lambda: Settings({}, {}))
    output_dir: Path = Path(".")
    animals: int | None = None  # the number of animals in view, if known

    def __post_init__(self) -> None:
        self.output_dir = Path(self.output_dir)
        check_keys(self.settings.detector, DETECTOR_DEFAULTS, "detector", "settings")
        check_keys(self.settings.tracker, tracker_defaults(), "tracker", "settings")
        self.detector_settings = {**DETECTOR_DEFAULTS, **self.settings.detector}
        self.tracker_settings = {**tracker_defaults(), **self.settings.tracker}
        if self.animals is not None and "animals" in self.tracker_settings:
            self.tracker_settings["animals"] = int(self.animals)
        if self.animals is None and self.tracker_settings.get("animals"):
            self.animals = int(self.tracker_settings["animals"])
        self.geometry: CameraGeometry | None = None  # resolved by prepare()
        self.calibrated = False
        self.animal: AnimalEstimate | None = None

    # -- step 1 to 4 -----------------------------------------------------------------------------------------
    def prepare(self) -> Settings:
        """Resolve the camera, background, contrast, threshold and the animal's size; the resolved settings."""
        d = self.detector_settings
        if d["foreground_mode"] != "background":
            raise FootageTrackingError(f"detector: foreground_mode {d['foreground_mode']!r}: footage is tracked "
                                       f"against its background: set it to 'background'")
        geometry = self._resolve_camera()
        sample = self._sample_frames()
        if d["background_source"] == "median":
            self._save_median(sample)
        settings = {key: value for key, value in d.items() if key != "calibration_file"}
        try:
            self.foreground = foreground_from_settings(settings, geometry, self._arena())
        except ValueError as error:
            raise FootageTrackingError(f"detector: {error}") from None
        if not self.foreground.fitted:
            self.foreground.fit(list(sample))
        self.detector_settings = {"calibration_file": d["calibration_file"], **settings_of(self.foreground)}
        self._learn_animal(sample)
        return Settings(dict(self.detector_settings), dict(self.tracker_settings))

    def _resolve_camera(self) -> CameraGeometry:
        d = self.detector_settings
        if d["calibration_file"]:
            geometry, self.calibrated = read_camera(d["calibration_file"], self.footage)
        else:
            from poulbot.vision.camera_info_yaml import write_calibration

            geometry, self.calibrated = pixel_camera(self.footage.width_px, self.footage.height_px), False
            path = write_calibration(self.output_dir / "pixel_camera.yaml", geometry, PIXEL_CAMERA_NAME)
            d["calibration_file"] = str(path.resolve())
        if not self.calibrated and "arena_size_m" in d and "arena_size_m" not in self.settings.detector:
            d["arena_size_m"] = float(max(self.footage.width_px, self.footage.height_px))  # the whole image
        if d["bin_size_m"] == 0:
            centre = np.array([[self.footage.width_px / 2, self.footage.height_px / 2]])
            ends = geometry.back_project(np.vstack([centre, centre + (d["downsample"], 0)]), d["chick_height_m"])
            d["bin_size_m"] = float(np.linalg.norm(ends[1] - ends[0]))
        self.geometry = geometry
        return geometry

    def _arena(self):
        """The arena floor: `arena_size_m` when the detector has that setting (resolved by `_resolve_camera`),
        else the calibrated arena, or a square holding the whole image on a pixel camera."""
        from poulbot.arena import Arena

        if "arena_size_m" in self.detector_settings:
            return Arena(size_m=float(self.detector_settings["arena_size_m"]))
        return Arena() if self.calibrated else Arena(size_m=float(max(self.footage.width_px, self.footage.height_px)))

    def _sample_frames(self) -> np.ndarray:
        """(K, H, W) grey frames spread evenly over the clip (K = background_frames)."""
        count = max(1, int(self.detector_settings["background_frames"]))
        step = max(1, self.footage.frame_count // count)
        frames = [grey(image) for _, _, image in self.footage.frames(step)][:count]
        return np.stack(frames)

    def _save_median(self, sample: np.ndarray) -> None:
        """The median of the sampled frames as the background image, saved: the settings name that image, so that
        a run from them (and the live detector) use the very same background."""
        import cv2

        background = np.median(sample, axis=0).astype(np.uint8)
        path = self.output_dir / "background.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(path), background):
            raise OSError(f"cannot write {path}")
        self.detector_settings.update(background_source="file", background_file=str(path.resolve()))

    def _learn_animal(self, sample: np.ndarray) -> None:
        import cv2

        step_s = max(1, self.footage.frame_count // len(sample)) / self.footage.fps
        frames = [(k * step_s, *observation_arrays(self.foreground.detect(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))))
                  for k, image in enumerate(sample)]
        self.animal = estimate_animal(frames)
        d = self.detector_settings
        if self.animal is None:
            raise FootageTrackingError(f"no animal was seen in {len(sample)} frames spread over the clip (no pixel "
                                       f"differs from the background by {d['threshold']} grey levels on the "
                                       f"{d['contrast']} side): check --contrast, --threshold and --roi")
        if self.animals is not None and self.animals > 2 * self.animal.most_animals:
            a = self.animal
            raise FootageTrackingError(
                f"--animals {self.animals}, but at most {a.most_animals} animals were seen in any of {a.frames} "
                f"frames spread over the clip (at most {a.most_blobs} blobs; one animal ~{a.weight_px:.0f} px, with "
                f"{d['contrast']} contrast and threshold {d['threshold']}): give the number of animals in view, or "
                f"check --contrast, --threshold and --roi")
        if not d["animal_pixels"]:  # blobs below a fraction of one animal are specks, not animals
            self.foreground.set_animal_pixels(self.animal.weight_px)
            d["animal_pixels"] = float(self.animal.weight_px)

    # -- step 5 ----------------------------------------------------------------------------------------------
    def run(self, on_frame: Callable[[int, np.ndarray, TrackedFrame], None] | None = None,
            keep_frames: bool = True) -> FootageRun:
        """Track every frame (after `prepare`, which it calls if needed); `on_frame(index, image, tracked)` after
        each frame (progress, overlays, a CSV written as it goes); `keep_frames` False: the frames' tracks are
        not kept in the result (a long recording)."""
        if self.geometry is None:
            self.prepare()
        tracker = make_tracker(self.tracker_settings)
        statuses: dict[int, int] = {}
        frames: list[TrackedFrame] = []
        confirmed: set[int] = set()
        count = 0
        height = self.detector_settings["chick_height_m"]
        for index, time_s, image in self.footage.frames():
            points, weights, blobs = observation_arrays(self.foreground.detect(image))
            tracks = tracker.update(time_s, points, weights, blobs, np.zeros((0, 2)))
            shown = [t for t in tracks if t.status != LOST or statuses.get(t.track_id, LOST) != LOST]
            statuses.update({t.track_id: t.status for t in tracks})
            confirmed.update(t.track_id for t in shown if t.status == CONFIRMED)
            tracked = TrackedFrame(index, time_s, self._points(shown, height))
            count += 1
            if keep_frames:
                frames.append(tracked)
            if on_frame is not None:
                on_frame(index, image, tracked)
        settings = Settings(dict(self.detector_settings), dict(self.tracker_settings))
        model = getattr(tracker, "animal", None)
        learnt = (model.weight_, model.length_) if model is not None and model.ready else (None, None)
        return FootageRun(frames, count, confirmed, settings, self.animal, self.calibrated, self.footage.fps, *learnt)

    def _points(self, tracks, height: float) -> list[TrackPoint]:
        if not tracks:
            return []
        floor = np.array([t.position for t in tracks], dtype=float)
        assert self.geometry is not None  # track() prepares first
        pixels = self.geometry.project(np.column_stack([floor, np.full(len(floor), height)]))
        return [TrackPoint(t.track_id, STATUS_NAMES[t.status], float(u), float(v),
                           float(x) if self.calibrated else None, float(y) if self.calibrated else None)
                for t, (u, v), (x, y) in zip(tracks, pixels, floor)]
