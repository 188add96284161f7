"""The moments of a recording worth checking, ranked: where identities are most likely wrong.

- born / lost: a track that starts after the first frame or ends before the last (an animal found or given up,
  or a track on a speck); score 1;
- close: two tracks nearer than one body length (a crossing, where the tracker may hand identities over); one
  moment per contact, at its closest frame; score 1 + 2 (1 - closest / body length), so a full overlap ranks first;
- near the robot: the same with a robot's position, when the source has robots;
- jump: a track moving more than a body length between consecutive frames (faster than an animal, or a
  track that jumped to another animal); score the step in body lengths;
- low confidence: a track's confidence (when the table has it) under `low_confidence`; score 1 + (threshold -
  lowest) / threshold, one moment per stretch.
Positions and the body length are in the table's unit (metres when calibrated, else pixels)."""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from poulbot.review.tracks import TracksTable


@dataclass
class Moment:
    time_s: float
    frame: int
    ids: list[int]
    reason: str  # born, lost, close, near robot, jump, low confidence
    score: float
    detail: str

    def as_dict(self) -> dict:
        return asdict(self)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index ranges where `mask` is true."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def births_and_losses(table: TracksTable) -> list[Moment]:
    first_frame, last_frame = int(table.frame.min()), int(table.frame.max())
    moments = []
    for track_id in table.ids():
        rows = np.flatnonzero(table.track_id == track_id)
        start, end = rows[np.argmin(table.frame[rows])], rows[np.argmax(table.frame[rows])]
        if table.frame[start] > first_frame:
            moments.append(Moment(float(table.time_s[start]), int(table.frame[start]), [track_id], "born", 1.0,
                                  f"track {track_id} starts"))
        if table.frame[end] < last_frame or table.status[end] == "lost":
            moments.append(Moment(float(table.time_s[end]), int(table.frame[end]), [track_id], "lost", 1.0,
                                  f"track {track_id} ends ({table.status[end]})"))
    return moments


def _track_series(table: TracksTable, frames: np.ndarray) -> dict[int, np.ndarray]:
    """Per track, its (F, 2) positions on `frames` (NaN where absent or lost)."""
    index = {int(f): k for k, f in enumerate(frames)}
    shown = table.status != "lost"
    positions = table.positions()
    series = {}
    for track_id in table.ids():
        rows = np.flatnonzero((table.track_id == track_id) & shown)
        grid = np.full((len(frames), 2), np.nan)
        grid[[index[int(f)] for f in table.frame[rows]]] = positions[rows]
        series[track_id] = grid
    return series


def robot_series(frames: np.ndarray, robots: dict[int, np.ndarray]) -> np.ndarray:
    """(F, R, 2) robot positions on `frames` from {frame: (r, 2)}, NaN where unseen."""
    count = max((len(r) for r in robots.values()), default=0)
    grid = np.full((len(frames), count, 2), np.nan)
    for k, frame in enumerate(frames):
        seen = robots.get(int(frame), np.zeros((0, 2)))
        grid[k, :len(seen)] = seen
    return grid


def close_pairs(table: TracksTable, body_length: float, robots: dict[int, np.ndarray] | None = None) -> list[Moment]:
    """Contacts between two tracks, and between a track and a robot ({frame: (R, 2) positions}), nearer than one
    body length."""
    frames, first = np.unique(table.frame, return_index=True)
    times = table.time_s[first]
    series = _track_series(table, frames)
    robot_xy = robot_series(frames, robots) if robots else None  # (F, R, 2)
    ids = sorted(series)
    pairs = [((a, b), np.linalg.norm(series[a] - series[b], axis=1), "close")
             for i, a in enumerate(ids) for b in ids[i + 1:]]
    if robot_xy is not None:
        pairs += [((a, -1 - r), np.linalg.norm(series[a] - robot_xy[:, r], axis=1), "near robot")
                  for a in ids for r in range(robot_xy.shape[1])]
    moments = []
    for (a, b), distance, reason in pairs:
        near = np.nan_to_num(distance, nan=np.inf) < body_length
        for start, stop in _runs(near):
            k = start + int(np.argmin(distance[start:stop]))
            closest = float(distance[k])
            named = [a, b] if b >= 0 else [a]
            who = f"tracks {a} and {b}" if b >= 0 else f"track {a} and robot {-1 - b}"
            moments.append(Moment(float(times[k]), int(frames[k]), named, reason,
                                  1.0 + 2.0 * (1.0 - closest / body_length),
                                  f"{who} {closest:.3g} apart ({closest / body_length:.2f} body lengths), "
                                  f"{stop - start} frames"))
    return moments


def jumps(table: TracksTable, body_length: float) -> list[Moment]:
    moments = []
    positions = table.positions()
    for track_id in table.ids():
        rows = np.flatnonzero((table.track_id == track_id) & (table.status != "lost"))
        rows = rows[np.argsort(table.frame[rows])]
        consecutive = np.diff(table.frame[rows]) == 1
        steps = np.linalg.norm(np.diff(positions[rows], axis=0), axis=1)
        for k in np.flatnonzero(consecutive & (steps > body_length)):
            row = rows[k + 1]
            moments.append(Moment(float(table.time_s[row]), int(table.frame[row]), [track_id], "jump",
                                  float(steps[k] / body_length),
                                  f"track {track_id} moved {steps[k] / body_length:.1f} body lengths in one frame"))
    return moments


def low_confidence(table: TracksTable, threshold: float) -> list[Moment]:
    if not table.has_confidence:
        return []
    moments = []
    for track_id in table.ids():
        rows = np.flatnonzero(table.track_id == track_id)
        rows = rows[np.argsort(table.frame[rows])]
        confidence = table.confidence[rows]
        for start, stop in _runs(confidence < threshold):
            k = rows[start + int(np.argmin(confidence[start:stop]))]
            lowest = float(table.confidence[k])
            moments.append(Moment(float(table.time_s[k]), int(table.frame[k]), [track_id], "low confidence",
                                  1.0 + (threshold - lowest) / threshold,
                                  f"track {track_id} confidence {lowest:.2f} for {stop - start} frames"))
    return moments


def find_moments(table: TracksTable, body_length: float, low_confidence_below: float = 0.5,
                 robots: dict[int, np.ndarray] | None = None) -> list[Moment]:
    """Every moment to check, the highest score first (then the earliest)."""
    if not (np.isfinite(body_length) and body_length > 0):
        raise ValueError(f"body length {body_length!r}: give one animal's length in the table's unit (> 0)")
    if len(table) == 0:
        return []
    moments = [*births_and_losses(table), *close_pairs(table, body_length, robots), *jumps(table, body_length),
               *low_confidence(table, low_confidence_below)]
    return sorted(moments, key=lambda m: (-m.score, m.time_s))
