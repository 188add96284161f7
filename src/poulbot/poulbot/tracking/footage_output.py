"""What `poulbot track VIDEO` writes: the tracks as CSV, a contact sheet (frames spread over the clip with the
tracks drawn: ids labelled, short trails), optionally the whole clip with the tracks drawn as a video, and a
progress bar on stderr.

tracks.csv: one row per track per frame, `frame, time_s, id, x_px, y_px[, x_m, y_m], status`; x_m and y_m
(arena metres) only when the footage is calibrated; status is tentative (not yet confirmed), confirmed,
coasting (unseen, predicted) or lost (the last row of a track, the frame it is given up).
"""
from __future__ import annotations

import csv
from collections import defaultdict, deque
from pathlib import Path

import numpy as np

from poulbot.tracking.footage_tracking import FootageRun, TrackedFrame

CSV_COLUMNS = ("frame", "time_s", "id", "x_px", "y_px", "x_m", "y_m", "status")
SHEET_FRAMES = 12
SHEET_COLUMNS = 4
SHEET_TILE_WIDTH_PX = 480  # each frame of the sheet is scaled to this width


class TracksCsv:
    """tracks.csv written frame by frame (`add`), so that a long recording is not held in memory."""

    def __init__(self, path: str | Path, calibrated: bool):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.calibrated = calibrated
        self._handle = self.path.open("w", newline="")
        self._writer = csv.writer(self._handle)
        self._writer.writerow([c for c in CSV_COLUMNS if calibrated or c not in ("x_m", "y_m")])

    def add(self, frame: TrackedFrame) -> None:
        for t in frame.tracks:
            row = [frame.frame, f"{frame.time_s:.6f}", t.track_id, f"{t.x_px:.2f}", f"{t.y_px:.2f}"]
            if self.calibrated:
                row += [f"{t.x_m:.5f}", f"{t.y_m:.5f}"]
            self._writer.writerow(row + [t.status])

    def close(self) -> Path:
        self._handle.close()
        return self.path


def write_tracks_csv(run: FootageRun, path: str | Path) -> Path:
    """tracks.csv of a footage run whose frames were kept (columns above; x_m, y_m only when calibrated)."""
    table = TracksCsv(path, run.calibrated)
    try:
        for frame in run.frames:
            table.add(frame)
    finally:
        table.close()
    return table.path


def track_colour(track_id: int) -> tuple[int, int, int]:
    """A BGR colour per id, far apart for consecutive ids (golden-angle hues)."""
    import cv2

    hue = int((track_id * 137.508) % 180)
    b, g, r = (int(v) for v in cv2.cvtColor(np.array([[[hue, 220, 255]]], np.uint8), cv2.COLOR_HSV2BGR)[0, 0])
    return b, g, r


class TrackDrawing:
    """Draws each frame's tracks with a trail of their last `trail_frames` positions; fed every frame in order."""

    def __init__(self, trail_frames: int):
        self.trails: dict[int, deque] = defaultdict(lambda: deque(maxlen=max(1, trail_frames)))

    def draw(self, image: np.ndarray, tracked: TrackedFrame) -> np.ndarray:
        import cv2

        shown = image.copy()
        scale = max(1.0, image.shape[1] / 640)
        present = {t.track_id for t in tracked.tracks if t.status != "lost"}
        for track_id in list(self.trails):
            if track_id not in present:
                del self.trails[track_id]
        for t in tracked.tracks:
            if t.status == "lost":
                continue
            trail = self.trails[t.track_id]
            trail.append((t.x_px, t.y_px))
            colour = track_colour(t.track_id)
            points = np.round(np.array(trail)).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(shown, [points], False, colour, max(1, int(scale)), cv2.LINE_AA)
            centre = (int(round(t.x_px)), int(round(t.y_px)))
            thickness = -1 if t.status == "confirmed" else max(1, int(scale))  # hollow: tentative or coasting
            cv2.circle(shown, centre, int(4 * scale), colour, thickness, cv2.LINE_AA)
            cv2.putText(shown, str(t.track_id), (centre[0] + int(5 * scale), centre[1] - int(5 * scale)),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale, colour, max(1, int(scale)), cv2.LINE_AA)
        return shown


