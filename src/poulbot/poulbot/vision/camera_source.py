"""Frame sources for the camera node, chosen by a spec string, with rate control and reconnection. No ROS here.

A source yields `Frame`s: a BGR uint8 image, its position in the source, and a timestamp in the recording's
own timeline (nanoseconds; None for a live camera, whose frames the consumer stamps on arrival).

Spec strings (`source_from_spec`):
- a live camera through OpenCV: a device index (`"0"`), a device path (`/dev/video0`), a URL
  (`rtsp://...`, `http://...`), or a GStreamer pipeline (any string with ` ! `, or prefixed `gst:`);
- a video file, anything OpenCV reads (`run.avi`, `run.mkv`, `run.mp4`): timestamps from its sidecar
  (`run.timestamps.csv`, written by `poulbot.vision.video_recorder`, read by `poulbot.vision.sidecar`) when
  there is one, else from the file's frame rate, counted from 0;
- a folder of images (png, jpg, pgm, ppm, bmp, tif), read in natural name order (`f2` before `f10`); no timing.
An explicit prefix (`device:`, `url:`, `gst:`, `video:`, `folder:`) decides for a path that does not exist yet;
without one, a missing path with a video extension is a video file, and any other missing path a folder.

Rate control (`Pacer`): "recorded" (the recording's own timing: sidecar stamps, else the file's fps; a folder has
none and falls back to a fixed rate; a live camera paces itself), "fixed" (a rate in Hz), "fast" (as fast as the
consumer pulls).

A source that cannot deliver (device gone, file or folder removed, read error) raises `SourceError`;
`ReconnectingSource` retries it with exponential back-off, reports each loss and recovery through callbacks, and
resumes where it was (a file or folder continues after the last frame delivered); with `retry=False` (a file
that should end the run) the first loss is final.

Bad frames (a video frame that does not decode, an image file of a folder that does not) are skipped and
counted (`bad_frames`, `bad_spans`): a video whose middle is corrupt goes on after it (the frames past the
damage are found by seeking), rather than ending there. Frames that are missing at the end of a file (a cut
recording) are not bad frames: the file just ends.
"""
from __future__ import annotations

import re
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import cv2
import numpy as np

from poulbot.vision.sidecar import SidecarError, read_sidecar, sidecar_path

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".pgm", ".ppm", ".pnm", ".bmp", ".tif", ".tiff", ".webp")
VIDEO_EXTENSIONS = (".avi", ".mkv", ".mp4", ".mov", ".m4v", ".mpg", ".mpeg", ".webm", ".nut", ".ogv", ".wmv")
RATE_MODES = ("recorded", "fixed", "fast")
SPEC_PREFIXES = ("device", "url", "gst", "video", "folder")


class SourceError(RuntimeError):
    """A frame source that cannot deliver: it cannot be opened, it was lost, or a read failed."""


@dataclass(frozen=True)
class Frame:
    image: np.ndarray  # (H, W, 3) BGR uint8
    index: int  # position in the file or folder (a live camera: frames delivered since it was opened first)
    timestamp_ns: int | None  # in the recording's own timeline; None for a live camera

    @property
    def timestamp_s(self) -> float | None:
        return None if self.timestamp_ns is None else self.timestamp_ns * 1e-9


def as_bgr8(image: np.ndarray) -> np.ndarray:
    """Any OpenCV image (grey, BGR, BGRA; 8 or 16 bit) as a contiguous BGR uint8 array."""
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise SourceError(f"unsupported image type {image.dtype}")
    if image.ndim == 2 or image.shape[2] == 1:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    elif image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    return np.ascontiguousarray(image)


MAX_FAILED_READS = 10_000  # failed reads in a row past a bad frame before a video is taken to end there


def _count_decodable(path: Path) -> int:
    """How many frames of a (damaged) video decode, read from the start as VideoFileSource reads it."""
    capture = cv2.VideoCapture(str(path), cv2.CAP_ANY)
    count = failed = 0
    try:
        while failed < MAX_FAILED_READS:
            if capture.grab():
                count, failed = count + 1, 0
            else:
                failed += 1
    finally:
        capture.release()
    return count


