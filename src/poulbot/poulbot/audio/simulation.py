"""Simulated chick calls heard by a microphone array around the arena.

Who calls, and when (`CallPolicy`): a chick far from every mate and every robot is isolated and gives distress
calls; a chick close to the robot or to a mate gives pleasure calls; a sleeping chick is silent. Social
isolation makes young chicks give loud, repeated distress calls (the standard isolation test: Montevecchi,
Gallup & Dunlap 1973, Anim. Behav. 21:116; Marx, Leppelt & Ellendorff 2001, Appl. Anim. Behav. Sci. 75:61),
and chicks imprinted on a robot call when separated from it (Jolly et al. 2016, Bioinspir. Biomim. 11:016007,
in quail); contact with the mother or mates brings soft pleasure calls (Collias & Joos 1953, Behaviour 5:175;
Andrew 1964, Behaviour 23:130). The distances and rates below are estimates within what these describe: tune
them against recordings.

What a call sounds like (`synthesise_call`): a frequency-modulated peep in the 2.5-5 kHz band with a weak
second harmonic. Distress: long (~0.2 s), descending (a short rise then a fall of ~1.5 kHz), loud, repeated
fast (~4 per second in a bout). Pleasure: short (~0.07 s), rising by ~1 kHz, ~12 dB softer, sparse. (Collias &
Joos 1953 describe distress peeps as loud with a falling pitch and pleasure notes as soft, short and rising;
the numbers are estimates of the same order as their spectrograms.)

How the array hears it (`ArrayRenderer`): free-field propagation, each microphone gets the call delayed by
distance / c (a fractional delay applied in the frequency domain) and attenuated as 1/r from its level at 1 m,
plus independent white noise per channel (microphone and room noise). `room_impulse_responses` gives the
alternative of pyroomacoustics' image-source model of the 3 x 3 x 0.6 m arena (reflecting walls and floor,
open top) for tests of reverberation.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from poulbot.arena import Arena
from poulbot.audio.calls import (
    DISTRESS,
    PLEASURE,
    SPEED_OF_SOUND_MPS,
    microphone_ring,  # noqa: F401  (re-exported: the simulated array's default layout)
)


@dataclass(frozen=True)
class CallShape:
    """The acoustic shape of one call type (means; each call draws its own values around them)."""

    duration_s: float
    start_hz: float
    peak_hz: float        # reached at `peak_at` of the duration
    end_hz: float
    peak_at: float
    level_at_1m: float    # peak amplitude at 1 m, full scale = 1
    spread: float = 0.1   # relative spread of duration and frequencies between calls


DISTRESS_SHAPE = CallShape(duration_s=0.20, start_hz=3800.0, peak_hz=4300.0, end_hz=2900.0, peak_at=0.15,
                           level_at_1m=0.2)
PLEASURE_SHAPE = CallShape(duration_s=0.07, start_hz=3000.0, peak_hz=4000.0, end_hz=4000.0, peak_at=1.0,
                           level_at_1m=0.05)
SHAPES = {DISTRESS: DISTRESS_SHAPE, PLEASURE: PLEASURE_SHAPE}


def synthesise_call(call_type: int, sample_rate_hz: int, rng: np.random.Generator,
                    level_scale: float = 1.0) -> np.ndarray:
    """One call's waveform (as heard at 1 m): a piecewise-linear pitch contour through start, peak and end
    frequencies, a raised-cosine envelope, and a second harmonic at -15 dB."""
    shape = SHAPES[call_type]
    jitter = np.exp(shape.spread * np.clip(rng.standard_normal(4), -2, 2))
    duration = shape.duration_s * jitter[0]
    n = max(8, int(round(duration * sample_rate_hz)))
    t = np.arange(n) / n
    knots = [0.0, shape.peak_at, 1.0] if shape.peak_at < 1.0 else [0.0, 1.0]
    freqs = [shape.start_hz, shape.peak_hz, shape.end_hz] if shape.peak_at < 1.0 else [shape.start_hz,
                                                                                        shape.peak_hz]
    contour = np.interp(t, knots, np.clip(np.array(freqs) * jitter[1:1 + len(freqs)] ** 0.3, 2600.0, 4900.0))
    phase = 2 * np.pi * np.cumsum(contour) / sample_rate_hz
    attack = min(0.15, 0.01 * sample_rate_hz / n)
    envelope = np.minimum(1.0, np.minimum(t / attack, (1.0 - t) / 0.2))
    envelope = 0.5 - 0.5 * np.cos(np.pi * np.clip(envelope, 0.0, 1.0))
    wave = np.sin(phase) + 0.18 * np.sin(2 * phase + 0.3)
    return (shape.level_at_1m * level_scale * envelope * wave / 1.18).astype(np.float32)


@dataclass
class EmittedCall:
    """A call as the simulation made it: ground truth for the detector and the localiser."""

    chick_index: int
    call_type: int
    start_s: float
    duration_s: float
    position_m: np.ndarray     # (3,) source position (the chick's head)


@dataclass
class CallPolicy:
    """When each chick calls, from its distance to its mates and the robots, and whether it sleeps."""

    isolation_distance_m: float = 0.5   # farther than this from every mate and robot: isolated (estimate)
    company_distance_m: float = 0.25    # closer than this to a mate or a robot: in company (estimate)
    distress_rate_hz: float = 4.0       # calls per second within a distress bout ("repeated fast"; estimate)
    distress_bout_s: float = 3.0        # mean bout length; bouts separated by ...
    distress_pause_s: float = 1.5       # ... mean pauses (estimates: isolated chicks call in long runs)
    pleasure_rate_hz: float = 0.4       # Poisson rate of pleasure calls of a chick in company (estimate)
    head_height_m: float = 0.05         # a standing chick's beak above the floor
    seed: int = 0
    rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self._next_call_s: np.ndarray | None = None
        self._in_bout: np.ndarray | None = None
        self._bout_switch_s: np.ndarray | None = None

    def states(self, chick_positions_m: np.ndarray, robot_positions_m: np.ndarray,
               sleeping: np.ndarray | None = None) -> np.ndarray:
        """Per chick: DISTRESS (isolated), PLEASURE (in company) or 0 (neither, or asleep)."""
        pos = np.asarray(chick_positions_m, float).reshape(-1, 2)
        n = len(pos)
        others = np.full(n, np.inf)
        if n > 1:
            d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
            np.fill_diagonal(d, np.inf)
            others = d.min(axis=1)
        robots = np.asarray(robot_positions_m, float).reshape(-1, 2)
        if len(robots):
            others = np.minimum(others, np.linalg.norm(pos[:, None] - robots[None], axis=2).min(axis=1))
        state = np.zeros(n, int)
        state[others > self.isolation_distance_m] = DISTRESS
        state[others < self.company_distance_m] = PLEASURE
        if sleeping is not None:
            state[np.asarray(sleeping, bool)] = 0
        return state

    def step(self, time_s: float, dt_s: float, chick_positions_m: np.ndarray, robot_positions_m: np.ndarray,
             sleeping: np.ndarray | None = None) -> list[EmittedCall]:
        """The calls that start in [time_s, time_s + dt_s), each at its chick's position now."""
        pos = np.asarray(chick_positions_m, float).reshape(-1, 2)
        n = len(pos)
        if self._next_call_s is None or len(self._next_call_s) != n:
            self._next_call_s = time_s + self.rng.exponential(1.0 / self.distress_rate_hz, n)
            self._in_bout = np.ones(n, bool)
            self._bout_switch_s = time_s + self.rng.exponential(self.distress_bout_s, n)
        assert self._in_bout is not None and self._bout_switch_s is not None  # drawn with _next_call_s
        state = self.states(pos, robot_positions_m, sleeping)
        end = time_s + dt_s
        calls = []
        for i in range(n):
            while self._bout_switch_s[i] < end:     # distress bouts and pauses alternate
                self._in_bout[i] = not self._in_bout[i]
                mean = self.distress_bout_s if self._in_bout[i] else self.distress_pause_s
                self._bout_switch_s[i] += self.rng.exponential(mean)
            if state[i] == 0 or (state[i] == DISTRESS and not self._in_bout[i]):
                self._next_call_s[i] = max(self._next_call_s[i], end)
                continue
            while self._next_call_s[i] < end:
                start = max(self._next_call_s[i], time_s)
                calls.append(EmittedCall(i, int(state[i]), start, SHAPES[state[i]].duration_s,
                                         np.array([pos[i, 0], pos[i, 1], self.head_height_m])))
                if state[i] == DISTRESS:   # regular trains, 15 % jitter
                    gap = (1.0 / self.distress_rate_hz) * (1.0 + 0.15 * np.clip(self.rng.standard_normal(), -2, 2))
                else:
                    gap = SHAPES[PLEASURE].duration_s + self.rng.exponential(1.0 / self.pleasure_rate_hz)
                self._next_call_s[i] = start + max(gap, 1.5 * SHAPES[state[i]].duration_s)
        return calls


