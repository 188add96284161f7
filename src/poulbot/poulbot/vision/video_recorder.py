"""Video recordings with their timestamps: BGR frames to a video file through OpenCV (FFmpeg backend), and a
sidecar CSV with one row per frame, so that a recording replays with its original timing and stamps
(`poulbot.vision.camera_source.VideoFileSource` reads the sidecar; `read_recording` pairs them here). No ROS.

Codecs (what opencv-python-headless 5.1's FFmpeg writes here, measured on 1032x778 frames):
- "HFYU" (HuffYUV, the default): lossless, frames come back bit for bit; about 6 ms to write a frame, about
  1.3 MB per simulated arena frame (13 MB/s at 10 Hz). Chosen as the default: exact, so that a replay is the
  experiment's input again, and cheap enough to record at the camera rate on two cores.
- "FFV1": lossless too, about 20 % smaller, but about 45 ms per frame: for re-encoding offline, not live.
- "MJPG": lossy (JPEG per frame: about 2 grey levels of mean error, far more at sharp edges), about 20 kB per
  frame and 4 ms: for long sessions where storage matters more than exactness.
Containers: `.avi` or `.mkv`. The sidecar of `run.avi` is `run.timestamps.csv`:

    frame,stamp_ns,wall_ns
    0,1734090002100000000,1734090002101234567

`stamp_ns` is the image stamp (sim or ROS time, ns), `wall_ns` the system clock when the frame was written.
Each row is flushed as it is written: a killed recording keeps every row, and the video every frame the
writer had passed to the file (FFmpeg buffers the last few hundred kB). `read_sidecar` ignores a torn last
row; the readers pair frames with rows up to the shorter of the two, and drop the last decodable frame of a
cut recording (it may be torn: HuffYUV decodes a truncated frame without complaint).
"""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Iterator, TextIO

import cv2
import numpy as np

from poulbot.vision.camera_source import VideoFileSource

# The sidecar's names are importable from here too (the recorder's callers use them with it).
from poulbot.vision.sidecar import (  # noqa: F401
    SIDECAR_HEADER,
    SIDECAR_SUFFIX,
    Sidecar,
    SidecarError,
    free_path,
    read_sidecar,
    sidecar_path,
)

CODECS = {"HFYU": True, "FFV1": True, "MJPG": False}  # fourcc -> lossless
CONTAINERS = (".avi", ".mkv")


class RecorderError(RuntimeError):
    """A recording that cannot be written (bad codec or container, unwritable path, frame size change)."""


class VideoRecorder:
    """Writes BGR uint8 frames and their stamps. The video and the sidecar are created at the first frame
    (whose size fixes the recording's); `fps` is only the rate written in the container: the sidecar holds
    the real timing. Refuses to overwrite an existing recording (see `free_path`)."""

    def __init__(self, path: str | Path, codec: str = "HFYU", fps: float = 10.0):
        self.path = Path(path)
        if codec not in CODECS:
            raise RecorderError(f"codec {codec!r} is not one of {', '.join(CODECS)}")
        if self.path.suffix.lower() not in CONTAINERS:
            raise RecorderError(f"{self.path}: the container must be one of {', '.join(CONTAINERS)}")
        if not fps > 0:
            raise RecorderError(f"fps must be positive, got {fps}")
        self.codec, self.fps = codec, float(fps)
        self.lossless = CODECS[codec]
        self.sidecar = sidecar_path(self.path)
        self.frame_count = 0
        self.frame_size: tuple[int, int] | None = None  # (width, height)
        self._writer: cv2.VideoWriter | None = None
        self._rows: TextIO | None = None  # the sidecar

    def _open(self, width: int, height: int) -> None:
        for path in (self.path, self.sidecar):
            if path.exists():
                raise RecorderError(f"{path} exists: not overwriting a recording")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            rows = open(self.sidecar, "x", buffering=1)  # open until close()
        except OSError as error:
            raise RecorderError(f"cannot create {self.sidecar}: {error}") from None
        writer = cv2.VideoWriter(str(self.path), cv2.CAP_FFMPEG, cv2.VideoWriter.fourcc(*self.codec), self.fps,
                                 (width, height), True)
        if not writer.isOpened():
            rows.close()
            self.sidecar.unlink(missing_ok=True)
            raise RecorderError(f"OpenCV cannot write {self.codec} to {self.path}")
        self._writer, self._rows = writer, rows
        self.frame_size = (width, height)
        rows.write(SIDECAR_HEADER + "\n")
        rows.flush()

    def write(self, image: np.ndarray, stamp_ns: int, wall_ns: int | None = None) -> int:
        """Appends one frame; returns its index."""
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
            raise RecorderError(f"frames must be (H, W, 3) BGR uint8, got {image.dtype} {image.shape}")
        height, width = image.shape[:2]
        if self._writer is None:
            if self._rows is not None or self.frame_count:
                raise RecorderError(f"{self.path} is closed")
            self._open(width, height)
        elif self.frame_size is not None and (width, height) != self.frame_size:
            raise RecorderError(f"{self.path}: frame size {width}x{height} differs from the recording's "
                                f"{self.frame_size[0]}x{self.frame_size[1]}")
        writer, rows = self._writer, self._rows
        if writer is None or rows is None:  # _open sets both or raises
            raise RecorderError(f"{self.path} is closed")
        writer.write(np.ascontiguousarray(image))
        index = self.frame_count
        rows.write(f"{index},{int(stamp_ns)},{int(wall_ns if wall_ns is not None else time.time_ns())}\n")
        rows.flush()
        self.frame_count += 1
        return index

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        if self._rows is not None:
            self._rows.flush()
            os.fsync(self._rows.fileno())
            self._rows.close()

    def __enter__(self):
        return self

    def __exit__(self, *_exc) -> None:
        self.close()


def read_recording(path: str | Path) -> Iterator[tuple[np.ndarray, int]]:
    """(frame BGR uint8, stamp_ns) for each frame of a recording, paired by index with its sidecar, up to the
    shorter of the two."""
    path = Path(path)
    if not sidecar_path(path).is_file():
        raise SidecarError(f"{path} has no sidecar {sidecar_path(path).name}")
    with VideoFileSource(path) as source:
        for frame in source:
            yield frame.image, frame.timestamp_ns