class FrameSource:
    """Base class. `open()` raises SourceError; `read()` returns the next Frame, None at the end of a finite
    source, or raises SourceError. A source keeps its position across close() and open(), so that a reopened
    file or folder continues after the last frame delivered."""

    kind = "source"
    has_recorded_stamps = False  # timestamps are recorded stamps (a sidecar): fit to stamp messages with
    finite = False  # files and folders end; live cameras do not

    def __init__(self, description: str):
        self.description = description
        self.nominal_rate_hz: float | None = None
        self.bad_frames = 0  # frames skipped because they do not decode, or missing (below)
        self.bad_spans: list[tuple[int, int]] = []  # (first, last) index of each run of skipped frames
        self.missing_frames = 0  # frames the file states that never came (place unknown)

    def _skipped(self, first: int, last: int) -> None:
        self.bad_frames += last - first + 1
        if self.bad_spans and self.bad_spans[-1][1] == first - 1:
            self.bad_spans[-1] = (self.bad_spans[-1][0], last)
        else:
            self.bad_spans.append((first, last))

    def bad_frames_text(self) -> str:
        """'3 bad frames skipped (frames 40-42)', or '' when there were none."""
        if not self.bad_frames:
            return ""
        parts = []
        if self.bad_spans:
            spans = ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in self.bad_spans[:10])
            more = f" and {len(self.bad_spans) - 10} more runs" if len(self.bad_spans) > 10 else ""
            parts.append(f"frames {spans}{more}")
        if self.missing_frames:
            parts.append(f"{self.missing_frames} that the file states never came: lost in damage or cut off")
        return f"{self.bad_frames} bad frame{'s' if self.bad_frames > 1 else ''} skipped ({'; '.join(parts)})"

    @property
    def is_open(self) -> bool:
        raise NotImplementedError

    def open(self) -> None:
        raise NotImplementedError

    def read(self) -> Frame | None:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self):
        if not self.is_open:
            self.open()
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    def __iter__(self) -> Iterator[Frame]:
        if not self.is_open:
            self.open()
        while (frame := self.read()) is not None:
            yield frame

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.description})"


class CaptureSource(FrameSource):
    """A live camera through cv2.VideoCapture: a device index, a device path, a URL or a GStreamer pipeline.
    A live source never ends: a failed read means the camera is gone (SourceError)."""

    kind = "camera"

    def __init__(self, target: int | str, api: int = cv2.CAP_ANY, width_px: int = 0, height_px: int = 0,
                 fps: float = 0.0):
        super().__init__(f"camera {target!r}" if api != cv2.CAP_GSTREAMER else f"GStreamer pipeline {target!r}")
        self.target, self.api = target, api
        self.width_px, self.height_px, self.fps = width_px, height_px, fps
        self._capture: cv2.VideoCapture | None = None
        self._count = 0

    @property
    def is_open(self) -> bool:
        return self._capture is not None

    def open(self) -> None:
        if self.api == cv2.CAP_GSTREAMER and not cv2.videoio_registry.hasBackend(cv2.CAP_GSTREAMER):
            raise SourceError(f"cannot open {self.description}: this OpenCV build has no GStreamer backend")
        capture = cv2.VideoCapture(self.target, self.api)
        if not capture.isOpened():
            capture.release()
            raise SourceError(f"cannot open {self.description}")
        for prop, value in ((cv2.CAP_PROP_FRAME_WIDTH, self.width_px), (cv2.CAP_PROP_FRAME_HEIGHT, self.height_px),
                            (cv2.CAP_PROP_FPS, self.fps)):
            if value:
                capture.set(prop, value)
        fps = capture.get(cv2.CAP_PROP_FPS)
        self.nominal_rate_hz = fps if fps and np.isfinite(fps) and 0 < fps < 1000 else None
        self._capture = capture

    def read(self) -> Frame:
        if self._capture is None:
            raise SourceError(f"{self.description} is not open")
        ok, image = self._capture.read()
        if not ok or image is None:
            raise SourceError(f"{self.description} delivered no frame (disconnected?)")
        frame = Frame(as_bgr8(image), self._count, None)
        self._count += 1
        return frame

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None


