"""What the room's light and the camera's sensor do to the rendered image: uneven lighting (a smooth gain over
the floor), flicker of the lamps at twice the mains frequency as the camera's exposures sample it, people's
shadows at the arena's edge, motion blur over the exposure, signal-dependent (shot) noise and JPEG-like
compression. Every effect is off by default (the `easy` preset); poulbot.sim.presets sets them for `lab` and
`hard`, a scenario's `imaging:` mapping sets any of them.

Lighting acts as a multiplicative gain on the rendered values, computed on the floor plane (each pixel's floor
point under the pinhole camera), so that it is smooth in metres whatever the resolution.

Flicker: a lamp on mains of frequency f_mains modulates its light at f = 2 f_mains (100 Hz in Europe) with
modulation depth m ("percent flicker" (max - min) / (max + min)): a few % for electronic ballasts and good LED
drivers, about 10 % for incandescent lamps, 30-40 % for magnetic-ballast fluorescent tubes (figures reviewed in
IEEE Std 1789-2015). An exposure of E seconds averages it: the gain is 1 + m sinc(f E) cos(2 pi f t + phase), so
an exposure of a whole number of periods (10 ms) hides it. At 10 frames/s the 100 Hz flicker aliases to the
beat between the mains and the camera's clock (`flicker_hz` off 100 by the mains' deviation) plus the jitter of
each exposure's start; a rolling shutter (`readout_s` > 0) adds horizontal bands.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# How far a person's shadow drifts along the wall while it lasts (a person walking slowly past): ASSUMPTION.
SHADOW_DRIFT_MPS = 0.15
# A shadow fades in and out over this time rather than appearing at once: ASSUMPTION.
SHADOW_FADE_S = 1.0

_RANGES = {
    "light_falloff_fraction": (0.0, 0.9), "light_unevenness_fraction": (0.0, 0.5),
    "light_unevenness_scale_m": (0.3, 20.0), "flicker_fraction": (0.0, 1.0), "flicker_hz": (1.0, 1000.0),
    "exposure_s": (0.0, 1.0), "exposure_jitter_s": (0.0, 0.1), "readout_s": (0.0, 1.0),
    "motion_blur_samples": (0, 16), "shot_noise_sigma_at_white": (0.0, 50.0), "jpeg_quality": (0, 100),
    "shadow_rate_per_min": (0.0, 60.0), "shadow_duration_s": (0.1, 600.0), "shadow_depth_fraction": (0.0, 1.0),
    "shadow_size_m": (0.05, 3.0),
}


@dataclass(frozen=True)
class ImagingConfig:
    """The scenario's `imaging:` mapping; every default leaves the image as MuJoCo rendered it."""

    light_falloff_fraction: float = 0.0  # brightness lost at the arena's corners relative to under the camera
    light_unevenness_fraction: float = 0.0  # peak amplitude of a smooth random gain field (fraction)
    light_unevenness_scale_m: float = 1.5  # its wavelength on the floor
    flicker_fraction: float = 0.0  # the lamps' modulation depth m (0 = steady light)
    flicker_hz: float = 100.0  # the lamps' flicker frequency: twice the mains frequency
    exposure_s: float = 0.005  # the camera's exposure time (integrates flicker, spans motion blur)
    exposure_jitter_s: float = 0.0  # standard deviation of each exposure's start about the frame's time
    readout_s: float = 0.0  # rolling shutter: time from the first row to the last (0 = global shutter)
    motion_blur_samples: int = 0  # renders averaged over the exposure (0 or 1 = no motion blur)
    shot_noise_sigma_at_white: float = 0.0  # photon noise, grey levels at 255 (sigma ~ sqrt(value))
    jpeg_quality: int = 0  # cv2.imencode JPEG quality 1..100 (0 = no compression)
    shadow_rate_per_min: float = 0.0  # people's shadows at the edge: mean number starting per minute
    shadow_duration_s: float = 6.0  # how long each lasts
    shadow_depth_fraction: float = 0.4  # fraction of the light a shadow takes away at its centre
    shadow_size_m: float = 0.6  # its radius on the floor

    def __post_init__(self) -> None:
        for name, (low, high) in _RANGES.items():
            value = getattr(self, name)
            if not low <= value <= high:
                raise ValueError(f"imaging {name} {value!r} outside {low:g}..{high:g}")
        for name in ("motion_blur_samples", "jpeg_quality"):
            if int(getattr(self, name)) != getattr(self, name):
                raise ValueError(f"imaging {name} {getattr(self, name)!r}: expected a whole number")

    @property
    def lit_unevenly(self) -> bool:
        return bool(self.light_falloff_fraction or self.light_unevenness_fraction)

    @property
    def changes_light(self) -> bool:
        return self.lit_unevenly or bool(self.flicker_fraction) or bool(self.shadow_rate_per_min)

    @property
    def motion_blur(self) -> bool:
        return self.motion_blur_samples >= 2 and self.exposure_s > 0


