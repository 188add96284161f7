"""Tracking accuracy against a ground truth with motmetrics (CLEAR MOT and identity measures): MOTA, IDF1,
identity switches, with a distance gate on the floor (point targets, not boxes)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TrackingScore:
    frames: int
    mota: float
    idf1: float
    id_switches: int
    misses: int
    false_positives: int
    truth_objects: int

    def as_row(self) -> dict:
        return {"frames": self.frames, "MOTA": round(self.mota, 4), "IDF1": round(self.idf1, 4),
                "ID switches": self.id_switches, "misses": self.misses, "false positives": self.false_positives,
                "truth objects": self.truth_objects}


class TrackingEvaluation:
    """Feed frames with `add(truth_ids, truth_xy, track_ids, track_xy)`, then `score()`."""

    def __init__(self, gate_m: float = 0.05):
        import motmetrics

        self._mm = motmetrics
        self.gate_m = gate_m
        self.accumulator = motmetrics.MOTAccumulator(auto_id=True)
        self.frames = 0

    def add(self, truth_ids, truth_xy, track_ids, track_xy) -> None:
        truth_xy = np.asarray(truth_xy, dtype=float).reshape(-1, 2)
        track_xy = np.asarray(track_xy, dtype=float).reshape(-1, 2)
        distances = self._mm.distances.norm2squared_matrix(truth_xy, track_xy, max_d2=self.gate_m ** 2)
        # Numeric ids: motmetrics with pandas 3 needs them (PLATFORM.md).
        self.accumulator.update([int(i) for i in truth_ids], [int(i) for i in track_ids], distances)
        self.frames += 1

    def score(self) -> TrackingScore:
        metrics = self._mm.metrics.create().compute(
            self.accumulator, metrics=["mota", "idf1", "num_switches", "num_misses", "num_false_positives",
                                       "num_objects"], name="run")
        row = metrics.loc["run"]
        return TrackingScore(self.frames, float(row["mota"]), float(row["idf1"]), int(row["num_switches"]),
                             int(row["num_misses"]), int(row["num_false_positives"]), int(row["num_objects"]))