def _natural_key(name: str):
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name)]


class ImageFolderSource(FrameSource):
    """The images of a folder in natural name order. No timing of its own (timestamps None). The folder is
    listed when opened; a reopened source continues with the first image whose name comes after the last one
    delivered."""

    kind = "folder"
    finite = True

    def __init__(self, folder: str | Path, loop: bool = False):
        super().__init__(f"image folder {folder}")
        self.folder, self.loop = Path(folder), loop
        self._files: list[Path] | None = None
        self._next = 0
        self._last_key: list | None = None
        self.passes = 0  # completed passes through the folder (loop)

    @property
    def is_open(self) -> bool:
        return self._files is not None

    def _list(self) -> list[Path]:
        try:
            entries = [p for p in self.folder.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS and p.is_file()]
        except (FileNotFoundError, NotADirectoryError):
            raise SourceError(f"{self.description} does not exist") from None
        except OSError as error:
            raise SourceError(f"{self.description} cannot be listed: {error}") from None
        return sorted(entries, key=lambda p: _natural_key(p.name))

    def open(self) -> None:
        files = self._list()
        if not files:
            raise SourceError(f"{self.description} holds no images ({', '.join(IMAGE_EXTENSIONS)})")
        self._files = files
        self._next = 0
        if self._last_key is not None:
            self._next = next((i for i, p in enumerate(files) if _natural_key(p.name) > self._last_key), len(files))

    def read(self) -> Frame | None:
        if self._files is None:
            raise SourceError(f"{self.description} is not open")
        while True:
            if self._next >= len(self._files):
                if not self.loop:
                    return None
                self.passes += 1
                self._last_key = None
                self.open()
            path = self._files[self._next]
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if image is not None:
                break
            if not self.folder.is_dir():
                raise SourceError(f"{self.description} is gone")
            if not path.exists():
                raise SourceError(f"{path} disappeared")
            self._skipped(self._next, self._next)  # an image that does not decode: a bad frame, skipped
            self._last_key = _natural_key(path.name)
            self._next += 1
            if self.loop and self.bad_frames >= len(self._files) and not self.passes:
                raise SourceError(f"{self.description}: none of its images decodes")
        frame = Frame(as_bgr8(image), self._next, None)
        self._last_key = _natural_key(path.name)
        self._next += 1
        return frame

    def close(self) -> None:
        self._files = None


