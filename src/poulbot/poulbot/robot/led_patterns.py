"""Spatial and moving LED patterns of the robot's rings: what an experiment YAML declares under `led_patterns:`,
checked, and the colours of every LED at a time (pure numpy). The simulator shows `colours_at(t)`; the robot's
program turns and blinks the rings itself from what the bridge sends once per ring (`ring_commands`), with the
same rule: LED 0 faces forward, indices run counter-clockwise seen from above, a ring turning at +r rev/s
counter-clockwise shows at time t the colour that LED i had at 0 on LED i + floor(r * t * LEDS_PER_RING) (clockwise:
i - floor(|r| * t * LEDS_PER_RING)), and a blinking ring is lit for the first half of each period.

    led_patterns:
      imprinting_spin:
        colour: [0, 0, 0]                 # every LED's base colour, r g b in 0..1 (default off)
        intensity: 1.0                    # 0..1, scales every colour
        blink_period_s: 0                 # 0 = steady, else lit for the first half of each period
        rotation: {speed_rps: 0.5, direction: counter_clockwise}   # or clockwise; speed 0 = still
        rings:                            # per ring (0 = top), overriding the above for that ring
          2: {colour: [0, 0, 1], blink_period_s: 1.0, rotation: {speed_rps: 0.25, direction: clockwise}}
        sectors:                          # arcs from from_deg to to_deg, counter-clockwise from the front
          - {from_deg: -45, to_deg: 45, colour: [1, 0, 0], rings: [0, 1]}   # rings: default all
        leds:                             # single LEDs, painted last
          - {ring: 0, led: 12, colour: [0, 1, 0]}

Patterns, rings, sectors and LEDs are painted in that order; each refusal names the file, the key and the range.
"""
from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from poulbot.robot.body import LED_RING_COUNT, LEDS_PER_RING
from poulbot.robot.commands import BLINK_PERIOD_MAX_S, KIND_LEDS, CommandError, check_leds

MAX_ROTATION_RPS = 5.0  # what the robot program turns (its int16 mrev/s word, and 24 LEDs x 5 rev/s = 120 steps/s)
DIRECTIONS = {"counter_clockwise": 1.0, "clockwise": -1.0}
_PATTERN_KEYS = ("colour", "intensity", "blink_period_s", "rotation", "rings", "sectors", "leds")
_RING_KEYS = ("colour", "blink_period_s", "rotation")


class LedPatternError(ValueError):
    """A pattern that cannot be shown; the text names the file, the key, the value and what is accepted."""


@dataclass(frozen=True, eq=False)  # (compared by identity: an experiment's pattern is one object)
class LedPatternSpec:
    name: str
    colours: np.ndarray  # (rings, leds per ring, 3) base colours in 0..1
    rotation_rps: np.ndarray  # (rings,), positive = counter-clockwise seen from above
    blink_period_s: np.ndarray  # (rings,), 0 = steady
    intensity: float = 1.0

    @property
    def moving(self) -> bool:
        return bool(np.any(self.rotation_rps != 0) or np.any(self.blink_period_s > 0))

    def colours_at(self, time_s: float) -> np.ndarray:
        """(rings x leds, 3) colours at `time_s` (turned and blinked; intensity not applied)."""
        rings, leds = self.colours.shape[:2]
        turned_leds = np.floor(np.abs(self.rotation_rps) * time_s * leds)  # whole LEDs, as the robot steps
        shift = (np.sign(self.rotation_rps) * turned_leds).astype(int) % leds  # (rings,)
        source = (np.arange(leds)[None, :] - shift[:, None]) % leds  # LED i shows what LED i - shift had
        turned = np.take_along_axis(self.colours, source[:, :, None], axis=1)
        period = self.blink_period_s
        lit = (period <= 0) | (np.mod(time_s, np.where(period > 0, period, 1.0)) < period / 2)
        return (turned * lit[:, None, None]).reshape(rings * leds, 3)

    def ring_commands(self) -> list[tuple[float, float, list[float]]]:
        """(blink period s, rotation rev/s, 3 x leds colour values with intensity applied) per ring: the bridge's
        set_leds arguments, from which the robot's program turns and blinks the ring itself."""
        return [(float(self.blink_period_s[r]), float(self.rotation_rps[r]),
                 (self.colours[r] * self.intensity).ravel().tolist()) for r in range(self.colours.shape[0])]


# --- reading the YAML -----------------------------------------------------------------------------------------------

