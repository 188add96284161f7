"""How the simulated chicks look: each chick's size (spread within the group, growth with age in days) and the
colour and brightness of its down, drawn once per arena from the scenario's seed.

Sources and assumptions:
- Growth: body mass of young layer-type chicks, midpoints of the ranges 34-40 g on day 1, 71-85 g on day 7,
  113-128 g on day 14, 156-170 g on day 21, 198-213 g on day 28 (Chicken weight management guide,
  https://sciencemind.blog/chicken-weight-management-guide; layer guides give figures of the same order, broilers
  grow about twice as fast). Between the days, mass is interpolated linearly.
- Length from mass: isometric growth, length ~ mass^(1/3) and the area seen from above ~ mass^(2/3)
  (ASSUMPTION: young chicks' legs and necks grow faster than isometry, their down less).
- The simulator's default chick body (a 8 cm capsule with a head, poulbot.sim.mujoco_arena) is taken to be a
  day-old chick (ASSUMPTION), so `age_days` = REFERENCE_AGE_DAYS leaves it unchanged.
- Spread in size: flock uniformity targets of about +-10 % body mass around the mean for most birds (a
  coefficient of variation near 8-10 %) give a length CV of about a third of that, 3 % (isometry again).
- Colour: yellow down (the simulator's CHICK_COLOUR); some chicks darker (buff or brown down, as in brown-egg
  hybrids' females or mixed breeds): `dark_fraction` of them with `dark_rgb` (ASSUMPTION: a plausible buff-brown,
  not measured on footage).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GROWTH_DAYS = np.array([1.0, 7.0, 14.0, 21.0, 28.0])
GROWTH_MASS_G = np.array([37.0, 78.0, 120.5, 163.0, 205.5])
REFERENCE_AGE_DAYS = 1.0
YELLOW_DOWN_RGB = (1.0, 0.93, 0.6)
BUFF_DOWN_RGB = (0.62, 0.46, 0.27)


def chick_mass_g(age_days: float | np.ndarray) -> np.ndarray:
    """Mean body mass of a layer-type chick `age_days` old (the cited table; day 0 counts as day 1)."""
    return np.interp(age_days, GROWTH_DAYS, GROWTH_MASS_G)


def length_scale(age_days: float, reference_age_days: float = REFERENCE_AGE_DAYS) -> float:
    """Body length at `age_days` relative to the reference age (isometric: the cube root of the mass ratio)."""
    if age_days == reference_age_days:
        return 1.0
    return float((chick_mass_g(age_days) / chick_mass_g(reference_age_days)) ** (1.0 / 3.0))


def _check(name: str, value: float, low: float, high: float) -> None:
    if not low <= value <= high:
        raise ValueError(f"appearance {name} {value!r} outside {low:g}..{high:g}")


@dataclass(frozen=True)
class ChickAppearance:
    """The scenario's `chicks.appearance`: all spreads 0 and the reference age give today's identical chicks."""

    age_days: float = REFERENCE_AGE_DAYS  # days since hatching; sizes follow the growth table
    size_cv: float = 0.0  # coefficient of variation of body length within the group (fraction)
    brightness_cv: float = 0.0  # coefficient of variation of the down's brightness (fraction)
    dark_fraction: float = 0.0  # fraction of chicks with darker (buff) down
    dark_rgb: tuple[float, float, float] = BUFF_DOWN_RGB  # their down's colour, RGB in 0..1

    def __post_init__(self) -> None:
        _check("age_days", self.age_days, 0.0, float(GROWTH_DAYS[-1]))
        _check("size_cv", self.size_cv, 0.0, 0.3)
        _check("brightness_cv", self.brightness_cv, 0.0, 0.3)
        _check("dark_fraction", self.dark_fraction, 0.0, 1.0)
        if len(self.dark_rgb) != 3 or not all(0.0 <= c <= 1.0 for c in self.dark_rgb):
            raise ValueError(f"appearance dark_rgb {self.dark_rgb!r}: expected three values in 0..1")

    @property
    def varies(self) -> bool:
        return bool(self.size_cv or self.brightness_cv or self.dark_fraction)


@dataclass(frozen=True)
class ChickLooks:
    """Per chick: body length relative to the default body, and the down's RGB in 0..1."""

    length_scale: np.ndarray  # (N,)
    rgb: np.ndarray  # (N, 3)


def chick_looks(appearance: ChickAppearance, count: int, seed: int) -> ChickLooks:
    """Each of `count` chicks' size and colour, from its own generator (so that the behaviour's draws do not
    change when appearance does). Sizes and brightness are normal, truncated at 2.5 standard deviations."""
    scale = np.full(count, length_scale(appearance.age_days))
    rgb = np.tile(np.asarray(YELLOW_DOWN_RGB, dtype=float), (count, 1))
    if not appearance.varies or count == 0:
        return ChickLooks(scale, rgb)
    rng = np.random.default_rng([seed, 52361])
    scale = scale * (1.0 + appearance.size_cv * np.clip(rng.standard_normal(count), -2.5, 2.5))
    dark = rng.random(count) < appearance.dark_fraction
    rgb[dark] = appearance.dark_rgb
    brightness = 1.0 + appearance.brightness_cv * np.clip(rng.standard_normal(count), -2.5, 2.5)
    return ChickLooks(scale, np.clip(rgb * brightness[:, None], 0.0, 1.0))