@dataclass
class _Pending:
    start_index: int
    channels: np.ndarray    # (M, L) the call as each microphone hears it


class ArrayRenderer:
    """Mixes calls into fixed-size blocks of what every microphone hears, sample-exact by absolute index."""

    def __init__(self, microphone_positions_m: np.ndarray, sample_rate_hz: int = 48000,
                 noise_rms: float = 0.003, speed_of_sound_mps: float = SPEED_OF_SOUND_MPS, seed: int = 0,
                 impulse_responses=None):
        self.mics = np.asarray(microphone_positions_m, float).reshape(-1, 3)
        self.fs = int(sample_rate_hz)
        self.noise_rms = float(noise_rms)
        self.c = float(speed_of_sound_mps)
        self.rng = np.random.default_rng(seed)
        self.pending: list[_Pending] = []
        self.impulse_responses = impulse_responses  # callable(position) -> (M, L) RIRs, or None: free field

    def add(self, waveform: np.ndarray, position_m, start_s: float) -> None:
        """A source emitting `waveform` (as heard at 1 m) from `position_m`, starting at `start_s`."""
        position = np.asarray(position_m, float).reshape(3)
        wave = np.asarray(waveform, float)
        if self.impulse_responses is not None:
            rirs = self.impulse_responses(position)
            from scipy.signal import fftconvolve

            channels = fftconvolve(wave[None, :], rirs, axes=1)
            self.pending.append(_Pending(int(round(start_s * self.fs)), channels.astype(np.float32)))
            return
        distance = np.linalg.norm(self.mics - position, axis=1)
        delay = distance / self.c * self.fs                       # samples
        base = int(np.floor(delay.min()))
        span = int(np.ceil(delay.max())) - base + 1
        n_fft = 1 << int(np.ceil(np.log2(len(wave) + span + 64)))
        spectrum = np.fft.rfft(wave, n_fft)
        omega = 2 * np.pi * np.fft.rfftfreq(n_fft)
        shifted = np.fft.irfft(spectrum[None, :] * np.exp(-1j * omega[None, :] * (delay - base)[:, None]), n_fft)
        shifted = shifted[:, :len(wave) + span] / np.maximum(distance, 0.05)[:, None]
        self.pending.append(_Pending(int(round(start_s * self.fs)) + base, shifted.astype(np.float32)))

    def render(self, first_index: int, count: int) -> np.ndarray:
        """(count, M) samples [first_index, first_index + count): the calls that overlap it, plus noise."""
        out = (self.noise_rms * self.rng.standard_normal((count, len(self.mics)))).astype(np.float32)
        end = first_index + count
        keep = []
        for p in self.pending:
            length = p.channels.shape[1]
            lo, hi = max(first_index, p.start_index), min(end, p.start_index + length)
            if hi > lo:
                out[lo - first_index:hi - first_index] += p.channels[:, lo - p.start_index:hi - p.start_index].T
            if p.start_index + length > end:
                keep.append(p)
        self.pending = keep
        return out


