"""What a review looks at: a `poulbot track VIDEO -o OUT/` run folder (tracks.csv, settings.yaml) and the footage
it tracked (read with `poulbot.vision.footage.open_footage`), with the frames by number, the camera that turns a
clicked pixel into the tracker's floor position, and one animal's body length.

The footage is the one the settings' header names (`Settings of \\`poulbot track INPUT\\``, as typed: looked up
from the current folder, then beside the run folder, then in it), or the one given (`source=`). A folder of
images takes its frame rate from the table's times."""
from __future__ import annotations

import re
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from poulbot.review.tracks import TracksTable, read_tracks_csv
from poulbot.vision.camera_geometry import CameraGeometry
from poulbot.vision.footage import Footage, open_footage

if TYPE_CHECKING:
    import cv2

HEADER_SOURCE = re.compile(r"^# Settings of `poulbot track (.+?)`", re.MULTILINE)
HEADER_LENGTH = re.compile(r"learnt one animal: [0-9.]+ px of foreground, ([0-9.eE+-]+) (m|px) long")


class ReviewSourceError(ValueError):
    """A run folder that cannot be reviewed: the message names the file and what to do."""


def source_named_in(settings_path: Path) -> str | None:
    found = HEADER_SOURCE.search(settings_path.read_text()) if settings_path.is_file() else None
    return found.group(1) if found else None


def find_source(run_folder: Path, named: str | None) -> Path:
    """The footage of a run folder: the absolute path its run.yaml records, else the one its settings' header
    names (as typed: looked up as given, beside the run folder, inside it)."""
    from poulbot.tracking.footage_output import RUN_FILE, read_run_file

    recorded = read_run_file(run_folder / RUN_FILE).get("source")
    if recorded and Path(recorded).exists():
        return Path(recorded)
    if named is None:
        raise ReviewSourceError(f"{run_folder / 'settings.yaml'} does not name the footage it tracked: give it "
                                f"with --source VIDEO|FOLDER")
    candidates = [Path(named), run_folder.parent / named, run_folder / named]
    for candidate in candidates:
        if candidate.exists():
            return candidate.resolve()
    raise ReviewSourceError(f"the footage {named!r} that {run_folder / 'settings.yaml'} names is not at "
                            f"{', '.join(str(c) for c in candidates)}: give it with --source VIDEO|FOLDER")


def body_length_of(settings_path: Path, detector: dict, tracker: dict, calibrated: bool) -> float:
    """One animal's length in the table's unit: the tracker's fixed `animal_length_m`, else the length it learnt
    (the settings' header), else the diameter of a disc of `animal_pixels` (the detector's animal size)."""
    if tracker.get("animal_length_m"):
        return float(tracker["animal_length_m"])
    learnt = HEADER_LENGTH.search(settings_path.read_text())
    if learnt:
        return float(learnt.group(1))
    pixels = float(detector.get("animal_pixels") or 0.0)
    if pixels <= 0:
        raise ReviewSourceError(f"{settings_path}: no animal size (animal_length_m, animal_pixels): give the body "
                                f"length with --body-length")
    side = float(detector.get("bin_size_m") or 1.0) if calibrated else 1.0
    return 2.0 * np.sqrt(pixels / np.pi) * side


class FrameReader:
    """Frames by number from a footage (thread-safe), encoded as JPEG and kept in a small cache. A video is read
    in order (OpenCV's seeks are not exact in every container): a frame behind the reader's position reopens
    the video and skips to it."""

    def __init__(self, footage: Footage, cache_frames: int = 64, jpeg_quality: int = 85):
        self.footage, self.cache_frames, self.quality = footage, cache_frames, jpeg_quality
        self.cache: OrderedDict[int, bytes] = OrderedDict()
        self.lock = threading.Lock()
        self.capture: cv2.VideoCapture | None = None
        self.position = 0

    def image(self, index: int) -> np.ndarray:
        from poulbot.vision.camera_source import as_bgr8

        if not 0 <= index < self.footage.frame_count:
            raise IndexError(f"frame {index} is outside the footage (0 to {self.footage.frame_count - 1})")
        if self.footage.kind == "folder":
            import cv2

            image = cv2.imread(str(self.footage.files[index]), cv2.IMREAD_UNCHANGED)
            if image is None:
                raise OSError(f"{self.footage.files[index]}: not an image OpenCV can read (damaged, or removed)")
            return as_bgr8(image)
        return self._video_frame(index)

    def _video_frame(self, index: int) -> np.ndarray:
        import cv2

        from poulbot.vision.camera_source import as_bgr8

        if self.capture is None or index < self.position:
            if self.capture is not None:
                self.capture.release()
            self.capture, self.position = cv2.VideoCapture(str(self.footage.path), cv2.CAP_ANY), 0
        capture = self.capture
        while self.position < index:
            if not capture.grab():
                raise IndexError(f"{self.footage.path} ends at frame {self.position}")
            self.position += 1
        ok, image = capture.read()
        if not ok or image is None:
            raise IndexError(f"{self.footage.path} ends at frame {self.position}")
        self.position += 1
        return as_bgr8(image)

    def jpeg(self, index: int) -> bytes:
        import cv2

        with self.lock:
            if index in self.cache:
                self.cache.move_to_end(index)
                return self.cache[index]
            ok, encoded = cv2.imencode(".jpg", self.image(index), [cv2.IMWRITE_JPEG_QUALITY, self.quality])
            if not ok:
                raise OSError(f"frame {index}: cannot encode it as JPEG")
            self.cache[index] = encoded.tobytes()
            while len(self.cache) > self.cache_frames:
                self.cache.popitem(last=False)
            return self.cache[index]