class _Reader:
    def __init__(self, source: str, name: str):
        self.source, self.name = source, name

    def fail(self, key: str, problem: str) -> LedPatternError:
        return LedPatternError(f"{self.source}: led_patterns.{self.name}{'.' + key if key else ''}: {problem}")

    def mapping(self, value: Any, key: str, allowed: tuple[str, ...]) -> Mapping:
        if not isinstance(value, Mapping):
            raise self.fail(key, f"expected a mapping ({', '.join(allowed)}), got {value!r}")
        unknown = sorted(str(k) for k in value if k not in allowed)
        if unknown:
            raise self.fail(key, f"unknown keys {unknown} (allowed: {', '.join(allowed)})")
        return value

    def number(self, value: Any, key: str, low: float, high: float, unit: str = "") -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
            raise self.fail(key, f"{value!r} is outside [{low:g}, {high:g}]{' ' + unit if unit else ''}")
        return float(value)

    def index(self, value: Any, key: str, count: int, what: str) -> int:
        try:
            index = operator.index(value) if not isinstance(value, bool) else -1
        except TypeError:
            index = -1
        if not 0 <= index < count:
            raise self.fail(key, f"{value!r} is not a {what} number in [0, {count - 1}]")
        return index

    def colour(self, value: Any, key: str) -> np.ndarray:
        if not isinstance(value, (list, tuple)) or len(value) != 3:
            raise self.fail(key, f"expected [r, g, b] in 0..1, got {value!r}")
        return np.array([self.number(c, f"{key}[{i}]", 0.0, 1.0) for i, c in enumerate(value)])

    def rotation(self, value: Any, key: str) -> float:
        body = self.mapping(value, key, ("speed_rps", "direction"))
        speed = self.number(body.get("speed_rps", 0.0), f"{key}.speed_rps", 0.0, MAX_ROTATION_RPS, "rev/s")
        direction = body.get("direction", "counter_clockwise")
        if direction not in DIRECTIONS:
            raise self.fail(f"{key}.direction", f"{direction!r} is not one of {', '.join(DIRECTIONS)}")
        return speed * DIRECTIONS[direction]

    def ring_settings(self, body: Mapping, key: str, colours, rotation, blink, rings: list[int]) -> None:
        """The keys a whole pattern and a ring share, written into the arrays for `rings`."""
        prefix = f"{key}." if key else ""
        if "colour" in body:
            colours[rings] = self.colour(body["colour"], f"{prefix}colour")
        if "blink_period_s" in body:
            blink[rings] = self.number(body["blink_period_s"], f"{prefix}blink_period_s", 0.0, BLINK_PERIOD_MAX_S,
                                       "s (0 = steady)")
        if "rotation" in body:
            rotation[rings] = self.rotation(body["rotation"], f"{prefix}rotation")

    def sector(self, body: Any, key: str, colours) -> None:
        body = self.mapping(body, key, ("from_deg", "to_deg", "colour", "rings"))
        for needed in ("from_deg", "to_deg", "colour"):
            if needed not in body:
                raise self.fail(key, f"needs {needed} (a sector is from_deg, to_deg, colour, optional rings)")
        start = self.number(body["from_deg"], f"{key}.from_deg", -360.0, 360.0, "deg")
        end = self.number(body["to_deg"], f"{key}.to_deg", start, start + 360.0, "deg (from from_deg, at most a "
                                                                                "full turn)")
        rings = body.get("rings", list(range(LED_RING_COUNT)))
        if not isinstance(rings, list) or not rings:
            raise self.fail(f"{key}.rings", f"expected a list of ring numbers, got {rings!r}")
        rings = [self.index(r, f"{key}.rings[{i}]", LED_RING_COUNT, "ring") for i, r in enumerate(rings)]
        angles = np.arange(LEDS_PER_RING) * 360.0 / LEDS_PER_RING
        inside = np.mod(angles - start, 360.0) <= end - start + 1e-9
        colours[np.ix_(rings, np.flatnonzero(inside))] = self.colour(body["colour"], f"{key}.colour")

    def led(self, body: Any, key: str, colours) -> None:
        body = self.mapping(body, key, ("ring", "led", "colour"))
        if not {"ring", "led", "colour"} <= set(body):
            raise self.fail(key, "needs ring, led and colour")
        ring = self.index(body["ring"], f"{key}.ring", LED_RING_COUNT, "ring")
        colours[ring, self.index(body["led"], f"{key}.led", LEDS_PER_RING, "LED")] = \
            self.colour(body["colour"], f"{key}.colour")

    def pattern(self, doc: Any) -> LedPatternSpec:
        doc = self.mapping(doc, "", _PATTERN_KEYS)
        colours = np.zeros((LED_RING_COUNT, LEDS_PER_RING, 3))
        rotation, blink = np.zeros(LED_RING_COUNT), np.zeros(LED_RING_COUNT)
        every_ring = list(range(LED_RING_COUNT))
        self.ring_settings(doc, "", colours, rotation, blink, every_ring)
        rings = doc.get("rings") or {}
        if not isinstance(rings, Mapping):
            raise self.fail("rings", f"expected a mapping of ring number -> settings, got {rings!r}")
        for ring, body in rings.items():
            index = self.index(ring, f"rings.{ring}", LED_RING_COUNT, "ring")
            self.ring_settings(self.mapping(body, f"rings.{ring}", _RING_KEYS), f"rings.{ring}", colours, rotation,
                               blink, [index])
        for key in ("sectors", "leds"):
            items = doc.get(key) or []
            if not isinstance(items, list):
                raise self.fail(key, f"expected a list, got {items!r}")
            for i, item in enumerate(items):
                (self.sector if key == "sectors" else self.led)(item, f"{key}[{i}]", colours)
        intensity = self.number(doc.get("intensity", 1.0), "intensity", 0.0, 1.0)
        return LedPatternSpec(self.name, colours, rotation, blink, intensity)


