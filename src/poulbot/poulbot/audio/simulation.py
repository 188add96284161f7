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


def material_absorption(name: str, band_hz: tuple[float, float] = (2000.0, 4000.0)) -> float:
    """A surface's energy absorption coefficient, the mean of its octave bands within `band_hz`, from
    pyroomacoustics' material table (after Vorlaender 2008, "Auralization", appendix A): the calls' band."""
    import pyroomacoustics as pra

    data = pra.materials_data
    for materials in data["absorption"].values():
        if name in materials:
            centres = np.array(data["center_freqs"][:len(materials[name]["coeffs"])], float)
            coeffs = np.array(materials[name]["coeffs"], float)
            inside = (centres >= band_hz[0]) & (centres <= band_hz[1])
            return float(coeffs[inside].mean() if inside.any() else np.interp(np.mean(band_hz), centres, coeffs))
    raise ValueError(f"unknown material {name!r}: see pyroomacoustics.materials_data['absorption']")


def room_impulse_responses(microphone_positions_m: np.ndarray, sample_rate_hz: int = 48000,
                           arena: Arena | None = None, wall_absorption: float = 0.35, max_order: int = 3,
                           temperature_c: float | None = None, floor_absorption: float | None = None,
                           cache_step_m: float = 0.0):
    """A callable position -> (M, L) impulse responses of the arena by pyroomacoustics' image-source model:
    a shoebox 3 x 3 x wall height, the walls and the floor reflecting (energy absorption `wall_absorption`, by
    default an estimate, and `floor_absorption`, by default the walls'), the open top absorbing everything.
    Scaled so that the direct path keeps the 1/r law of the free-field renderer (1 at 1 m). `temperature_c` sets
    the speed of sound (None: 343 m/s; a brooding arena at 30 C: 349 m/s). `cache_step_m` > 0 keeps the responses
    of positions rounded to that step (a moving robot's noise, rendered every step)."""
    import pyroomacoustics as pra

    arena = arena or Arena()
    mics = np.asarray(microphone_positions_m, float).reshape(-1, 3)
    walls = pra.Material(energy_absorption=wall_absorption)
    materials = {name: walls for name in ("east", "west", "north", "south")}
    materials["floor"] = pra.Material(energy_absorption=wall_absorption if floor_absorption is None
                                      else floor_absorption)
    materials["ceiling"] = pra.Material(energy_absorption=0.99)
    cache: dict[tuple, np.ndarray] = {}

    def cached(position_m) -> np.ndarray:
        key = tuple(np.round(np.asarray(position_m, float) / cache_step_m).astype(int))
        if key not in cache:
            cache[key] = responses(np.array(key, float) * cache_step_m)
        return cache[key]

    def computed(position_m, microphones: np.ndarray, order: int) -> np.ndarray:
        room = pra.ShoeBox([arena.size_m, arena.size_m, arena.wall_height_m], fs=sample_rate_hz,
                           materials=materials, max_order=order, air_absorption=False,
                           temperature=temperature_c, humidity=None if temperature_c is None else 50.0)
        room.add_source(np.asarray(position_m, float))
        room.add_microphone_array(microphones.T)
        room.compute_rir()
        length = max(len(r[0]) for r in room.rir)
        rirs = np.zeros((len(microphones), length))
        for m, r in enumerate(room.rir):
            rirs[m, :len(r[0])] = r[0]
        return rirs

    # The direct path's gain differs between pyroomacoustics versions (1 / r, or 1 / (4 pi r)): measured once, on
    # the direct path alone 1 m from the source (the fractional-delay filter's taps sum to its gain).
    centre = np.array([arena.size_m / 2, arena.size_m / 2, 0.3])
    one_metre = computed(centre, (centre + [1.0, 0.0, 0.0])[None, :], 0)
    scale = 1.0 / float(one_metre.sum())

    def responses(position_m) -> np.ndarray:
        return computed(position_m, mics, max_order) * scale  # the direct path at 1 / r, 1 at 1 m

    return cached if cache_step_m > 0 else responses


@dataclass(frozen=True)
class Acoustics:
    """How the arena sounds beyond the calls themselves (poulbot.sim.presets' `acoustics` sections: `easy` is
    the free field with white noise, as before). Levels are relative to full scale = 1, where a distress call
    peaks at 0.2 at 1 m (SHAPES); taking that peak as 75 dB SPL (an ASSUMPTION: loud peeps, heard across a
    room), full scale is 89 dB SPL peak, and an rms of 10^((L - 89) / 20) is L dB SPL."""

    reverberant: bool = False
    wall_material: str = "wood_16mm"              # pyroomacoustics' table: 16 mm wood on studs
    floor_material: str = "linoleum_on_concrete"  # a smooth, washable floor
    max_order: int = 4                            # image-source reflections (the open top takes the rest)
    temperature_c: float | None = None            # the air's (the localiser assumes 343 m/s, dry air at 20 C)
    noise_rms: float = 0.003                      # each microphone's own white noise
    background_rms: float = 0.0                   # the room's (ventilation) noise, per microphone, uncorrelated
    background_slope_db_per_octave: float = -5.0  # ... its spectrum above 500 Hz (falling as room criteria curves)
    motor_rms_at_1m: float = 0.0                  # the robot's drive while it moves faster than 1 cm/s
    motor_tone_hz_per_mps: float = 5000.0         # its gear whine's fundamental per unit speed (400 Hz at 8 cm/s)
    head_height_spread_m: float = 0.0             # callers' heads above or below the localiser's source plane
    microphone_survey_error_m: float = 0.0        # true microphones off their surveyed positions (sd, per axis)

    def impulse_responses(self, microphones_m: np.ndarray, sample_rate_hz: int, arena: Arena | None = None):
        if not self.reverberant:
            return None
        return room_impulse_responses(microphones_m, sample_rate_hz, arena, material_absorption(self.wall_material),
                                      self.max_order, self.temperature_c, material_absorption(self.floor_material),
                                      cache_step_m=0.02)

    def true_microphones(self, surveyed_m: np.ndarray, seed: int) -> np.ndarray:
        """Where the microphones really are, given where they were surveyed."""
        rng = np.random.default_rng([seed, 7])
        surveyed = np.asarray(surveyed_m, float).reshape(-1, 3)
        return surveyed + self.microphone_survey_error_m * rng.standard_normal(surveyed.shape)


