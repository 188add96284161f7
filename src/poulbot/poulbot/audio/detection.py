"""Band-limited spectral detection of chick calls, with start and end, peak frequency, level and a call-type
label, on a stream of multichannel blocks.

Detection: a short-time spectrum (Hann window, `frame` samples, `hop` apart) of every channel; the band power
(2.5-5 kHz by default, where chick peeps lie) averaged over the channels, in dB re. a full-scale sine. A noise
floor follows the band level between calls (fast down, slow up). A call starts when the level is `on_db` above
the floor and the spectrum is tonal (the band's peak bin `tonality_db` above the band's mean: a peep is a
whistle, a click or a rustle is not), and lasts while the level stays `off_db` above it (hysteresis) and within
`drop_db` of the call's loudest frame (so that the walls' reverberation does not join calls repeated fast),
bridging gaps shorter than `max_gap_s`; shorter than `min_duration_s` is not a call.

Call type (the rule): the pitch contour (the peak frequency of each frame within 12 dB of the call's loudest)
is fitted with a line. A falling contour (slope <= -`slope_hz_per_s`) is a distress call, a rising one (>=
+`slope_hz_per_s`) a pleasure call. A contour too flat to say is decided by the rhythm and the length: calls
repeated at `distress_repetition_hz` or more, or longer than `long_call_s`, are distress calls; a short, isolated
one is a pleasure call. Source: Collias & Joos 1953 (Behaviour 5:175), the spectrographic description of the
domestic chick's repertoire: distress calls ("peeps of distress") loud, long, of falling pitch and repeated in
rapid series; pleasure notes soft, short, of rising pitch; Marx, Leppelt & Ellendorff 2001 (Appl. Anim. Behav.
Sci. 75:61) for distress calls in isolation. The thresholds are estimates from those descriptions.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from poulbot.audio.calls import DISTRESS, PLEASURE

UNKNOWN = 0


@dataclass
class DetectorConfig:
    band_hz: tuple[float, float] = (2500.0, 5000.0)
    frame: int = 1024                  # samples per spectrum (21 ms at 48 kHz)
    hop: int = 512                     # samples between spectra (10.7 ms)
    on_db: float = 12.0                # start: band level this far above the noise floor ...
    off_db: float = 6.0                # ... continue while above this
    drop_db: float = 20.0              # ... and while no more than this below the call's loudest frame
    tonality_db: float = 6.0           # band peak over band mean needed to start
    min_level_dbfs: float = -90.0      # never trigger below this (digital silence)
    min_duration_s: float = 0.025
    max_gap_s: float = 0.015
    max_duration_s: float = 1.0        # a longer "call" is cut here (continuous noise in the band)
    noise_rise_time_s: float = 2.0     # the floor climbs this slowly between calls (falls 10 x faster)
    slope_hz_per_s: float = 2000.0     # contour slope that decides falling / rising
    long_call_s: float = 0.12
    distress_repetition_hz: float = 2.5
    repetition_window_s: float = 2.0

    def validate(self) -> None:
        low, high = self.band_hz
        if not 0 < low < high:
            raise ValueError(f"band_hz must be 0 < low < high, got {self.band_hz}")
        if self.off_db > self.on_db:
            raise ValueError("off_db must not exceed on_db (hysteresis)")
        if self.hop <= 0 or self.frame < self.hop:
            raise ValueError("need 0 < hop <= frame")


@dataclass
class CallEvent:
    start_index: int                   # first and one-past-last sample of the call
    end_index: int
    call_type: int
    peak_frequency_hz: float
    level_dbfs: float                  # band level at the loudest frame
    slope_hz_per_s: float
    repetition_hz: float
    contour_hz: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    def duration_s(self, sample_rate_hz: int) -> float:
        return (self.end_index - self.start_index) / sample_rate_hz


def classify(slope_hz_per_s: float, duration_s: float, repetition_hz: float, config: DetectorConfig) -> int:
    """The call-type rule (module docstring)."""
    if slope_hz_per_s <= -config.slope_hz_per_s:
        return DISTRESS
    if slope_hz_per_s >= config.slope_hz_per_s:
        return PLEASURE
    if repetition_hz >= config.distress_repetition_hz or duration_s >= config.long_call_s:
        return DISTRESS
    return PLEASURE if np.isfinite(slope_hz_per_s) else UNKNOWN


class CallDetector:
    """Push blocks in order; get the calls that have ended. A gap (lost samples) ends the call in progress."""

    def __init__(self, sample_rate_hz: int, channel_count: int, config: DetectorConfig | None = None):
        self.config = c = config or DetectorConfig()
        c.validate()
        self.fs, self.channels = int(sample_rate_hz), int(channel_count)
        self.window = np.hanning(c.frame).astype(np.float32)
        freqs = np.fft.rfftfreq(c.frame, 1.0 / self.fs)
        self.band = np.flatnonzero((freqs >= c.band_hz[0]) & (freqs <= c.band_hz[1]))
        if len(self.band) < 3:
            raise ValueError(f"band {c.band_hz} Hz holds fewer than 3 bins at frame {c.frame}, {self.fs} Hz")
        self.bin_hz = self.fs / c.frame
        self.norm = 2.0 / (c.frame * float(np.sum(self.window ** 2))) / 0.5   # mean square re. a full-scale sine
        self.buffer = np.zeros((0, channel_count), np.float32)
        self.buffer_start: int | None = None     # absolute index of buffer[0]
        self.next_frame: int | None = None       # absolute index of the next frame's first sample
        self.floor_db: float | None = None
        self.frames_seen = 0
        self.gaps = 0
        self._open: list | None = None     # [(frame's first sample, level, peak Hz)...] of the current call
        self._gap_frames = 0
        self._open_peak = -np.inf
        self._recent_starts: list[float] = []

    # -- streaming
    def push(self, first_index: int, samples: np.ndarray) -> list[CallEvent]:
        samples = np.asarray(samples, np.float32)
        if samples.ndim != 2 or samples.shape[1] != self.channels:
            raise ValueError(f"expected (n, {self.channels}) samples, got {samples.shape}")
        if self.buffer_start is None:
            self.buffer_start = self.next_frame = int(first_index)
        end = self.buffer_start + len(self.buffer)
        if first_index > end:
            # Lost samples: what was open ends there, and the analysis starts afresh after the gap (the noise
            # floor is kept: silence in place of the lost samples would drag it down to nothing).
            events = self._close_open()
            self.buffer = np.zeros((0, self.channels), np.float32)
            self.buffer_start = self.next_frame = int(first_index)
            self.gaps += 1
            return events + self.push(first_index, samples)
        elif first_index < end:
            samples = samples[end - first_index:]
        self.buffer = np.concatenate([self.buffer, samples])
        return self._process()

    def flush(self) -> list[CallEvent]:
        """End of stream: the call still open, if any."""
        return self._close_open()

    def _process(self) -> list[CallEvent]:
        c = self.config
        assert self.next_frame is not None and self.buffer_start is not None  # set by push before it calls this
        offset = self.next_frame - self.buffer_start
        count = (len(self.buffer) - offset - c.frame) // c.hop + 1
        events: list[CallEvent] = []
        if count > 0:
            view = np.lib.stride_tricks.sliding_window_view(self.buffer[offset:], c.frame, axis=0)[::c.hop][:count]
            spectra = np.fft.rfft(view * self.window, axis=2)          # (count, M, F)
            power = np.mean(spectra.real ** 2 + spectra.imag ** 2, axis=1)[:, self.band]   # (count, B)
            band_ms = power.sum(axis=1) * self.norm
            level = 10 * np.log10(np.maximum(band_ms, 1e-20))
            tonal = 10 * np.log10(np.maximum(power.max(axis=1), 1e-30) / np.maximum(power.mean(axis=1), 1e-30))
            peak_hz = self._peak_frequencies(power)
            for k in range(count):
                events += self._frame(self.next_frame + k * c.hop, level[k], tonal[k], peak_hz[k])
            self.next_frame += count * c.hop
        keep_from = self.next_frame - self.buffer_start
        self.buffer = self.buffer[keep_from:]
        self.buffer_start = self.next_frame
        return events

    def _peak_frequencies(self, power: np.ndarray) -> np.ndarray:
        k = np.argmax(power, axis=1)
        k = np.clip(k, 1, power.shape[1] - 2)
        rows = np.arange(len(power))
        lp = np.log(np.maximum(power[rows, k - 1], 1e-30))
        l0 = np.log(np.maximum(power[rows, k], 1e-30))
        ln = np.log(np.maximum(power[rows, k + 1], 1e-30))
        denom = lp - 2 * l0 + ln
        delta = np.where(np.abs(denom) > 1e-12, 0.5 * (lp - ln) / np.where(denom == 0, 1, denom), 0.0)
        return (self.band[k] + np.clip(delta, -0.5, 0.5)) * self.bin_hz

    def _frame(self, frame_start: int, level: float, tonal: float, peak_hz: float) -> list[CallEvent]:
        c = self.config
        self.frames_seen += 1
        if self.floor_db is None:
            self.floor_db = level
        on = level >= max(self.floor_db + c.on_db, c.min_level_dbfs) and tonal >= c.tonality_db
        above = level >= max(self.floor_db + c.off_db, c.min_level_dbfs)
        floor_only = above
        if self._open is not None:   # a reverberant tail is not the call: the end is relative to its peak too
            above = above and level >= self._open_peak - c.drop_db
        events = []
        if self._open is None:
            if on:
                self._open, self._gap_frames = [(frame_start, level, peak_hz)], 0
                self._open_peak = level
        else:
            if above:
                self._open.append((frame_start, level, peak_hz))
                self._open_peak = max(self._open_peak, level)
                self._gap_frames = 0
            else:
                self._gap_frames += 1
            too_long = frame_start - self._open[0][0] >= c.max_duration_s * self.fs
            if self._gap_frames * c.hop > c.max_gap_s * self.fs or too_long:
                events = self._close_open()
        if self._open is None and not floor_only:
            # the floor follows the band level between calls: fast down, slow up
            dt = c.hop / self.fs
            tau = c.noise_rise_time_s if level > self.floor_db else c.noise_rise_time_s / 10
            self.floor_db += (level - self.floor_db) * min(1.0, dt / tau)
        return events

    def _close_open(self) -> list[CallEvent]:
        frames, self._open = self._open, None
        if not frames:
            return []
        c = self.config
        index = np.array([f[0] for f in frames])
        level = np.array([f[1] for f in frames])
        peak = np.array([f[2] for f in frames])
        start = int(index[0] + c.frame // 2 - c.hop // 2)    # frame centres, +- half a hop
        end = int(index[-1] + c.frame // 2 + c.hop // 2)
        duration = (end - start) / self.fs
        if duration < c.min_duration_s:
            return []
        strong = level >= level.max() - 12.0
        times = index[strong] / self.fs
        slope = float(np.polyfit(times, peak[strong], 1)[0]) if strong.sum() >= 3 else float("nan")
        start_s = start / self.fs
        self._recent_starts = [t for t in self._recent_starts if t > start_s - c.repetition_window_s] + [start_s]
        span = self._recent_starts[-1] - self._recent_starts[0]
        repetition = (len(self._recent_starts) - 1) / span if len(self._recent_starts) > 1 and span > 0 else 0.0
        loudest = int(np.argmax(level))
        return [CallEvent(start, end, classify(slope, duration, repetition, c), float(peak[loudest]),
                          float(level[loudest]), slope, repetition, peak)]


def detect_calls(samples: np.ndarray, sample_rate_hz: int, config: DetectorConfig | None = None,
                 block: int = 4800) -> list[CallEvent]:
    """All calls of a whole recording (n, M), pushed in blocks as a live stream would be."""
    detector = CallDetector(sample_rate_hz, samples.shape[1], config)
    events = []
    for start in range(0, len(samples), block):
        events += detector.push(start, samples[start:start + block])
    return events + detector.flush()
