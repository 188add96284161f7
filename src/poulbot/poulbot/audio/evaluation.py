"""Scoring detections against the simulation's truth. Calls that overlap in time (within `merge_gap_s`, which
covers the arrival-time spread across the array) may be heard as one sound: together they form one truth event.
A detection is true if it overlaps a call not yet matched (so overlapping calls told apart are all true, and
the second piece of a split call is false). Precision = true detections / detections; recall = truth events
with a matched call / truth events; the call type is scored on events made of a single call."""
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


def _members(calls: list[EmittedCall], merge_gap_s: float, first_arrival_s: float):
    """The truth events, their member calls as (event index, call), and the members' arrival windows."""
    events = truth_events(calls, merge_gap_s)
    members = [(k, call) for k, event in enumerate(events) for call in event[2]]
    starts = np.array([c.start_s for _, c in members]) + first_arrival_s
    ends = starts + np.array([c.duration_s for _, c in members]) + 0.015
    return events, members, starts, ends


def _match(detections: list[CallEvent], starts: np.ndarray, ends: np.ndarray, sample_rate_hz: int) -> list:
    """Per detection, the member it matches (the free one overlapping it with the nearest onset) or None."""
    used = np.zeros(len(starts), bool)
    matches: list[int | None] = []
    for d in detections:
        t0, t1 = d.start_index / sample_rate_hz, d.end_index / sample_rate_hz
        free = np.flatnonzero((starts < t1) & (ends > t0) & ~used)
        if len(free) == 0:      # nothing (left) there: a false detection, or a second piece of one call
            matches.append(None)
            continue
        m = int(free[np.argmin(np.abs(starts[free] - t0))])
        used[m] = True
        matches.append(m)
    return matches


def matched_calls(detections: list[CallEvent], calls: list[EmittedCall], sample_rate_hz: int,
                  merge_gap_s: float = 0.015, first_arrival_s: float = 0.0) -> list[EmittedCall | None]:
    """Per detection, the emitted call it was matched to by `score_detections`' rule, or None (false)."""
    _, members, starts, ends = _members(calls, merge_gap_s, first_arrival_s)
    return [None if m is None else members[m][1] for m in _match(detections, starts, ends, sample_rate_hz)]


def score_detections(detections: list[CallEvent], calls: list[EmittedCall], sample_rate_hz: int,
                     merge_gap_s: float = 0.015, first_arrival_s: float = 0.0) -> DetectionScore:
    """`first_arrival_s`: a typical propagation delay to the nearest microphone, added to truth times."""
    events, members, starts, ends = _members(calls, merge_gap_s, first_arrival_s)
    matched_events = np.zeros(len(events), bool)
    matched_detections = typed = correct = 0
    onset_errors = []
    for d, m in zip(detections, _match(detections, starts, ends, sample_rate_hz)):
        if m is None:
            continue
        matched_detections += 1
        k = members[m][0]
        if not matched_events[k]:
            matched_events[k] = True
            onset_errors.append(d.start_index / sample_rate_hz - starts[m])
            if len(events[k][2]) == 1:
                typed += 1
                correct += int(d.call_type == events[k][2][0].call_type)
    return DetectionScore(len(events), len(detections), matched_detections, int(matched_events.sum()), typed,
                          correct, np.array(onset_errors))