class VideoFileSource(FrameSource):
    """A video file. Timestamps: its sidecar's recorded stamps when there is one (`has_recorded_stamps`), else
    index / fps counted from 0 (None when the file states no rate). With `loop`, it starts again at the end;
    later passes are shifted by the length of a pass, so that timestamps keep increasing. A removed file is a
    SourceError even while open (Linux would keep reading the unlinked file)."""

    kind = "video"
    finite = True

    def __init__(self, path: str | Path, loop: bool = False, sidecar: str | Path | None = None):
        super().__init__(f"video file {path}")
        self.path, self.loop = Path(path), loop
        self.sidecar = Path(sidecar) if sidecar is not None else sidecar_path(self.path)
        self._capture: cv2.VideoCapture | None = None
        self._stamps: np.ndarray | None = None
        self._next = 0  # index in the file of the next frame
        self.passes = 0
        self._pass_offset_ns = 0
        self._ahead: tuple[int, np.ndarray] | None = None  # (index, image) of the frame after `_next` (_decode)
        self._position = 0  # index of the frame the capture reads next
        self._frame_count: int | None = None  # as the container states it
        self._decoded = 0  # frames decoded since the file was opened
        self._decodable: int | None = None  # how many of its frames decode (counted at the first damage)
        self.truncated_at: int | None = None  # a cut recording: frames from this index on are dropped
        self.has_recorded_stamps = self.sidecar.is_file()

    @property
    def is_open(self) -> bool:
        return self._capture is not None

    def open(self) -> None:
        if not self.path.is_file():
            raise SourceError(f"{self.description} does not exist")
        capture = cv2.VideoCapture(str(self.path), cv2.CAP_ANY)
        if not capture.isOpened():
            capture.release()
            raise SourceError(f"cannot open {self.description} (not a video OpenCV can read?)")
        fps = capture.get(cv2.CAP_PROP_FPS)
        self.nominal_rate_hz = fps if fps and np.isfinite(fps) and 0 < fps < 1000 else None
        self._stamps = None
        if self.sidecar.is_file():
            try:
                self._stamps = read_sidecar(self.sidecar).stamp_ns
            except (OSError, SidecarError) as error:
                capture.release()
                raise SourceError(f"{self.description}: {error}") from None
            self.has_recorded_stamps = True
        count = capture.get(cv2.CAP_PROP_FRAME_COUNT)
        self._frame_count = int(count) if count and np.isfinite(count) and 0 < count < 1e9 else None
        self._capture = capture
        self._position = self._decoded = 0
        if self._next > 0 and not self._seek(self._next):
            self.close()
            raise SourceError(f"{self.description}: cannot resume at frame {self._next}")
        self._position = self._next
        self._decoded = self._next - self.bad_frames  # as if read from the start

    def _open_capture(self) -> cv2.VideoCapture:
        if self._capture is None:
            raise SourceError(f"{self.description} is not open")
        return self._capture

    def _seek(self, index: int) -> bool:
        capture = self._open_capture()
        capture.set(cv2.CAP_PROP_POS_FRAMES, index)
        if int(round(capture.get(cv2.CAP_PROP_POS_FRAMES))) == index:
            return True
        capture.release()  # no exact seek: decode from the start
        self._capture = capture = cv2.VideoCapture(str(self.path), cv2.CAP_ANY)
        return all(capture.grab() for _ in range(index))

    def _pass_length(self) -> int:
        stamps = self._stamps
        if stamps is not None and len(stamps) >= 2:
            return int(stamps[-1] - stamps[0] + np.median(np.diff(stamps)))
        if stamps is not None and len(stamps) == 1:
            return int(1e9 / self.nominal_rate_hz) if self.nominal_rate_hz else 1
        return int(round(self._next * 1e9 / self.nominal_rate_hz)) if self.nominal_rate_hz else 0

    def _timestamp(self, index: int) -> int | None:
        if self._stamps is not None:
            return int(self._stamps[index]) + self._pass_offset_ns
        if self.nominal_rate_hz:
            return int(round(index * 1e9 / self.nominal_rate_hz)) + self._pass_offset_ns
        return None

    def read(self) -> Frame | None:
        if self._capture is None:
            raise SourceError(f"{self.description} is not open")
        if not self.path.exists():
            raise SourceError(f"{self.description} was removed")
        decoded = self._decode()
        if decoded is None:
            if not self.path.exists():
                raise SourceError(f"{self.description} was removed")
            if not self.loop or self._next == 0:
                return None
            self._pass_offset_ns += self._pass_length()
            self.passes += 1
            self._next = 0
            self.close()
            self.open()
            decoded = self._decode()
            if decoded is None:
                return None
        index, image = decoded
        self._next = index  # past any bad frames skipped
        frame = Frame(as_bgr8(image), index, self._timestamp(index))
        self._next += 1
        return frame

    def _read_next(self) -> tuple[int, np.ndarray] | None:
        """The next frame that decodes, with its index in the file; None at the end.

        A read that fails before the end the file states (its sidecar's rows, else its frame count) is damage:
        reading goes on, and the decoder finds the next intact frame (seeking is no help: in a damaged file
        OpenCV's seeks land on the wrong frames). Which frame that is, OpenCV cannot say (its position counts
        the frames it decoded), so the file's decodable frames are counted once, by a second pass: the frames
        after the damage are the file's last ones (exact for one damaged stretch; with several, the earlier
        stretches are placed as late as they can be). The frames skipped are counted as bad frames. Past the
        stated end, or when nothing after decodes, the file ends there (a cut recording)."""
        capture = self._open_capture()
        ok, image = capture.read()
        if ok and image is not None:
            self._decoded += 1
            self._position += 1
            return self._position - 1, image
        stated = len(self._stamps) if self._stamps is not None else self._frame_count
        if stated is None or self._position + 1 >= stated:
            self._ended(stated)
            return None
        for _ in range(MAX_FAILED_READS):
            ok, image = capture.read()
            if ok and image is not None:
                break
        else:
            self._ended(stated)
            return None
        if self._decodable is None:
            self._decodable = _count_decodable(self.path)
        self._decoded += 1
        index = max(self._position, stated - (self._decodable - self._decoded) - 1)
        if index >= stated:
            return None
        if index > self._position:
            self._skipped(self._position, index - 1)
        self._position = index + 1
        return index, image

    def _ended(self, stated: int | None) -> None:
        """The file ended at `_position`. Without a sidecar, frames its container states but that never came
        are missing: lost in damage the decoder passed over without a failed read (an AVI demuxer resyncs on
        the next intact packet) or cut off; counted as bad frames, their place unknown. (With a sidecar, the
        missing rows are a cut recording: `truncated_at`.)"""
        if self._stamps is None and stated is not None and stated > self._position and not self.missing_frames:
            self.missing_frames = stated - self._position
            self.bad_frames += self.missing_frames

    def _decode(self) -> tuple[int, np.ndarray] | None:
        """(index, image) of the next frame, or None at the end. With a sidecar, the frames are paired with its
        rows, and a recording that was cut (killed) ends one frame early: its last decodable frame may be torn,
        so each frame is only given out once a later one decoded too (or it is the sidecar's last row)."""
        stamps = self._stamps
        if stamps is not None and self._next >= len(stamps):
            return None  # frames beyond the sidecar have no stamp
        decoded, self._ahead = self._ahead, None
        if decoded is None:
            decoded = self._read_next()
            if decoded is None:
                return None
        index = decoded[0]
        if stamps is not None and index >= len(stamps):
            return None
        if stamps is not None and index + 1 < len(stamps):
            ahead = self._read_next()
            if ahead is None:
                self.truncated_at = index  # cut: drop this possibly torn frame
                return None
            self._ahead = ahead
        return decoded

    def close(self) -> None:
        self._ahead = None
        if self._capture is not None:
            self._capture.release()
            self._capture = None


