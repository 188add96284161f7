"""The timestamps sidecar of a video recording (`run.avi` -> `run.timestamps.csv`): one row per frame,

    frame,stamp_ns,wall_ns
    0,1734090002100000000,1734090002101234567

what both the recorder (poulbot.vision.video_recorder, which writes it) and the video source
(poulbot.vision.camera_source, which replays a file with its stamps) need. No ROS."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

SIDECAR_SUFFIX = ".timestamps.csv"
SIDECAR_HEADER = "frame,stamp_ns,wall_ns"


class SidecarError(ValueError):
    """A sidecar file that is not a frame/timestamp table."""


def sidecar_path(video_path: str | Path) -> Path:
    """`run.avi` -> `run.timestamps.csv`."""
    video_path = Path(video_path)
    return video_path.with_name(video_path.stem + SIDECAR_SUFFIX)


def free_path(path: str | Path) -> Path:
    """`path` if neither it nor its sidecar exists, else the first free `stem_1.ext`, `stem_2.ext`, ..."""
    path = Path(path)
    candidate, number = path, 0
    while candidate.exists() or sidecar_path(candidate).exists():
        number += 1
        candidate = path.with_name(f"{path.stem}_{number}{path.suffix}")
    return candidate


@dataclass(frozen=True)
class Sidecar:
    frame: np.ndarray  # int64 frame indices, 0, 1, 2, ...
    stamp_ns: np.ndarray  # int64 image stamps
    wall_ns: np.ndarray  # int64 system time when written

    def __len__(self) -> int:
        return len(self.frame)


def read_sidecar(path: str | Path) -> Sidecar:
    """The rows of a sidecar. A torn last row (a killed recording) is dropped; any other bad row is an error."""
    path = Path(path)
    lines = path.read_text().splitlines()
    if not lines or lines[0].strip() != SIDECAR_HEADER:
        raise SidecarError(f"{path}: the first line must be '{SIDECAR_HEADER}'")
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        try:
            values = [int(field) for field in line.split(",")]
            if len(values) != 3:
                raise ValueError(line)
        except ValueError:
            if number == len(lines):
                break  # torn last row
            raise SidecarError(f"{path}:{number}: expected three integers, got {line!r}") from None
        rows.append(values)
    table = np.array(rows, dtype=np.int64).reshape(-1, 3)
    if not np.array_equal(table[:, 0], np.arange(len(table))):
        raise SidecarError(f"{path}: frame indices must count 0, 1, 2, ...")
    return Sidecar(table[:, 0], table[:, 1], table[:, 2])
