"""Matching a re-tracking's identities to the live tracks recorded in the same bag (Hungarian assignment over
the frames both have), so that a correction made on a live id lands on the chick it was made for, and so that
the re-tracked table carries the live ids.

Frames are keyed by their stamp in whole microseconds (the tracker's output carries its input's header, so a
live frame and its re-tracked twin have the same key)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment


def stamp_key(time_s: float) -> int:
    return int(round(time_s * 1e6))


@dataclass
class TrackTable:
    """Per frame key, {track id: (x, y)}, with the frames' times in order."""
    frames: dict[int, dict[int, np.ndarray]] = field(default_factory=dict)
    answers: dict[int, int] = field(default_factory=dict)  # per frame key, how many times it was added

    def add(self, time_s: float, positions: dict[int, np.ndarray]) -> None:
        key = stamp_key(time_s)
        self.frames[key] = positions
        self.answers[key] = self.answers.get(key, 0) + 1

    def ids(self) -> set[int]:
        return {i for frame in self.frames.values() for i in frame}

    def ids_at(self, time_s: float) -> set[int]:
        """The ids of the last frame at or before `time_s`."""
        keys = [k for k in self.frames if k <= stamp_key(time_s)]
        return set(self.frames[max(keys)]) if keys else set()

    def copy(self) -> TrackTable:
        return TrackTable({k: dict(v) for k, v in self.frames.items()}, dict(self.answers))

    def apply(self, action: str, from_s: float, track_id: int, other_track_id: int = -1) -> None:
        """A correction as a table sees it: a swap exchanges the two ids from `from_s` on, a delete drops the
        track from then on; a move changes no identity."""
        start = stamp_key(from_s)
        for key, frame in self.frames.items():
            if key < start:
                continue
            if action == "swap":
                a, b = frame.pop(track_id, None), frame.pop(other_track_id, None)
                if a is not None:
                    frame[other_track_id] = a
                if b is not None:
                    frame[track_id] = b
            elif action == "delete":
                frame.pop(track_id, None)


def co_present(retracked: TrackTable, reference: TrackTable, start_s: float, end_s: float):
    """Per (reference id, re-tracked id) present in the same frames of [start_s, end_s): their distances."""
    lo = stamp_key(start_s) if np.isfinite(start_s) else -np.inf
    hi = stamp_key(end_s) if np.isfinite(end_s) else np.inf
    distances: dict[tuple[int, int], list[float]] = {}
    for key, ours in retracked.frames.items():
        theirs = reference.frames.get(key)
        if theirs is None or not lo <= key < hi:
            continue
        for ref_id, ref_xy in theirs.items():
            for our_id, our_xy in ours.items():
                distances.setdefault((ref_id, our_id), []).append(float(np.linalg.norm(ref_xy - our_xy)))
    return distances


def _assign(distances: dict[tuple[int, int], list[float]], cost_of, accept) -> dict[int, int]:
    """Reference id -> re-tracked id, one to one, minimising the summed cost; pairs not accepted are dropped."""
    if not distances:
        return {}
    ref_ids = sorted({r for r, _ in distances})
    our_ids = sorted({o for _, o in distances})
    unmatched = 1e9
    cost = np.full((len(ref_ids), len(our_ids)), unmatched)
    for (r, o), values in distances.items():
        cost[ref_ids.index(r), our_ids.index(o)] = cost_of(np.asarray(values))
    rows, cols = linear_sum_assignment(cost)
    return {ref_ids[r]: our_ids[c] for r, c in zip(rows, cols)
            if cost[r, c] < unmatched and accept(np.asarray(distances[(ref_ids[r], our_ids[c])]))}


def match_window(retracked: TrackTable, reference: TrackTable, start_s: float, end_s: float,
                 max_distance_m: float) -> dict[int, int]:
    """Reference id -> re-tracked id over the frames of [start_s, end_s): the assignment of least mean
    distance, a pair kept when its mean distance is within `max_distance_m`."""
    return _assign(co_present(retracked, reference, start_s, end_s), lambda d: float(np.mean(d)),
                   lambda d: float(np.mean(d)) <= max_distance_m)


def match_whole(retracked: TrackTable, reference: TrackTable, max_distance_m: float) -> dict[int, int]:
    """Reference id -> re-tracked id over every frame: the assignment with the most frames where the two are
    within `max_distance_m` of each other (a pair with none is not kept)."""
    return _assign(co_present(retracked, reference, -np.inf, np.inf),
                   lambda d: -float(np.sum(d <= max_distance_m)) + 1e-6 * float(np.mean(d)),
                   lambda d: bool(np.any(d <= max_distance_m)))


def relabelling(retracked_ids: set[int], matched: dict[int, int], reference_ids: set[int]) -> dict[int, int]:
    """Re-tracked id -> the id to write: its matched reference id, else a new one above every reference id."""
    ours_to_ref = {ours: ref for ref, ours in matched.items()}
    next_id = max(reference_ids | set(ours_to_ref.values()), default=-1) + 1
    out = {}
    for ours in sorted(retracked_ids):
        if ours in ours_to_ref:
            out[ours] = ours_to_ref[ours]
        else:
            out[ours], next_id = next_id, next_id + 1
    return out