def source_from_spec(spec: str, loop: bool = False, width_px: int = 0, height_px: int = 0,
                     fps: float = 0.0) -> FrameSource:
    """The source a spec string names (see the module docstring). `loop` applies to files and folders;
    width, height and fps are requested from live cameras (0 = the camera's own)."""
    spec = spec.strip()
    if not spec:
        raise ValueError("empty source spec: give a device index, a URL, a GStreamer pipeline, a video file or "
                         "a folder of images")
    kind, _, rest = spec.partition(":")
    if kind in SPEC_PREFIXES and rest and not rest.startswith("//"):
        spec = rest
    elif re.fullmatch(r"-?\d+", spec):
        kind = "device"
    elif "://" in spec:
        kind = "url"
    elif " ! " in spec:
        kind = "gst"
    else:
        path = Path(spec).expanduser()
        if path.is_dir():
            kind = "folder"
        elif path.is_file():
            kind = "device" if str(path).startswith("/dev/") else "video"
        elif str(path).startswith("/dev/"):
            kind = "device"
        else:
            kind = "video" if path.suffix.lower() in VIDEO_EXTENSIONS else "folder"
    if kind == "device":
        target = int(spec) if re.fullmatch(r"-?\d+", spec) else spec
        return CaptureSource(target, cv2.CAP_ANY, width_px, height_px, fps)
    if kind == "url":
        return CaptureSource(spec, cv2.CAP_ANY, width_px, height_px, fps)
    if kind == "gst":
        return CaptureSource(spec, cv2.CAP_GSTREAMER, width_px, height_px, fps)
    if kind == "video":
        return VideoFileSource(Path(spec).expanduser(), loop=loop)
    return ImageFolderSource(Path(spec).expanduser(), loop=loop)