def background_noise(count: int, channels: int, sample_rate_hz: int, rms: float, slope_db_per_octave: float,
                     rng: np.random.Generator, corner_hz: float = 500.0) -> np.ndarray:
    """(count, channels) noise of total `rms` per channel, flat below `corner_hz` and falling by
    `slope_db_per_octave` above it."""
    if rms <= 0 or count == 0:
        return np.zeros((count, channels), np.float32)
    spectrum = np.fft.rfft(rng.standard_normal((channels, count)), axis=1)
    freqs = np.fft.rfftfreq(count, 1.0 / sample_rate_hz)
    gain = 10 ** (slope_db_per_octave / 20 * np.log2(np.maximum(freqs, corner_hz) / corner_hz))
    noise = np.fft.irfft(spectrum * gain[None, :], count, axis=1).T
    return (noise * rms / max(float(noise.std()), 1e-12)).astype(np.float32)


def motor_noise(speed_mps: float, start_s: float, duration_s: float, acoustics: Acoustics, sample_rate_hz: int,
                rng: np.random.Generator) -> np.ndarray:
    """The robot's drive over one step, as heard at 1 m: a gear whine (harmonics of a speed-proportional
    fundamental falling 6 dB per harmonic, phase-continuous in absolute time) and as much broadband noise."""
    t = start_s + np.arange(int(round(duration_s * sample_rate_hz))) / sample_rate_hz
    f0 = acoustics.motor_tone_hz_per_mps * speed_mps
    harmonics = np.arange(1, max(2, int(8000.0 / max(f0, 1.0))) + 1)
    tone = (np.sin(2 * np.pi * f0 * harmonics[:, None] * t[None, :]) / harmonics[:, None]).sum(axis=0)
    hiss = rng.standard_normal(len(t))
    wave = tone / max(float(tone.std()), 1e-12) + hiss
    return (acoustics.motor_rms_at_1m * wave / np.sqrt(2.0)).astype(np.float32)


def simulate_recording(scene, duration_s: float, microphone_positions_m: np.ndarray, policy: CallPolicy,
                       sample_rate_hz: int = 48000, noise_rms: float = 0.003, seed: int = 0,
                       impulse_responses=None, step_s: float = 0.1,
                       acoustics: Acoustics | None = None) -> tuple[np.ndarray, list[EmittedCall]]:
    """A whole recording (n, M) and the calls in it. `scene(time_s)` gives (chick positions (N, 2), robot
    positions (R, 2), sleeping (N,) or None) at each step of `step_s`. `acoustics`, if given, replaces
    `noise_rms` and `impulse_responses` and adds the room's background, the robots' motor noise, callers' head
    heights and the microphones' survey error (the recording is what the true microphones hear)."""
    rng = np.random.default_rng(seed)
    mics = np.asarray(microphone_positions_m, float).reshape(-1, 3)
    if acoustics is not None:
        mics = acoustics.true_microphones(mics, seed)
        noise_rms, impulse_responses = acoustics.noise_rms, acoustics.impulse_responses(mics, sample_rate_hz)
    renderer = ArrayRenderer(mics, sample_rate_hz, noise_rms, seed=seed + 1, impulse_responses=impulse_responses)
    calls: list[EmittedCall] = []
    previous_robots = None
    for k in range(int(np.ceil(duration_s / step_s))):
        t = k * step_s
        chicks, robots, sleeping = scene(t)
        robots = np.asarray(robots, float).reshape(-1, 2)
        if acoustics is not None and acoustics.motor_rms_at_1m > 0 and previous_robots is not None:
            speeds = np.linalg.norm(robots - previous_robots, axis=1) / step_s
            for position, speed in zip(robots, speeds):
                if speed > 0.01:   # the drive's own height: its wheels, on the floor
                    renderer.add(motor_noise(speed, t, step_s, acoustics, sample_rate_hz, rng),
                                 [position[0], position[1], 0.02], t)
        previous_robots = robots
        for call in policy.step(t, step_s, chicks, robots, sleeping):
            if call.start_s + 0.3 > duration_s:
                continue
            if acoustics is not None and acoustics.head_height_spread_m > 0:
                call.position_m[2] += acoustics.head_height_spread_m * np.clip(rng.standard_normal(), -2, 2)
            wave = synthesise_call(call.call_type, sample_rate_hz, rng)
            call.duration_s = len(wave) / sample_rate_hz
            renderer.add(wave, call.position_m, call.start_s)
            calls.append(call)
    samples = renderer.render(0, int(duration_s * sample_rate_hz))
    if acoustics is not None:
        samples += background_noise(len(samples), len(mics), sample_rate_hz, acoustics.background_rms,
                                    acoustics.background_slope_db_per_octave, rng)
    return samples, calls
