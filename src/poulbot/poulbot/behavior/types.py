"""What a behaviour sees (Observation) and what it asks of the robot (Command), in SI units and the arena frame.
Plain data: the node fills an Observation from its topics and turns a Command into messages."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from poulbot.robot.led_patterns import LedPatternSpec

IR_SENSOR_COUNT = 24  # marXbot base: sensor 0 forward, counter-clockwise (poulbot_msgs/Proximity)


class EventKind(str, Enum):
    """Every kind of experiment event the runner and the behaviour node emit. The value is what goes on the
    wire (the `kind` entry of poulbot_msgs/ExperimentEvent's data, and the log), so a member compares equal to
    its string and prints as it."""

    SESSION_START = "session_start"
    SESSION_END = "session_end"
    TRIAL_START = "trial_start"
    TRIAL_END = "trial_end"
    BEHAVIOR_CHANGE = "behavior_change"
    THRESHOLD_CROSSED = "threshold_crossed"
    SAFETY_STOP = "safety_stop"
    SAFETY_CLEAR = "safety_clear"
    CALL = "call"
    INFO = "info"
    PAUSE = "pause"  # the node's pause service
    RESUME = "resume"

    def __str__(self) -> str:  # Python 3.11+ would print "EventKind.PAUSE" for a str mix-in otherwise
        return self.value

    def __format__(self, format_spec: str) -> str:  # the value in f-strings too, as str's
        return str.__format__(self.value, format_spec)


def _default_bearings() -> np.ndarray:
    return 2 * np.pi * np.arange(IR_SENSOR_COUNT) / IR_SENSOR_COUNT


@dataclass
class Observation:
    """The robot's perception at one control tick. Ages are in seconds; +inf means never received."""

    time_s: float = 0.0
    pose: np.ndarray | None = None              # (x, y, heading), arena frame
    pose_age_s: float = math.inf
    group_count: int = 0
    group_centre_m: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    group_dispersion_m: float = math.nan
    robot_group_distance_m: float = math.nan
    tracking_age_s: float = math.inf
    chick_positions_m: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    ir_ranges_m: np.ndarray = field(default_factory=lambda: np.full(IR_SENSOR_COUNT, np.inf))
    ir_bearings_rad: np.ndarray = field(default_factory=_default_bearings)
    proximity_age_s: float = math.inf
    link_lost: bool = False                     # the robot (bridge) reports its link down
    distress_call_m: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))  # latest distress call
    distress_call_age_s: float = math.inf

    @property
    def group_known(self) -> bool:
        return self.group_count > 0 and bool(np.all(np.isfinite(self.group_centre_m)))


@dataclass(frozen=True)
class LedCommand:
    """One colour on all 72 LEDs of the three rings (the patterns of the paper are one colour, steady or
    blinking), or, with `pattern`, an experiment's spatial pattern (its colours, rotation and blink; `intensity`
    scales its own); `pattern_name` names it for the record."""

    pattern_name: str = "imprinting"
    rgb: tuple[float, float, float] = (1.0, 0.0, 0.0)
    intensity: float = 1.0
    blink_period_s: float = 0.0
    pattern: LedPatternSpec | None = None


@dataclass(frozen=True)
class CallCommand:
    """Play (or stop) a sound: repetitions 0 = repeat until stopped."""

    play: bool = True
    sound_name: str = "maternal"
    volume: float = 0.8
    duration_s: float = 0.3
    repetition_rate_hz: float = 1.0
    repetitions: int = 0


@dataclass
class Command:
    """A primitive's answer. None = no opinion: a motion primitive sets the twist, a signal primitive sets LEDs
    or a call, and the composition merges them."""

    linear_mps: float | None = None
    angular_radps: float | None = None
    leds: LedCommand | None = None
    call: CallCommand | None = None

    @property
    def has_motion(self) -> bool:
        return self.linear_mps is not None

    @staticmethod
    def stop() -> "Command":
        return Command(0.0, 0.0)