@dataclass
class ReviewSource:
    run_folder: Path
    table: TracksTable
    footage: Footage
    frames: FrameReader
    body_length: float  # the table's unit
    unit: str  # "m" or "px"
    geometry: CameraGeometry | None  # pixels <-> the tracker's floor
    chick_height: float  # the height of the animal's back the tracker positions are at
    robots: dict = field(default_factory=dict)  # frame -> (R, 2) robot positions, the table's unit
    left_out: int = 0  # tracks messages without a frame (a bag's)
    bag: Path | None = None  # the recording a bag's review shows (re-tracked with the corrections on request)

    def floor_position(self, x_px: float, y_px: float) -> tuple[float, float]:
        """The tracker's floor position (its unit) of an image pixel."""
        if self.geometry is None:
            from poulbot.review.corrections import CorrectionError

            raise CorrectionError("a move needs the camera's calibration (pixel -> metres): start the review with "
                                  "--calibration FILE")
        x, y = self.geometry.back_project(np.array([[x_px, y_px]], dtype=float), self.chick_height)[0]
        return float(x), float(y)

    def frame_time_s(self, frame: int) -> float:
        times = self.table.frame_times()
        return times[frame] if frame in times else frame / self.footage.fps


def tracked_run_of(video: Path) -> Path:
    """The run folder of `poulbot track VIDEO` (its default -o, in the current folder or beside the video) whose
    run.yaml names this video; else a ReviewSourceError with the exact command to run first."""
    from poulbot.tracking.footage_output import RUN_FILE, read_run_file

    video = video.resolve()
    for folder in (Path.cwd() / f"{video.stem}_tracks", video.with_name(f"{video.stem}_tracks")):
        if read_run_file(folder / RUN_FILE).get("source") == str(video) and (folder / "tracks.csv").is_file():
            return folder
    out = video.with_name(f"{video.stem}_tracks")
    raise ReviewSourceError(f"{video} is not tracked yet: run `poulbot track {video} -o {out}` (add --animals N, "
                            f"--calibration FILE as needed), then `poulbot review {out}`; a bag is reviewed with "
                            f"--video")


def open_run_folder(run_folder: str | Path, source: str | Path | None = None,
                    body_length: float | None = None) -> ReviewSource:
    from poulbot.tracking.settings_file import read_settings
    from poulbot.vision.camera_info_yaml import read_calibration

    run_folder = Path(run_folder)
    if run_folder.is_file():
        run_folder = tracked_run_of(run_folder)
    if not run_folder.is_dir():
        raise ReviewSourceError(f"{run_folder} is not a folder: give the output folder of "
                                f"`poulbot track VIDEO -o OUT/`")
    table = read_tracks_csv(run_folder / "tracks.csv")
    if len(table) == 0:
        raise ReviewSourceError(f"{run_folder / 'tracks.csv'} has no track: nothing to review")
    settings_path = run_folder / "settings.yaml"
    settings = read_settings(settings_path)
    path = Path(source).resolve() if source is not None else find_source(run_folder, source_named_in(settings_path))
    fps = None
    if path.is_dir():  # a folder of frames has no rate: the table's times give it
        last = int(np.argmax(table.frame))
        fps = float(table.frame[last] / table.time_s[last]) if table.time_s[last] > 0 else None
    footage = open_footage(path, fps)
    geometry, _ = read_calibration(settings.detector["calibration_file"])
    length = float(body_length) if body_length else body_length_of(settings_path, settings.detector,
                                                                    settings.tracker, table.calibrated)
    return ReviewSource(run_folder, table, footage, FrameReader(footage), length, "m" if table.calibrated else "px",
                        geometry, float(settings.detector.get("chick_height_m", 0.0)))
