"""Detection then localisation on a live stream: blocks in, localised calls out. The detector finds a call's
start and end; the localiser gets the call's samples (plus a margin for the farthest microphone's delay) from
a short history of the stream."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from poulbot.audio.detection import CallDetector, CallEvent, DetectorConfig
from poulbot.audio.frames import AudioHistory
from poulbot.audio.localisation import Localisation, SrpPhatLocaliser


@dataclass
class LocalisedCall:
    event: CallEvent
    start_ns: int
    end_ns: int
    localisation: Localisation


class CallPipeline:
    def __init__(self, microphone_positions_m: np.ndarray, sample_rate_hz: int,
                 detector_config: DetectorConfig | None = None, localiser: SrpPhatLocaliser | None = None,
                 history_s: float = 3.0):
        self.mics = np.asarray(microphone_positions_m, float).reshape(-1, 3)
        self.fs = int(sample_rate_hz)
        self.detector = CallDetector(self.fs, len(self.mics), detector_config)
        band = self.detector.config.band_hz
        self.localiser = localiser or SrpPhatLocaliser(self.mics, self.fs, band_hz=band)
        self.history = AudioHistory(int(history_s * self.fs), len(self.mics))
        self.margin = int(0.015 * self.fs)   # > the largest delay across the 3 m arena (~12 ms)
        self.origin: tuple[int, int] | None = None    # (sample index, stamp ns) of the stream's first block

    def stamp_ns(self, sample_index: int) -> int:
        if self.origin is None:
            raise ValueError("no samples pushed yet: the stream's stamps start at its first block")
        index0, stamp0 = self.origin
        return int(stamp0 + round((sample_index - index0) * 1e9 / self.fs))

    def push(self, first_index: int, samples: np.ndarray, stamp_ns: int = 0) -> list[LocalisedCall]:
        if self.origin is None:
            self.origin = (int(first_index), int(stamp_ns))
        self.history.write(first_index, samples)
        return [self._localise(e) for e in self.detector.push(first_index, samples)]

    def flush(self) -> list[LocalisedCall]:
        return [self._localise(e) for e in self.detector.flush()]

    def _localise(self, event: CallEvent) -> LocalisedCall:
        segment = self.history.read(event.start_index - self.margin // 2, event.end_index + self.margin)
        return LocalisedCall(event, self.stamp_ns(event.start_index), self.stamp_ns(event.end_index),
                             self.localiser.locate(segment))