def floor_points_m(camera) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) arena x and y of the floor point each pixel of the ideal (pinhole) render looks at."""
    h, w, f = camera.height_px, camera.width_px, camera.focal_px
    u = (np.arange(w, dtype=np.float32) - (w - 1) / 2.0) / f * camera.height_m + camera.centre_m[0]
    v = camera.centre_m[1] - (np.arange(h, dtype=np.float32) - (h - 1) / 2.0) / f * camera.height_m
    return np.broadcast_to(u[None, :], (h, w)), np.broadcast_to(v[:, None], (h, w))


def static_gain(config: ImagingConfig, camera, arena_size_m: float, rng: np.random.Generator) -> np.ndarray:
    """(H, W) float32 gain of the steady light: a quadratic falloff from under the camera to the arena's corners,
    times a smooth random field (a few plane waves of the given wavelength, random directions and phases)."""
    x, y = floor_points_m(camera)
    gain = np.ones(x.shape, dtype=np.float32)
    if config.light_falloff_fraction:
        centre = np.asarray(camera.centre_m, dtype=np.float32)
        corner2 = float(max(np.sum((centre - c) ** 2) for c in ([0, 0], [0, arena_size_m], [arena_size_m, 0],
                                                                 [arena_size_m, arena_size_m])))
        r2 = ((x - centre[0]) ** 2 + (y - centre[1]) ** 2) / corner2
        gain *= np.clip(1.0 - config.light_falloff_fraction * r2, 0.05, None)
    if config.light_unevenness_fraction:
        waves = np.zeros(x.shape, dtype=np.float32)
        k = 2 * np.pi / config.light_unevenness_scale_m
        for direction, phase in zip(rng.uniform(0, np.pi, 4), rng.uniform(0, 2 * np.pi, 4)):
            waves += np.cos(k * (np.cos(direction) * x + np.sin(direction) * y) + phase)
        gain *= 1.0 + config.light_unevenness_fraction * waves / max(float(np.abs(waves).max()), 1e-6)
    return gain


@dataclass
class Flicker:
    """The lamps' flicker as each exposure sees it: a gain per image row (one value for a global shutter)."""

    config: ImagingConfig
    rows: int
    rng: np.random.Generator
    phase_rad: float = 0.0

    def __post_init__(self) -> None:
        self.phase_rad = float(self.rng.uniform(0, 2 * np.pi))

    def gain(self, time_s: float) -> np.ndarray:
        """(rows,) gain for the exposure centred at `time_s` (plus jitter, plus each row's readout delay)."""
        c = self.config
        start = time_s + (self.rng.normal(0.0, c.exposure_jitter_s) if c.exposure_jitter_s else 0.0)
        row_times = start + np.linspace(0.0, c.readout_s, self.rows)
        depth = c.flicker_fraction * np.sinc(c.flicker_hz * c.exposure_s)
        return (1.0 + depth * np.cos(2 * np.pi * c.flicker_hz * row_times + self.phase_rad)).astype(np.float32)