def room_impulse_responses(microphone_positions_m: np.ndarray, sample_rate_hz: int = 48000,
                           arena: Arena | None = None, wall_absorption: float = 0.35, max_order: int = 3,
                           temperature_c: float | None = None):
    """A callable position -> (M, L) impulse responses of the arena by pyroomacoustics' image-source model:
    a shoebox 3 x 3 x wall height, wooden walls and a painted floor reflecting (energy absorption
    `wall_absorption`, an estimate), the open top absorbing everything. Scaled so that the direct path keeps
    the 1/r law of the free-field renderer (1 at 1 m). `temperature_c` sets the speed of sound (None: 343 m/s;
    a brooding arena at 30 C: 349 m/s)."""
    import pyroomacoustics as pra

    arena = arena or Arena()
    mics = np.asarray(microphone_positions_m, float).reshape(-1, 3)
    walls = pra.Material(energy_absorption=wall_absorption)
    materials = {name: walls for name in ("east", "west", "north", "south", "floor")}
    materials["ceiling"] = pra.Material(energy_absorption=0.99)

    def responses(position_m) -> np.ndarray:
        room = pra.ShoeBox([arena.size_m, arena.size_m, arena.wall_height_m], fs=sample_rate_hz,
                           materials=materials, max_order=max_order, air_absorption=False,
                           temperature=temperature_c, humidity=None if temperature_c is None else 50.0)
        room.add_source(np.asarray(position_m, float))
        room.add_microphone_array(mics.T)
        room.compute_rir()
        length = max(len(r[0]) for r in room.rir)
        rirs = np.zeros((len(mics), length))
        for m, r in enumerate(room.rir):
            rirs[m, :len(r[0])] = r[0]
        return rirs * 4 * np.pi  # pyroomacoustics' direct path is 1 / (4 pi r)

    return responses


def simulate_recording(scene, duration_s: float, microphone_positions_m: np.ndarray, policy: CallPolicy,
                       sample_rate_hz: int = 48000, noise_rms: float = 0.003, seed: int = 0,
                       impulse_responses=None, step_s: float = 0.1) -> tuple[np.ndarray, list[EmittedCall]]:
    """A whole recording (n, M) and the calls in it. `scene(time_s)` gives (chick positions (N, 2), robot
    positions (R, 2), sleeping (N,) or None) at each step of `step_s`."""
    rng = np.random.default_rng(seed)
    renderer = ArrayRenderer(microphone_positions_m, sample_rate_hz, noise_rms, seed=seed + 1,
                             impulse_responses=impulse_responses)
    calls: list[EmittedCall] = []
    for k in range(int(np.ceil(duration_s / step_s))):
        t = k * step_s
        chicks, robots, sleeping = scene(t)
        for call in policy.step(t, step_s, chicks, robots, sleeping):
            if call.start_s + 0.3 > duration_s:
                continue
            wave = synthesise_call(call.call_type, sample_rate_hz, rng)
            call.duration_s = len(wave) / sample_rate_hz
            renderer.add(wave, call.position_m, call.start_s)
            calls.append(call)
    return renderer.render(0, int(duration_s * sample_rate_hz)), calls
