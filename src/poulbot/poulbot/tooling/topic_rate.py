"""Message rate over a sliding window of receive times, reported as `ros2 topic hz` reports it."""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class RateStatistics:
    rate_hz: float
    min_s: float
    max_s: float
    std_dev_s: float
    window: int  # receive times in the window (one more than the intervals)

    def report(self) -> str:
        return (f"average rate: {self.rate_hz:.3f}\n\tmin: {self.min_s:.3f}s max: {self.max_s:.3f}s "
                f"std dev: {self.std_dev_s:.5f}s window: {self.window}")


class RateWindow:
    def __init__(self, window: int = 10000):
        if window < 2:
            raise ValueError(f"the window must hold at least 2 messages, got {window}")
        self.times: deque[float] = deque(maxlen=window)
        self.received = 0

    def add(self, time_s: float) -> None:
        self.times.append(time_s)
        self.received += 1

    def statistics(self) -> RateStatistics | None:
        """None until two messages have arrived."""
        if len(self.times) < 2:
            return None
        times = list(self.times)
        intervals = [b - a for a, b in zip(times, times[1:])]
        mean = sum(intervals) / len(intervals)
        std_dev = math.sqrt(sum((d - mean) ** 2 for d in intervals) / len(intervals))
        rate = 1.0 / mean if mean > 0 else math.inf
        return RateStatistics(rate, min(intervals), max(intervals), std_dev, len(times))