@dataclass
class Shadows:
    """People's shadows at the arena's edge, at Poisson times: each a soft disc centred just outside a wall,
    drifting along it, fading in and out. The schedule depends only on the seed, not on how often it is asked."""

    config: ImagingConfig
    arena_size_m: float
    rng: np.random.Generator
    events: list = field(default_factory=list)
    _next_start_s: float = 0.0

    def __post_init__(self) -> None:
        self._next_start_s = self._gap_s()

    def _gap_s(self) -> float:
        return float(self.rng.exponential(60.0 / self.config.shadow_rate_per_min))

    def active(self, time_s: float) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """(envelope 0..1, centre (2,), drift direction (2,)) of every shadow at `time_s`."""
        while self._next_start_s <= time_s:
            wall = int(self.rng.integers(4))
            along = float(self.rng.uniform(0.0, self.arena_size_m))
            outside = -0.1 if wall in (0, 2) else self.arena_size_m + 0.1
            centre = np.array([along, outside]) if wall < 2 else np.array([outside, along])
            direction = (np.array([1.0, 0.0]) if wall < 2 else np.array([0.0, 1.0])) * self.rng.choice([-1, 1])
            self.events.append((self._next_start_s, centre, direction))
            self._next_start_s += self._gap_s()
        duration = self.config.shadow_duration_s
        self.events = [e for e in self.events if e[0] + duration > time_s]  # the ended ones are gone
        shown = []
        for start, centre, direction in self.events:
            age = time_s - start
            if 0.0 <= age < duration:
                fade = min(1.0, age / SHADOW_FADE_S, (duration - age) / SHADOW_FADE_S)
                shown.append((fade, centre + direction * SHADOW_DRIFT_MPS * age, direction))
        return shown

    def gain(self, time_s: float, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray | None:
        """(H, W) gain of the shadows at `time_s`, None when there is none."""
        shown = self.active(time_s)
        if not shown:
            return None
        gain = np.ones(x_m.shape, dtype=np.float32)
        sigma2 = (self.config.shadow_size_m / 2.0) ** 2
        for fade, centre, _ in shown:
            d2 = (x_m - centre[0]) ** 2 + (y_m - centre[1]) ** 2
            gain *= 1.0 - self.config.shadow_depth_fraction * fade * np.exp(-0.5 * d2 / sigma2)
        return gain


class Lighting:
    """The gain the room's light puts on a frame at a time: steady field x flicker x shadows."""

    def __init__(self, config: ImagingConfig, camera, arena_size_m: float, seed: int):
        self.config = config
        self.static = static_gain(config, camera, arena_size_m, np.random.default_rng([seed, 3511]))
        self.flicker = Flicker(config, camera.height_px, np.random.default_rng([seed, 3517])) \
            if config.flicker_fraction else None
        self.shadows = Shadows(config, arena_size_m, np.random.default_rng([seed, 3527])) \
            if config.shadow_rate_per_min else None
        self._floor = floor_points_m(camera) if self.shadows else None

    def gain(self, time_s: float) -> np.ndarray:
        """(H, W) float32 gain for the frame exposed at `time_s`."""
        gain = self.static
        if self.flicker is not None:
            gain = gain * self.flicker.gain(time_s)[:, None]
        if self.shadows is not None and self._floor is not None:  # both or neither
            shadow = self.shadows.gain(time_s, *self._floor)
            if shadow is not None:
                gain = gain * shadow
        return gain


def add_noise(image: np.ndarray, read_sigma: float, shot_sigma_at_white: float,
              rng: np.random.Generator) -> np.ndarray:
    """uint8 image plus Gaussian read noise and signal-dependent shot noise (variance proportional to the value).
    The normal draws are OpenCV's (five times as fast as numpy's here, for 2.4 M values a frame), its global
    generator seeded from `rng` for each frame, so that frames stay reproducible; nothing else in the project
    draws from OpenCV's generator."""
    import cv2

    sigma_by_level = np.sqrt(read_sigma**2 + shot_sigma_at_white**2 * np.arange(256, dtype=np.float32) / 255.0)
    noisy = np.empty(image.shape, dtype=np.float32)  # in place from here
    cv2.setRNGSeed(int(rng.integers(2**31 - 1)))
    # One channel: randn's scalar sigma is per channel. OpenCV takes scalars here; its stubs list arrays only.
    cv2.randn(noisy.reshape(image.shape[0], -1), 0.0, 1.0)  # type: ignore[call-overload]
    noisy *= cv2.LUT(image, sigma_by_level)
    noisy += image
    np.rint(noisy, out=noisy)
    np.clip(noisy, 0, 255, out=noisy)
    return noisy.astype(np.uint8)


def jpeg_round_trip(image: np.ndarray, quality: int) -> np.ndarray:
    """The image after JPEG compression at `quality` (1..100) and decompression (OpenCV's codec)."""
    import cv2

    ok, encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("OpenCV could not JPEG-encode the frame")
    decoded = cv2.imdecode(encoded, cv2.IMREAD_COLOR)
    if decoded is None:
        raise RuntimeError("OpenCV could not decode the JPEG frame it encoded")
    return decoded
