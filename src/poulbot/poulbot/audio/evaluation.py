"""Scoring detections against the simulation's truth. Calls that overlap in time (within `merge_gap_s`, which
covers the arrival-time spread across the array) are heard as one sound and form one truth event; a detection
matches a truth event it overlaps, once: the second piece of a split call counts as a false detection.
Precision = matched detections / detections, recall = matched truth events / truth events; the call type is
scored on events made of a single call."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from poulbot.audio.detection import CallEvent
from poulbot.audio.simulation import EmittedCall


@dataclass
class DetectionScore:
    truth_events: int
    detections: int
    matched_detections: int
    matched_events: int
    typed_events: int
    correctly_typed: int
    onset_errors_s: np.ndarray

    @property
    def precision(self) -> float:
        return self.matched_detections / self.detections if self.detections else 1.0

    @property
    def recall(self) -> float:
        return self.matched_events / self.truth_events if self.truth_events else 1.0

    @property
    def type_accuracy(self) -> float:
        return self.correctly_typed / self.typed_events if self.typed_events else 1.0


def truth_events(calls: list[EmittedCall], merge_gap_s: float = 0.015) -> list[tuple[float, float, list]]:
    events: list[tuple[float, float, list]] = []
    for call in sorted(calls, key=lambda c: c.start_s):
        end = call.start_s + call.duration_s
        if events and call.start_s <= events[-1][1] + merge_gap_s:
            start, last_end, members = events[-1]
            events[-1] = (start, max(last_end, end), members + [call])
        else:
            events.append((call.start_s, end, [call]))
    return events


def score_detections(detections: list[CallEvent], calls: list[EmittedCall], sample_rate_hz: int,
                     merge_gap_s: float = 0.015, first_arrival_s: float = 0.0) -> DetectionScore:
    """`first_arrival_s`: a typical propagation delay to the nearest microphone, added to truth times."""
    events = truth_events(calls, merge_gap_s)
    starts = np.array([e[0] for e in events]) + first_arrival_s
    ends = np.array([e[1] for e in events]) + first_arrival_s + 0.015
    matched_events = np.zeros(len(events), bool)
    matched_detections = 0
    typed = correct = 0
    onset_errors = []
    for d in detections:
        t0, t1 = d.start_index / sample_rate_hz, d.end_index / sample_rate_hz
        overlap = np.flatnonzero((starts < t1) & (ends > t0))
        if len(overlap) == 0:
            continue
        k = overlap[np.argmin(np.abs(starts[overlap] - t0))]
        if not matched_events[k]:   # a second detection of the same event (a split call) is a false one
            matched_detections += 1
            matched_events[k] = True
            onset_errors.append(t0 - starts[k])
            if len(events[k][2]) == 1:
                typed += 1
                correct += int(d.call_type == events[k][2][0].call_type)
    return DetectionScore(len(events), len(detections), matched_detections, int(matched_events.sum()), typed,
                          correct, np.array(onset_errors))