def sheet_frame_indices(frame_count: int, frames: int = SHEET_FRAMES) -> list[int]:
    """`frames` indices spread evenly from the first frame to the last."""
    return sorted({int(round(v)) for v in np.linspace(0, max(frame_count - 1, 0), min(frames, max(frame_count, 1)))})


class ContactSheet:
    """Keeps the drawn frames at `indices` (fed every frame) and writes them as one grid image, each labelled
    with its frame number, time and track count."""

    def __init__(self, indices: list[int]):
        self.indices = set(indices)
        self.tiles: list[np.ndarray] = []
        self.last: tuple[np.ndarray, TrackedFrame] | None = None

    def add(self, drawn: np.ndarray, tracked: TrackedFrame) -> None:
        self.last = (drawn, tracked)
        if tracked.frame in self.indices:
            self.tiles.append(self._tile(drawn, tracked))
            self.indices.discard(tracked.frame)

    @staticmethod
    def _tile(drawn: np.ndarray, tracked: TrackedFrame) -> np.ndarray:
        import cv2

        height = int(round(drawn.shape[0] * SHEET_TILE_WIDTH_PX / drawn.shape[1]))
        tile = cv2.resize(drawn, (SHEET_TILE_WIDTH_PX, height), interpolation=cv2.INTER_AREA)
        confirmed = sum(1 for t in tracked.tracks if t.status == "confirmed")
        label = f"frame {tracked.frame}  {tracked.time_s:.2f} s  {confirmed} confirmed"
        cv2.rectangle(tile, (0, 0), (SHEET_TILE_WIDTH_PX, 22), (0, 0, 0), -1)
        cv2.putText(tile, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        return tile

    def write(self, path: str | Path) -> Path:
        import cv2

        if self.indices and self.last is not None and not self.tiles:
            self.tiles.append(self._tile(*self.last))  # a video shorter than its container said
        if not self.tiles:
            raise ValueError("no frame was tracked: nothing to put on the contact sheet")
        columns = min(SHEET_COLUMNS, len(self.tiles))
        blank = np.zeros_like(self.tiles[0])
        rows = [self.tiles[i:i + columns] for i in range(0, len(self.tiles), columns)]
        rows[-1] = rows[-1] + [blank] * (columns - len(rows[-1]))
        sheet = np.vstack([np.hstack(row) for row in rows])
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(path), sheet):
            raise OSError(f"cannot write {path}")
        return path


class OverlayVideo:
    """The frames with their tracks drawn, as a video (MJPG in .avi, mp4v in .mp4)."""

    def __init__(self, path: str | Path, fps: float, width_px: int, height_px: int):
        import cv2

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fourcc = cv2.VideoWriter.fourcc(*("mp4v" if self.path.suffix.lower() == ".mp4" else "MJPG"))
        self.writer = cv2.VideoWriter(str(self.path), fourcc, float(fps), (int(width_px), int(height_px)))
        if not self.writer.isOpened():
            raise OSError(f"cannot write the overlay video {self.path} (no encoder for it here: try a .avi name)")

    def add(self, drawn: np.ndarray) -> None:
        self.writer.write(drawn)

    def close(self) -> None:
        self.writer.release()


RUN_FILE = "run.yaml"


def write_run_file(path: str | Path, source: str | Path, fps: float | None) -> Path:
    """OUT/run.yaml: the footage a run tracked, by its absolute path (and the frame rate given for an image
    folder), so that `poulbot review OUT/` opens it from any folder."""
    import yaml

    path = Path(path)
    document = {"source": str(Path(source).resolve()), "fps": fps, "written_by": "poulbot track"}
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def read_run_file(path: str | Path) -> dict:
    """The run file's mapping ({} when the folder has none: older runs name the footage in settings.yaml)."""
    import yaml

    path = Path(path)
    if not path.is_file():
        return {}
    document = yaml.safe_load(path.read_text())
    return document if isinstance(document, dict) else {}