def pattern_from_dict(name: str, doc: Any, source: str = "<experiment>") -> LedPatternSpec:
    return _Reader(source, name).pattern(doc)


def patterns_from_dict(doc: Any, source: str = "<experiment>") -> dict[str, LedPatternSpec]:
    """The `led_patterns:` section of an experiment (None = no patterns); LedPatternError naming file and key."""
    if doc is None:
        return {}
    if not isinstance(doc, Mapping):
        raise LedPatternError(f"{source}: led_patterns: expected a mapping of pattern name -> pattern, got {doc!r}")
    return {str(name): pattern_from_dict(str(name), body, source) for name, body in doc.items()}


# --- LedPattern messages --------------------------------------------------------------------------------------------

def _ring_values(message: Any, field: str, low: float, high: float, unit: str) -> list[float]:
    """A LedPattern's per-ring field (absent in an older message type: zeros); CommandError outside [low, high]."""
    values = list(getattr(message, field, [0.0] * LED_RING_COUNT))
    if len(values) != LED_RING_COUNT:
        raise CommandError(KIND_LEDS, f"{field} has {len(values)} entries, a pattern needs {LED_RING_COUNT}; "
                                      "message ignored")
    for ring, value in enumerate(values):
        if not (math.isfinite(value) and low <= value <= high):
            raise CommandError(KIND_LEDS, f"{field}[{ring}] = {value!r} {unit} is outside [{low:g}, {high:g}] "
                                          f"{unit}; message ignored")
    return [float(v) for v in values]


def check_ring_rotations(message: Any) -> list[float]:
    """The per-ring rotation (rev/s, + counter-clockwise) of a LedPattern: its `ring_rotation_rps` where the message
    type has that field, else still rings; CommandError (an LED refusal) outside +-MAX_ROTATION_RPS or not finite."""
    return _ring_values(message, "ring_rotation_rps", -MAX_ROTATION_RPS, MAX_ROTATION_RPS, "rev/s")


def check_ring_blinks(message: Any, blink_period_s: float) -> list[float]:
    """The per-ring blink period (s, 0 = steady) of a checked LedPattern: its `ring_blink_period_s`, a ring's 0
    meaning the message's `blink_period_s`; CommandError outside [0, BLINK_PERIOD_MAX_S]."""
    rings = _ring_values(message, "ring_blink_period_s", 0.0, BLINK_PERIOD_MAX_S, "s")
    return [period if period > 0 else blink_period_s for period in rings]


def pattern_from_message(message: Any) -> LedPatternSpec:
    """A checked LedPattern message as a pattern the simulator shows over time (blink and rotation included)."""
    rgb, intensity, blink_s = check_leds(message)
    rotations = check_ring_rotations(message)
    blinks = check_ring_blinks(message, blink_s)
    return LedPatternSpec(str(message.pattern_name), np.array(rgb).reshape(LED_RING_COUNT, LEDS_PER_RING, 3),
                          np.array(rotations), np.array(blinks), intensity)
