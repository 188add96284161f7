"""Band-limited spectral detection of chick calls, with start and end, peak frequency, level and a call-type
label, on a stream of multichannel blocks.

Detection: a short-time spectrum (Hann window, `frame` samples, `hop` apart) of every channel; the power in each
bin of the band (2.5-5 kHz by default, where chick peeps lie) averaged over the channels. The noise is estimated
per bin by minimum statistics (Martin 2001, IEEE Trans. Speech Audio Process. 9:504): the least power of the
last `noise_window_s`, corrected for its bias. Calls come and go within that window and do not raise it, while a
steady sound (a robot's motor whine, a fan) is noise in its own bins within a window's time. The signal-to-noise
ratio is the band's power above the noise over the noise's. A call starts when it is `on_db` and the spectrum,
whitened by the noise, is tonal (its peak bin `tonality_db` above its mean: a peep is a whistle, a click or a
rustle is not), and lasts while it stays `off_db` (hysteresis) and the band level within `drop_db` of the call's
loudest frame (so that the walls' reverberation does not join calls repeated fast), bridging gaps shorter than
`max_gap_s`; shorter than `min_duration_s` is not a call.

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
    on_db: float = 12.0                # start: band power this far above the noise (SNR, dB) ...
    off_db: float = 6.0                # ... continue while above this
    drop_db: float = 20.0              # ... and while no more than this below the call's loudest frame
    tonality_db: float = 6.0           # band peak over band mean needed to start
    min_level_dbfs: float = -90.0      # never trigger below this (digital silence)
    min_duration_s: float = 0.025
    max_gap_s: float = 0.015
    max_duration_s: float = 1.0        # a longer "call" is cut here (continuous noise in the band)
    noise_window_s: float = 1.5        # minimum statistics over this: longer than a call, shorter than a bout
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
        if self.noise_window_s <= self.max_duration_s / 4:
            raise ValueError(f"noise_window_s {self.noise_window_s} s: must be well over a call's length")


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
        self.window_frames = max(2, int(round(c.noise_window_s * self.fs / c.hop)))
        self.recent_power = np.zeros((0, len(self.band)))   # the band's power in the last window's frames
        # E[min] of the window's channel-averaged powers (chi-square, 2 x channels degrees of freedom; frames
        # overlapping by half count as one), relative to the mean: the minimum's bias, by simulation.
        dof = 2 * channel_count
        draws = np.random.default_rng(0).chisquare(dof, (max(1, self.window_frames * c.hop // c.frame), 2000))
        self.noise_bias = 1.0 / float(draws.min(axis=0).mean() / dof)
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
            noise = self._noise(power)
            excess = np.maximum(power - noise, 0.0)
            snr = 10 * np.log10(np.maximum(excess.sum(axis=1), 1e-30) / np.maximum(noise.sum(axis=1), 1e-30))
            ratio = power / np.maximum(noise, 1e-30)
            tonal = 10 * np.log10(ratio.max(axis=1) / np.maximum(ratio.mean(axis=1), 1e-30))
            peak_hz = self._peak_frequencies(excess + 1e-30)
            for k in range(count):
                events += self._frame(self.next_frame + k * c.hop, level[k], snr[k], tonal[k], peak_hz[k])
            self.next_frame += count * c.hop
        keep_from = self.next_frame - self.buffer_start
        self.buffer = self.buffer[keep_from:]
        self.buffer_start = self.next_frame
        return events

    def _noise(self, power: np.ndarray) -> np.ndarray:
        """Per frame and bin (count, B): the bias-corrected least power of the window ending at the frame."""
        from scipy.ndimage import minimum_filter1d

        history = np.concatenate([self.recent_power, power])
        w = self.window_frames
        # a trailing window: the minimum of history[i - w + 1 .. i] (fewer at the stream's start)
        padded = np.concatenate([np.full((w - 1, history.shape[1]), np.inf), history])
        least = minimum_filter1d(padded, w, axis=0, origin=(w - 1) // 2)[w - 1:]
        self.recent_power = history[-(w - 1):]
        return self.noise_bias * least[-len(power):]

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

    def _frame(self, frame_start: int, level: float, snr_db: float, tonal: float, peak_hz: float) -> list[CallEvent]:
        c = self.config
        self.frames_seen += 1
        audible = level >= c.min_level_dbfs
        on = audible and snr_db >= c.on_db and tonal >= c.tonality_db
        above = audible and snr_db >= c.off_db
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
