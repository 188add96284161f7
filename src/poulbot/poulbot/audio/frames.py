"""Fixed-size multichannel audio blocks and the checks every block goes through before use: the channel count
the array has, no lost samples (a gap in the running sample counter), no clipping. A bad block is reported and
counted; the stream goes on.

Samples are float32, shape (samples, channels), full scale = 1. A block's `first_sample_index` counts samples
since capture start, so that a gap says exactly how much was lost and time is `start + index / rate`."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

CLIP_LEVEL = 0.999  # |sample| at or above this is taken as clipped (float full scale 1; int16 32767 -> 0.99997)


class AudioInputError(ValueError):
    """A block that cannot be used as it is (wrong shape or channel count); the message says what to fix."""


@dataclass
class AudioBlock:
    samples: np.ndarray                 # (n, channels) float32
    sample_rate_hz: int
    first_sample_index: int
    stamp_ns: int = 0                   # time of the first sample
    microphone_positions_m: np.ndarray | None = None   # (channels, 3) arena frame

    @property
    def channel_count(self) -> int:
        return int(self.samples.shape[1])

    @property
    def end_sample_index(self) -> int:
        return self.first_sample_index + len(self.samples)


@dataclass
class BlockReport:
    ok: bool                            # usable (possibly clipped)
    problem: str = ""                   # why it was refused, or what is wrong with it
    dropped_samples: int = 0            # samples lost before this block
    clipped_channels: tuple[int, ...] = ()


@dataclass
class StreamHealth:
    """What the checks have seen so far: counts for the log and the status."""

    blocks: int = 0
    refused_blocks: int = 0
    dropped_samples: int = 0
    gaps: int = 0
    clipped_blocks: int = 0
    out_of_order_blocks: int = 0
    last_problem: str = ""


@dataclass
class BlockChecker:
    """Checks blocks of one stream in arrival order. Refused: a wrong channel count or shape, non-finite samples,
    a block that starts before the previous one ended (replayed or reordered). Reported and kept: a gap (lost
    samples) and clipping."""

    channel_count: int
    sample_rate_hz: int
    health: StreamHealth = field(default_factory=StreamHealth)
    next_index: int | None = None

    def check(self, block: AudioBlock) -> BlockReport:
        h = self.health
        h.blocks += 1
        samples = block.samples
        problem = ""
        if samples.ndim != 2:
            problem = f"samples must be (samples, channels), got shape {samples.shape}"
        elif samples.shape[1] != self.channel_count:
            problem = (f"{samples.shape[1]} channels where the array has {self.channel_count}: check the device's "
                       f"channel count or the microphone_positions parameter")
        elif block.sample_rate_hz != self.sample_rate_hz:
            problem = f"sample rate {block.sample_rate_hz} Hz where the stream runs at {self.sample_rate_hz} Hz"
        elif not np.all(np.isfinite(samples)):
            problem = "non-finite samples (NaN or inf)"
        elif self.next_index is not None and block.first_sample_index < self.next_index:
            h.out_of_order_blocks += 1
            problem = (f"block starts at sample {block.first_sample_index}, before the previous one ended "
                       f"({self.next_index}): replayed or out of order")
        if problem:
            h.refused_blocks += 1
            h.last_problem = problem
            return BlockReport(False, problem)
        dropped = 0 if self.next_index is None else block.first_sample_index - self.next_index
        if dropped:
            h.gaps += 1
            h.dropped_samples += dropped
        self.next_index = block.end_sample_index
        clipped = tuple(int(c) for c in np.flatnonzero(np.max(np.abs(samples), axis=0) >= CLIP_LEVEL))
        notes = []
        if dropped:
            notes.append(f"{dropped} samples ({dropped / self.sample_rate_hz * 1e3:.1f} ms) lost before this block")
        if clipped:
            h.clipped_blocks += 1
            notes.append(f"clipped on channel(s) {', '.join(map(str, clipped))}: lower the input gain")
        if notes:
            h.last_problem = "; ".join(notes)
        return BlockReport(True, "; ".join(notes), dropped, clipped)


class Framer:
    """Cuts a stream of chunks of any length into blocks of exactly `block_size` samples."""

    def __init__(self, block_size: int, channel_count: int, first_sample_index: int = 0):
        if block_size <= 0 or channel_count <= 0:
            raise ValueError("block_size and channel_count must be positive")
        self.block_size, self.channel_count = int(block_size), int(channel_count)
        self._pending = np.zeros((0, channel_count), np.float32)
        self.next_index = int(first_sample_index)   # index of the first pending sample

    def push(self, chunk: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """(first_sample_index, samples) of every complete block the chunk completes."""
        chunk = np.asarray(chunk, dtype=np.float32)
        if chunk.ndim != 2 or chunk.shape[1] != self.channel_count:
            raise AudioInputError(f"chunk of shape {chunk.shape}, expected (n, {self.channel_count})")
        data = np.concatenate([self._pending, chunk]) if len(self._pending) else chunk
        count = len(data) // self.block_size
        blocks = [(self.next_index + i * self.block_size, data[i * self.block_size:(i + 1) * self.block_size])
                  for i in range(count)]
        self._pending = data[count * self.block_size:].copy()
        self.next_index += count * self.block_size
        return blocks

    def skip(self, samples: int) -> None:
        """Samples lost at the source (an input overflow): the pending part is dropped and the counter moves on,
        so that the next block carries the gap."""
        self.next_index += len(self._pending) + int(samples)
        self._pending = self._pending[:0]


class AudioHistory:
    """The last `capacity` samples of a stream, addressed by absolute sample index; lost samples read as 0."""

    def __init__(self, capacity_samples: int, channel_count: int):
        self.capacity = int(capacity_samples)
        self.buffer = np.zeros((self.capacity, channel_count), np.float32)
        self.end_index = 0     # one past the newest sample written

    def write(self, first_index: int, samples: np.ndarray) -> None:
        if first_index > self.end_index:           # a gap: silence over the lost samples
            gap_start = max(self.end_index, first_index - self.capacity)
            self._put(gap_start, np.zeros((first_index - gap_start, self.buffer.shape[1]), np.float32))
        self._put(first_index, samples)
        self.end_index = max(self.end_index, first_index + len(samples))

    def _put(self, start: int, samples: np.ndarray) -> None:
        if len(samples) > self.capacity:
            start, samples = start + len(samples) - self.capacity, samples[-self.capacity:]
        self.buffer[(start + np.arange(len(samples))) % self.capacity] = samples

    def read(self, start: int, end: int) -> np.ndarray:
        """Samples [start, end); the part older than the capacity or not yet written is 0."""
        out = np.zeros((max(0, end - start), self.buffer.shape[1]), np.float32)
        lo, hi = max(start, self.end_index - self.capacity), min(end, self.end_index)
        if hi > lo:
            out[lo - start:hi - start] = self.buffer[np.arange(lo, hi) % self.capacity]
        return out
