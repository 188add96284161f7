"""Recorded footage for offline tracking: the frames of a video file or of a folder of images, in order, each
with its time, and the camera to use when the footage has no calibration.

`open_footage(path, fps)` reads a video file with OpenCV (its frame rate from the file, unless `fps` is given)
or a folder of images in natural name order (`f2` before `f10`; a folder has no frame rate, so `fps` is
required). Frames are BGR uint8, whatever the source's depth and channels. Problems are `FootageError`s that
name the file and say what to do: a path that does not exist, a file OpenCV cannot read, a video with no frame,
a folder without images, images of different sizes.

`pixel_camera(width, height)` is a camera looking straight down on which one pixel is one unit on the floor
(unit_per_px = 1): image column u at x = u + 0.5, row v at y = height - v - 0.5. Footage tracked on it is
tracked in pixels. It is written as a camera_info YAML named `PIXEL_CAMERA_NAME`, so that the live detector
node (which needs a calibration file) can run on it, and a reader can tell it from a real calibration.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

import numpy as np

from poulbot.vision.camera_geometry import CameraGeometry

if TYPE_CHECKING:
    import cv2

PIXEL_CAMERA_NAME = "pixel_camera"  # camera_name of a pixel camera's calibration file: not a real calibration
PIXEL_CAMERA_HEIGHT = 2.0  # the pixel camera's height over the floor, in its units (it looks straight down)


class FootageError(ValueError):
    """Footage that cannot be tracked: the message names the file and the problem, and what to do."""


def pixel_camera(width_px: int, height_px: int, unit_per_px: float = 1.0) -> CameraGeometry:
    """A camera looking straight down on which one pixel spans `unit_per_px` on the floor: pixel (u, v)'s
    centre is at ((u + 0.5), (height - v - 0.5)) * unit_per_px, the bottom row at y = 0."""
    focal = PIXEL_CAMERA_HEIGHT / unit_per_px
    camera_matrix = np.array([[focal, 0.0, width_px / 2 - 0.5], [0.0, focal, height_px / 2 - 0.5], [0, 0, 1]])
    centre = (width_px / 2 * unit_per_px, height_px / 2 * unit_per_px, PIXEL_CAMERA_HEIGHT)
    return CameraGeometry.looking_down(camera_matrix, np.zeros(5), centre, int(width_px), int(height_px))


@dataclass
class Footage:
    """Frames of one video or image folder. `frame_count` is the number of frames stated (a video's container)
    or listed (a folder); `frames()` yields (index, time_s, BGR image) and may end earlier in a damaged video."""
    path: Path
    kind: str  # "video" or "folder"
    fps: float
    frame_count: int
    width_px: int
    height_px: int
    files: list[Path] = field(default_factory=list)  # a folder's images, in order

    def frames(self, step: int = 1) -> Iterator[tuple[int, float, np.ndarray]]:
        """Every `step`-th frame from the first: (index, index / fps, BGR uint8 image)."""
        if step < 1:
            raise ValueError(f"step must be >= 1, got {step}")
        with self._source() as source:
            while True:
                frame = source.read()
                if frame is None:
                    return
                if frame.image.shape[:2] != (self.height_px, self.width_px):
                    name = self.files[frame.index] if self.kind == "folder" else f"{self.path} frame {frame.index}"
                    raise FootageError(f"{name} is {frame.image.shape[1]}x{frame.image.shape[0]} px, the first "
                                       f"frame {self.width_px}x{self.height_px}: all frames of one footage must "
                                       f"have one size (resize them, or track them apart)")
                yield frame.index, frame.index / self.fps, frame.image
                if not source.skip(step - 1):
                    return

    def _source(self):
        return _VideoFrames(self.path) if self.kind == "video" else _FolderFrames(self.files)


@dataclass
class _Frame:
    index: int
    image: np.ndarray


class _VideoFrames:
    """A video read in order, frame by frame (OpenCV's seeks are not exact in every container)."""

    def __init__(self, path: Path):
        self.path = path
        self.capture: cv2.VideoCapture | None = None  # while in `with`
        self.index = 0

    def __enter__(self):
        import cv2

        self.capture = cv2.VideoCapture(str(self.path), cv2.CAP_ANY)
        return self

    def __exit__(self, *_exc) -> None:
        self._open().release()

    def _open(self) -> cv2.VideoCapture:
        if self.capture is None:
            raise FootageError(f"{self.path}: read the video's frames inside `with`")
        return self.capture

    def skip(self, frames: int) -> bool:
        """Pass over `frames` frames (grabbed, not converted to images); False at the end."""
        capture = self._open()
        for _ in range(frames):
            if not capture.grab():
                return False
            self.index += 1
        return True

    def read(self) -> _Frame | None:
        from poulbot.vision.camera_source import as_bgr8

        ok, image = self._open().read()
        if not ok or image is None:
            return None
        self.index += 1
        return _Frame(self.index - 1, as_bgr8(image))


class _FolderFrames:
    def __init__(self, files: list[Path]):
        self.files = files
        self.index = 0

    def __enter__(self):
        return self

    def __exit__(self, *_exc) -> None:
        pass

    def skip(self, frames: int) -> bool:
        self.index += frames
        return self.index < len(self.files)

    def read(self) -> _Frame | None:
        if self.index >= len(self.files):
            return None
        image = _read_image(self.files[self.index])
        self.index += 1
        return _Frame(self.index - 1, image)


def _read_image(path: Path) -> np.ndarray:
    import cv2

    from poulbot.vision.camera_source import SourceError, as_bgr8

    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise FootageError(f"{path}: not an image OpenCV can read (damaged, or another format): remove it from "
                           f"the folder or replace it")
    try:
        return as_bgr8(image)
    except SourceError as error:
        raise FootageError(f"{path}: {error}") from None


def _checked_fps(fps: float | None, where: str) -> float | None:
    if fps is not None and not (np.isfinite(fps) and 0 < fps < 10000):
        raise FootageError(f"{where}: --fps {fps:g} is not a frame rate: give a number of frames per second > 0")
    return fps


def _open_folder(folder: Path, fps: float | None) -> Footage:
    from poulbot.vision.camera_source import IMAGE_EXTENSIONS, _natural_key

    files = sorted((p for p in folder.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS and p.is_file()),
                   key=lambda p: _natural_key(p.name))
    if not files:
        raise FootageError(f"{folder}: the folder holds no images ({', '.join(IMAGE_EXTENSIONS)}): give a video "
                           f"file, or a folder of frames")
    if fps is None:
        raise FootageError(f"{folder}: a folder of images has no frame rate: give it with --fps (frames per second)")
    first = _read_image(files[0])
    return Footage(folder, "folder", float(fps), len(files), first.shape[1], first.shape[0], files)


def _open_video(path: Path, fps: float | None) -> Footage:
    import cv2

    from poulbot.vision.camera_source import as_bgr8

    capture = cv2.VideoCapture(str(path), cv2.CAP_ANY)
    try:
        if not capture.isOpened():
            raise FootageError(f"{path}: not a video OpenCV can read (damaged, or a format without a decoder "
                               f"here): convert it, e.g. `ffmpeg -i {path.name} -c:v mjpeg out.avi`, or give a "
                               f"folder of frames")
        stated_fps = capture.get(cv2.CAP_PROP_FPS)
        count = capture.get(cv2.CAP_PROP_FRAME_COUNT)
        ok, image = capture.read()
    finally:
        capture.release()
    if not ok or image is None:
        raise FootageError(f"{path}: the video holds no frame that decodes (empty or cut off at the start)")
    if fps is None:
        if not (stated_fps and np.isfinite(stated_fps) and 0 < stated_fps < 10000):
            raise FootageError(f"{path}: the video states no frame rate: give it with --fps (frames per second)")
        fps = float(stated_fps)
    frames = int(count) if count and np.isfinite(count) and 0 < count < 1e9 else 0
    image = as_bgr8(image)
    return Footage(path, "video", float(fps), max(frames, 1), image.shape[1], image.shape[0])


def open_footage(path: str | Path, fps: float | None = None) -> Footage:
    """The footage at `path` (a video file or a folder of images), its first frame read to check it."""
    path = Path(path)
    fps = _checked_fps(fps, str(path))
    if not path.exists():
        raise FootageError(f"{path} does not exist: give a video file or a folder of images")
    try:
        return _open_folder(path, fps) if path.is_dir() else _open_video(path, fps)
    except PermissionError as error:
        raise FootageError(f"{path}: cannot be read ({error.strerror}): check its permissions") from None
