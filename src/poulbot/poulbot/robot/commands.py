"""The checks that a robot command (cmd_vel, LED pattern, call) passes where it enters a robot: the real robot's
bridge and the simulators run the same ones, so that a value one of them refuses is refused by all.

What is refused and what is clamped:
- cmd_vel: a NaN or infinite linear.x or angular.z is refused (the caller stops the robot: a command it cannot
  read must not leave the previous one running); finite speeds beyond the robot's limits are clamped to them,
  as a robot driver does (the behaviour asks for "as fast as allowed" by asking for more).
- LED pattern: every field is refused outside its range (intensity and colours in 0..1, blink period 0 or up to
  BLINK_PERIOD_MAX_S, 72 colours), NaN included: a pattern is a stimulus, and showing the chicks another one
  than the experiment asked for (clamped) would go unnoticed. The previous pattern stays on.
- Call: refused outside its range (action PLAY or STOP, volume 0..1, frequency, duration, rate, repetitions
  below), NaN included, for the same reason; a refused call does not stop the one playing.

Each check raises CommandError, whose `kind` is the refusal's kind for health_of(node).refuse and whose text
names the field, the value and the range. Plain Python on duck-typed messages (anything with the fields)."""
from __future__ import annotations

import math
import operator
from typing import Any

from poulbot.robot.body import LED_RING_COUNT, LEDS_PER_RING

# Longest blink period and call duration: what the reference table's int16 millisecond words carry.
BLINK_PERIOD_MAX_S = 32.767
CALL_DURATION_MAX_S = 32.767
CALL_FREQUENCY_MAX_HZ = 20_000.0  # beyond what a chick hears (and the robot's speaker plays)
CALL_RATE_MAX_HZ = 100.0
CALL_REPETITIONS_MAX = 32_767  # the table's int16 word; 0 = until stopped
LED_COUNT = LED_RING_COUNT * LEDS_PER_RING
ACTION_PLAY, ACTION_STOP = 0, 1  # SoundCall's constants

KIND_CMD_VEL = "cmd_vel not finite"
KIND_LEDS = "leds out of range"
KIND_CALL = "call out of range"


class CommandError(ValueError):
    """A command refused: `kind` for the refusal counters, the text says which field and its range."""

    def __init__(self, kind: str, detail: str):
        super().__init__(detail)
        self.kind = kind


def _number(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        return math.nan


def _in_range(kind: str, name: str, value: Any, low: float, high: float, unit: str = "", note: str = "") -> float:
    number = _number(value)
    if not low <= number <= high:  # (False for NaN)
        raise CommandError(kind, f"{name} = {value!r}{' ' + unit if unit else ''} is outside [{low:g}, {high:g}]"
                                 f"{' ' + unit if unit else ''}{note}; message ignored")
    return number


def check_twist(linear_mps: Any, angular_radps: Any, max_linear_mps: float,
                max_angular_radps: float) -> tuple[float, float]:
    """(linear, angular) clamped to the limits; CommandError (the caller stops the robot) if not finite."""
    linear, angular = _number(linear_mps), _number(angular_radps)
    for name, value in (("linear.x", linear), ("angular.z", angular)):
        if not math.isfinite(value):
            raise CommandError(KIND_CMD_VEL, f"cmd_vel {name} = {value} is not a finite speed; robot stopped")
    return (min(max(linear, -max_linear_mps), max_linear_mps),
            min(max(angular, -max_angular_radps), max_angular_radps))


def check_leds(message: Any) -> tuple[list[tuple[float, float, float]], float, float]:
    """(72 (r, g, b) in 0..1, intensity in 0..1, blink period in s) of a LedPattern, or CommandError."""
    intensity = _in_range(KIND_LEDS, "intensity", message.intensity, 0.0, 1.0)
    blink_s = _in_range(KIND_LEDS, "blink_period_s", message.blink_period_s, 0.0, BLINK_PERIOD_MAX_S, "s",
                        " (0 = steady)")
    colors = list(message.colors)
    if len(colors) != LED_COUNT:
        raise CommandError(KIND_LEDS, f"colors has {len(colors)} entries, a pattern needs {LED_COUNT} "
                                      "(3 rings of 24); message ignored")
    rgb: list[tuple[float, float, float]] = []
    for index, color in enumerate(colors):
        r, g, b = (_in_range(KIND_LEDS, f"colors[{index}].{channel}", getattr(color, channel), 0.0, 1.0)
                   for channel in ("r", "g", "b"))
        rgb.append((r, g, b))
    return rgb, intensity, blink_s


def check_call(message: Any) -> bool:
    """True for a call to play (its fields in range), False for a stop; CommandError otherwise."""
    action = message.action
    if action == ACTION_STOP:
        return False
    if action != ACTION_PLAY:
        raise CommandError(KIND_CALL, f"action = {action!r} is neither ACTION_PLAY ({ACTION_PLAY}) nor ACTION_STOP "
                                      f"({ACTION_STOP}); message ignored")
    _in_range(KIND_CALL, "volume", message.volume, 0.0, 1.0)
    _in_range(KIND_CALL, "frequency_hz", message.frequency_hz, 0.0, CALL_FREQUENCY_MAX_HZ, "Hz",
              " (0 = the sound's own)")
    _in_range(KIND_CALL, "duration_s", message.duration_s, 0.0, CALL_DURATION_MAX_S, "s")
    _in_range(KIND_CALL, "repetition_rate_hz", message.repetition_rate_hz, 0.0, CALL_RATE_MAX_HZ, "Hz")
    try:
        repetitions = operator.index(message.repetitions)
    except TypeError:
        repetitions = None
    if repetitions is None or not 0 <= repetitions <= CALL_REPETITIONS_MAX:
        raise CommandError(KIND_CALL, f"repetitions = {message.repetitions!r} is outside [0, {CALL_REPETITIONS_MAX}] "
                                      "(0 = until stopped); message ignored")
    return True