@dataclass
class Outage:
    """One loss of a source: what failed, when (monotonic seconds), and how many reopenings were tried."""

    error: SourceError
    started_s: float
    attempts: int = 0
    ended_s: float | None = None

    @property
    def downtime_s(self) -> float | None:
        return None if self.ended_s is None else self.ended_s - self.started_s


class ReconnectingSource:
    """Wraps a FrameSource: on SourceError (at opening or reading) it reports the loss once (`on_lost`), tries
    to reopen after `initial_backoff_s`, doubling the wait up to `max_backoff_s`, reports each failed try
    (`on_retry`), and, once a frame comes again, the recovery (`on_restored`) before returning that frame.
    `read()` blocks meanwhile; it returns None at the end of a finite source, or when `stop` is set. With
    `retry=False`, a loss is reported (`on_lost`) and its SourceError raised: nothing is retried."""

    def __init__(self, source: FrameSource, initial_backoff_s: float = 0.5, max_backoff_s: float = 10.0,
                 on_lost: Callable[[Outage], None] | None = None,
                 on_restored: Callable[[Outage], None] | None = None,
                 on_retry: Callable[[Outage, SourceError, float], None] | None = None,
                 stop: threading.Event | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] | None = None,
                 retry: bool = True):
        if not 0 < initial_backoff_s <= max_backoff_s:
            raise ValueError(f"back-off needs 0 < initial ({initial_backoff_s}) <= max ({max_backoff_s})")
        self.source = source
        self.initial_backoff_s, self.max_backoff_s = initial_backoff_s, max_backoff_s
        self.on_lost, self.on_restored, self.on_retry = on_lost, on_restored, on_retry
        self.stop = stop if stop is not None else threading.Event()
        self.clock = clock
        self._sleep = sleep
        self.outage: Outage | None = None  # the current one, while the source is down
        self.outages: list[Outage] = []  # every loss so far, the current one included
        self.retry = retry  # False: the first loss is final (read() raises its SourceError after on_lost)

    @property
    def lost(self) -> bool:
        return self.outage is not None

    def _wait(self, seconds: float) -> None:
        if self._sleep is not None:
            self._sleep(seconds)
        else:
            self.stop.wait(seconds)

    def _backoff_s(self) -> float:
        attempts = self.outage.attempts if self.outage else 0
        return min(self.initial_backoff_s * 2.0 ** attempts, self.max_backoff_s)

    def _failed(self, error: SourceError) -> None:
        self.source.close()
        if self.outage is None:
            self.outage = Outage(error, self.clock())
            self.outages.append(self.outage)
            if self.on_lost:
                self.on_lost(self.outage)
        else:
            self.outage.attempts += 1
            if self.on_retry:
                self.on_retry(self.outage, error, self._backoff_s())
        self._wait(self._backoff_s())

    def read(self) -> Frame | None:
        while not self.stop.is_set():
            try:
                if not self.source.is_open:
                    self.source.open()
                frame = self.source.read()
            except SourceError as error:
                if not self.retry:
                    self.source.close()
                    self.outage = Outage(error, self.clock())
                    self.outages.append(self.outage)
                    if self.on_lost:
                        self.on_lost(self.outage)
                    raise
                self._failed(error)
                continue
            if self.outage is not None:  # reachable again (a frame, or the end of a finite source)
                self.outage.attempts += 1
                self.outage.ended_s = self.clock()
                outage, self.outage = self.outage, None
                if self.on_restored:
                    self.on_restored(outage)
            return frame
        return None

    def close(self) -> None:
        self.stop.set()
        self.source.close()


