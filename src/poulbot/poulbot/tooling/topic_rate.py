"""Statistics of a topic over a sliding window of messages, reported as ros2 reports them: the rate of receive
times (`topic hz`), the bandwidth and message sizes (`topic bw`), the delay from header stamps (`topic delay`)."""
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


class SlidingWindow:
    """The last `window` samples of a topic (at least `minimum`), and how many arrived in all."""

    minimum = 1

    def __init__(self, window: int):
        if window < self.minimum:
            raise ValueError(f"the window must hold at least {self.minimum} messages, got {window}")
        self.samples: deque = deque(maxlen=window)
        self.received = 0

    def add(self, *sample) -> None:
        self.samples.append(sample[0] if len(sample) == 1 else sample)
        self.received += 1


class RateWindow(SlidingWindow):
    """Receive times (seconds): `topic hz`'s statistics."""

    minimum = 2

    def __init__(self, window: int = 10000):
        super().__init__(window)

    def statistics(self) -> RateStatistics | None:
        """None until two messages have arrived."""
        if len(self.samples) < 2:
            return None
        times = list(self.samples)
        intervals = [b - a for a, b in zip(times, times[1:])]
        mean, std_dev = _mean_and_std_dev(intervals)
        rate = 1.0 / mean if mean > 0 else math.inf
        return RateStatistics(rate, min(intervals), max(intervals), std_dev, len(times))


def _mean_and_std_dev(values: list[float]) -> tuple[float, float]:
    mean = sum(values) / len(values)
    return mean, math.sqrt(sum((v - mean) ** 2 for v in values) / len(values))


def bytes_text(count: float) -> str:
    """ros2's sizes: B, KB, MB (powers of 1000), two decimals above bytes."""
    if count < 1000:
        return f"{count:.0f} B"
    if count < 1000 ** 2:
        return f"{count / 1000:.2f} KB"
    return f"{count / 1000 ** 2:.2f} MB"


class BandwidthWindow(SlidingWindow):
    """(receive time in seconds, size in bytes) per message: `topic bw`'s report."""

    def __init__(self, window: int = 100):
        super().__init__(window)

    def report(self, now_s: float) -> str | None:
        """Bytes per second from the window's first message until `now_s` (on the same clock); None before one."""
        if not self.samples or now_s <= self.samples[0][0]:
            return None
        sizes = [size for _, size in self.samples]
        rate = sum(sizes) / (now_s - self.samples[0][0])
        return (f"{bytes_text(rate)}/s from {len(sizes)} messages\n\tMessage size mean: "
                f"{bytes_text(sum(sizes) / len(sizes))} min: {bytes_text(min(sizes))} max: {bytes_text(max(sizes))}")


class DelayWindow(SlidingWindow):
    """Delays (receive time minus header stamp, seconds): `topic delay`'s report."""

    def __init__(self, window: int = 10000):
        super().__init__(window)

    def report(self) -> str | None:
        if not self.samples:
            return None
        delays = list(self.samples)
        mean, std_dev = _mean_and_std_dev(delays)
        return (f"average delay: {mean:.3f}\n\tmin: {min(delays):.3f}s max: {max(delays):.3f}s "
                f"std dev: {std_dev:.5f}s window: {len(delays)}")
