"""The raw multichannel audio on disk: FLAC (lossless, 24-bit), with its timestamps beside it, so that a replay
gives the same samples at the same times as the live stream.

Files: `NAME.flac` holds every sample since the first block, lost samples written as silence so that a sample's
position in the file is its running index; `NAME.flac.blocks.csv` one line per block received (running index of
its first sample, its length, its stamp in ns), flushed at once; `NAME.flac.yaml` the sample rate, channels,
microphone positions and the first stamp. The FLAC is closed (its header finalised) on `close`, on exit, and
on SIGINT / SIGTERM when `close_on_signals` is used; a file cut short by a hard kill is still read up to its
last complete frame."""
from __future__ import annotations

import atexit
import signal
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from poulbot.audio.frames import AudioBlock


class AudioRecorder:
    def __init__(self, path, sample_rate_hz: int, channel_count: int, microphone_positions_m=None):
        import soundfile

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fs, self.channels = int(sample_rate_hz), int(channel_count)
        self.mics = None if microphone_positions_m is None else np.asarray(microphone_positions_m, float)
        self._file = soundfile.SoundFile(str(self.path), "w", samplerate=self.fs, channels=self.channels,
                                         format="FLAC", subtype="PCM_24")
        self._blocks = open(str(self.path) + ".blocks.csv", "w", buffering=1)
        self._blocks.write("first_sample_index,samples,stamp_ns\n")
        self.next_index: int | None = None
        self.samples_written = 0
        self.first_stamp_ns: int | None = None
        self.closed = False
        atexit.register(self.close)

    def write(self, block: AudioBlock) -> None:
        if self.closed:
            return
        samples = np.asarray(block.samples, np.float32)
        if samples.ndim != 2 or samples.shape[1] != self.channels:
            raise ValueError(f"recorder of {self.channels} channels given samples of shape {samples.shape}")
        if self.next_index is None:
            self.next_index = block.first_sample_index
            self.first_stamp_ns = int(block.stamp_ns)
            self._write_metadata(block.first_sample_index)
        gap = block.first_sample_index - self.next_index
        if gap < 0:
            raise ValueError(f"block at sample {block.first_sample_index} before the recording's end "
                             f"{self.next_index}")
        if gap:
            self._file.write(np.zeros((gap, self.channels), np.float32))
        self._file.write(np.clip(samples, -1.0, 1.0))
        self._blocks.write(f"{block.first_sample_index},{len(samples)},{int(block.stamp_ns)}\n")
        self.next_index = block.end_sample_index
        self.samples_written += gap + len(samples)

    def _write_metadata(self, first_index: int) -> None:
        meta = {"sample_rate_hz": self.fs, "channel_count": self.channels, "first_sample_index": int(first_index),
                "first_stamp_ns": self.first_stamp_ns, "format": "FLAC PCM_24, lost samples as silence",
                "microphone_positions_m": None if self.mics is None else self.mics.tolist()}
        Path(str(self.path) + ".yaml").write_text(yaml.safe_dump(meta, sort_keys=False))

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            self._file.close()
        finally:
            self._blocks.close()
            atexit.unregister(self.close)


def close_on_signals(recorder: AudioRecorder, signals=(signal.SIGINT, signal.SIGTERM)) -> None:
    """Close the recording on these signals, then do what the previous handler did (Ctrl-C still stops)."""
    for number in signals:
        previous = signal.getsignal(number)

        def handler(signum, frame, previous=previous):
            recorder.close()
            if callable(previous):
                previous(signum, frame)
            elif previous == signal.SIG_DFL:
                signal.signal(signum, signal.SIG_DFL)
                signal.raise_signal(signum)

        signal.signal(number, handler)


@dataclass
class Recording:
    """A recording read back: samples (n, channels) from running index `first_sample_index`, and the stamps of
    the blocks as received (to give each replayed block its original time)."""

    samples: np.ndarray
    sample_rate_hz: int
    first_sample_index: int
    first_stamp_ns: int
    block_indices: np.ndarray
    block_stamps_ns: np.ndarray
    microphone_positions_m: np.ndarray | None

    def stamp_ns(self, sample_index: int) -> int:
        """Stamp of a sample: from the latest block at or before it, plus the samples since at the nominal rate."""
        if len(self.block_indices) == 0:
            return self.first_stamp_ns + round((sample_index - self.first_sample_index) * 1e9 / self.sample_rate_hz)
        k = max(0, int(np.searchsorted(self.block_indices, sample_index, side="right")) - 1)
        return int(self.block_stamps_ns[k] + round((sample_index - self.block_indices[k]) * 1e9 / self.sample_rate_hz))

    def blocks(self, block_size: int):
        """AudioBlocks of `block_size` samples (the last one shorter), stamped as recorded."""
        for start in range(0, len(self.samples), block_size):
            index = self.first_sample_index + start
            yield AudioBlock(self.samples[start:start + block_size], self.sample_rate_hz, index,
                             self.stamp_ns(index), self.microphone_positions_m)


def read_recording(path) -> Recording:
    import soundfile

    path = Path(path)
    samples, rate = soundfile.read(str(path), dtype="float32", always_2d=True)
    meta_path = Path(str(path) + ".yaml")
    meta = yaml.safe_load(meta_path.read_text()) if meta_path.exists() else {}
    indices, stamps = np.zeros(0, np.int64), np.zeros(0, np.int64)
    blocks_path = Path(str(path) + ".blocks.csv")
    if blocks_path.exists():
        rows = [line.split(",") for line in blocks_path.read_text().splitlines()[1:] if line.count(",") == 2]
        if rows:
            table = np.array([[int(a), int(b), int(c)] for a, b, c in rows], np.int64)
            indices, stamps = table[:, 0], table[:, 2]
    mics = meta.get("microphone_positions_m")
    return Recording(samples, int(rate), int(meta.get("first_sample_index", 0)),
                     int(meta.get("first_stamp_ns") or 0), indices, stamps,
                     None if mics is None else np.asarray(mics, float))