class Pacer:
    """When each frame is due, in the consumer's monotonic time.

    - "fast": at once.
    - "fixed": every 1 / rate_hz, anchored at the first frame (no drift); when the consumer fell more than one
      period behind, the schedule restarts from now rather than catching up in a burst.
    - "recorded": the frames' own timestamps, anchored at the first frame; the anchor is reset when the
      timestamps go backwards, after `reset()` (e.g. after a reconnection) and when the consumer is more than
      `max_lag_s` late. Frames without a timestamp fall back to `fallback_rate_hz` (a folder: the fixed rate),
      or go at once when it is None (a live camera paces itself).
    Files and folders wait until each frame is due (`wait`); a live camera is thinned instead (`take`)."""

    def __init__(self, mode: str = "recorded", rate_hz: float = 10.0, fallback_rate_hz: float | None = None,
                 max_lag_s: float = 0.25, clock: Callable[[], float] = time.monotonic):
        if mode not in RATE_MODES:
            raise ValueError(f"rate mode {mode!r} is not one of {', '.join(RATE_MODES)}")
        if mode == "fixed" and not rate_hz > 0:
            raise ValueError(f"a fixed rate needs rate_hz > 0, got {rate_hz}")
        self.mode, self.rate_hz, self.fallback_rate_hz = mode, rate_hz, fallback_rate_hz
        self.max_lag_s, self.clock = max_lag_s, clock
        self.reset()

    def reset(self) -> None:
        self._anchor_s: float | None = None  # consumer time of the anchor frame
        self._anchor_ns: int | None = None  # its timestamp (recorded) ...
        self._count = 0  # ... or the number of periods since it (fixed)
        self._period_in_use: float | None = None
        self._last_ns: int | None = None

    def _fixed_due(self, rate_hz: float, now: float) -> float:
        period = 1.0 / rate_hz
        if self._anchor_s is None or self._period_in_use != period:
            self._anchor_s, self._count, self._period_in_use = now, 0, period
        due = self._anchor_s + self._count * period
        if now - due > period:
            self._anchor_s, self._count, due = now, 0, now
        self._count += 1
        return due

    def due(self, frame: Frame) -> float:
        """The consumer time at which `frame` should go out (<= now: at once). Call once per frame, in order."""
        now = self.clock()
        if self.mode == "fast":
            return now
        if self.mode == "fixed":
            return self._fixed_due(self.rate_hz, now)
        if frame.timestamp_ns is None:
            return now if self.fallback_rate_hz is None else self._fixed_due(self.fallback_rate_hz, now)
        stamp = frame.timestamp_ns
        if self._anchor_s is None or self._anchor_ns is None or self._last_ns is None or stamp < self._last_ns:
            self._anchor_s, self._anchor_ns = now, stamp
        self._last_ns = stamp
        due = self._anchor_s + (stamp - self._anchor_ns) * 1e-9
        if now - due > self.max_lag_s:
            self._anchor_s, self._anchor_ns, due = now, stamp, now
        return due

    def take(self, frame: Frame, source_period_s: float = 0.0) -> bool:
        """For a live camera, which delivers at its own pace: publish `frame` (True) or drop it. In "fixed" mode
        this thins the camera's frames to rate_hz (a frame due within half a camera period is taken) rather
        than waiting, which would queue ever staler frames in the driver; the other modes take every frame."""
        if self.mode != "fixed":
            return True
        now, period = self.clock(), 1.0 / self.rate_hz
        if self._anchor_s is None or self._period_in_use != period:
            self._anchor_s, self._count, self._period_in_use = now, 0, period
        due = self._anchor_s + self._count * period
        if now < due - 0.5 * source_period_s:
            return False
        self._count += 1
        if now - due > period:
            self._anchor_s, self._count = now, 1
        return True

    def wait(self, frame: Frame, stop: threading.Event | None = None) -> bool:
        """Block until `frame` is due; False if `stop` was set meanwhile."""
        delay = self.due(frame) - self.clock()
        if delay <= 0:
            return not (stop is not None and stop.is_set())
        if stop is None:
            time.sleep(delay)
            return True
        return not stop.wait(delay)
