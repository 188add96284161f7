"""The robot's basic behaviours (paper, section IV; DESIGN.md "Behaviour"). Each is a small class with its
parameters in a dataclass (`params`, changeable between two steps) and one verb, `step(observation, dt_s)`,
returning a Command. Motion primitives set the twist; signal primitives (calling, colour pattern) set the LEDs
or a call only when what they show changes. `done` says when a primitive has reached its end (at the goal,
the group joined, rested long enough); the composition decides what follows."""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Mapping

import numpy as np

from poulbot.arena import Arena
from poulbot.behavior.proximity import bearing_offsets, sector
from poulbot.behavior.random_walk import RandomWalk
from poulbot.behavior.types import CallCommand, Command, LedCommand, Observation
from poulbot.robot.led_patterns import LedPatternSpec


def _heading_error(pose: np.ndarray, target_m) -> float:
    bearing = math.atan2(target_m[1] - pose[1], target_m[0] - pose[0])
    return math.atan2(math.sin(bearing - pose[2]), math.cos(bearing - pose[2]))


def _steer(pose: np.ndarray, target_m, speed_mps: float, turn_gain: float, max_turn_radps: float) -> Command:
    """Head for `target_m`: turn in proportion to the heading error, and drive only as much as the robot faces
    it (in place when it faces away), so that it never drives off sideways."""
    error = _heading_error(pose, target_m)
    angular = float(np.clip(turn_gain * error, -max_turn_radps, max_turn_radps))
    return Command(speed_mps * max(0.0, math.cos(error)) ** 2, angular)


class Primitive:
    kind = "motion"  # or "signal"
    Params: type = object

    def __init__(self, params=None):
        self.params = params if params is not None else self.Params()
        self.reset()

    def reset(self) -> None:
        """Called when the primitive becomes active."""
        self.elapsed_s = 0.0

    @property
    def done(self) -> bool:
        return False

    def step(self, observation: Observation, dt_s: float) -> Command:
        raise NotImplementedError


@dataclass
class ObstacleAvoidanceParams:
    avoid_distance_m: float = 0.10   # an IR reading closer than this in front makes the robot turn away
    stop_distance_m: float = 0.03    # ... and below this it only turns
    sector_half_width_rad: float = 1.2
    speed_mps: float = 0.08
    turn_rate_radps: float = 1.5


class ObstacleAvoidance(Primitive):
    """Turn away from the nearest thing the IR sensors see ahead (wall, chick or robot), slowing as it nears."""

    Params = ObstacleAvoidanceParams

    def nearest_ahead(self, observation: Observation) -> tuple[float, float]:
        """(range, signed bearing) of the nearest reading in the front sector; (+inf, 0) if none."""
        p = self.params
        front = sector(observation.ir_bearings_rad, 0.0, p.sector_half_width_rad)
        ranges = np.where(front, observation.ir_ranges_m, np.inf)
        index = int(np.argmin(ranges))
        if not np.isfinite(ranges[index]):
            return math.inf, 0.0
        return float(ranges[index]), float(bearing_offsets(observation.ir_bearings_rad[index:index + 1], 0.0)[0])

    def active(self, observation: Observation) -> bool:
        return self.nearest_ahead(observation)[0] < self.params.avoid_distance_m

    def step(self, observation: Observation, dt_s: float) -> Command:
        self.elapsed_s += dt_s
        p = self.params
        distance, bearing = self.nearest_ahead(observation)
        if distance >= p.avoid_distance_m:
            return Command(p.speed_mps, 0.0)
        room = (distance - p.stop_distance_m) / max(p.avoid_distance_m - p.stop_distance_m, 1e-6)
        away = -1.0 if bearing > 0 else 1.0  # obstacle on the left: turn right (dead ahead: turn left)
        return Command(p.speed_mps * float(np.clip(room, 0.0, 1.0)), away * p.turn_rate_radps)


@dataclass
class WallFollowingParams:
    side: int = 1                    # +1: wall on the left, -1: on the right
    distance_m: float = 0.06         # IR range to keep to the wall
    speed_mps: float = 0.08
    gain_radps_per_m: float = 8.0
    angle_gain_radps_per_m: float = 15.0
    turn_rate_radps: float = 1.0


class WallFollowing(Primitive):
    """Keep the wall on one side at a set IR range; turn away at an inner corner, towards the side to find
    the wall again when it is lost."""

    Params = WallFollowingParams

    def step(self, observation: Observation, dt_s: float) -> Command:
        self.elapsed_s += dt_s
        p = self.params
        side = 1.0 if p.side >= 0 else -1.0
        bearings, ranges = observation.ir_bearings_rad, observation.ir_ranges_m
        front = float(np.min(np.where(sector(bearings, 0.0, 0.5), ranges, np.inf)))
        beside = float(np.min(np.where(sector(bearings, side * math.pi / 2, 0.6), ranges, np.inf)))
        if front < 2.0 * p.distance_m:
            return Command(0.25 * p.speed_mps, -side * p.turn_rate_radps)
        if not np.isfinite(beside):
            return Command(p.speed_mps, side * 0.5 * p.turn_rate_radps)
        # Distance error, plus the wall's angle (a front-side ray longer than the rear-side one: heading away),
        # which damps the weave a distance term alone would make.
        ahead = float(np.min(np.where(sector(bearings, side * math.pi / 3, 0.2), ranges, np.inf)))
        behind = float(np.min(np.where(sector(bearings, side * 2 * math.pi / 3, 0.2), ranges, np.inf)))
        angle_term = p.angle_gain_radps_per_m * (ahead - behind) if np.isfinite(ahead) and np.isfinite(behind) else 0.0
        angular = float(np.clip(side * (p.gain_radps_per_m * (beside - p.distance_m) + angle_term),
                                -p.turn_rate_radps, p.turn_rate_radps))
        return Command(p.speed_mps, angular)


@dataclass
class GoalFollowingParams:
    target_m: tuple[float, float] = (2.7, 2.7)  # set by the composition from a named point
    speed_mps: float = 0.08
    arrival_radius_m: float = 0.15
    slow_radius_m: float = 0.3       # slows down linearly inside this distance
    turn_gain: float = 2.0
    turn_rate_radps: float = 1.5


class GoalFollowing(Primitive):
    """Drive to a point of the arena and stop there."""

    Params = GoalFollowingParams

    def reset(self) -> None:
        super().reset()
        self.distance_m = math.inf

    @property
    def done(self) -> bool:
        return self.distance_m < self.params.arrival_radius_m

    def step(self, observation: Observation, dt_s: float) -> Command:
        self.elapsed_s += dt_s
        p = self.params
        if observation.pose is None:
            return Command.stop()
        self.distance_m = float(np.hypot(p.target_m[0] - observation.pose[0], p.target_m[1] - observation.pose[1]))
        if self.done:
            return Command.stop()
        speed = p.speed_mps * min(1.0, self.distance_m / max(p.slow_radius_m, 1e-6))
        return _steer(observation.pose, p.target_m, max(speed, 0.2 * p.speed_mps), p.turn_gain, p.turn_rate_radps)


@dataclass
class WaitParams:
    join_distance_m: float = 0.35    # the group has joined when its centre is this close
    face_group: bool = True          # turn on the spot to face the group, showing it the pattern
    turn_rate_radps: float = 0.8


class Wait(Primitive):
    """Stop until the group joins (its centre comes within `join_distance_m`)."""

    Params = WaitParams

    def reset(self) -> None:
        super().reset()
        self.distance_m = math.nan

    @property
    def done(self) -> bool:
        return self.distance_m < self.params.join_distance_m  # False while unknown (NaN)

    def step(self, observation: Observation, dt_s: float) -> Command:
        self.elapsed_s += dt_s
        p = self.params
        self.distance_m = observation.robot_group_distance_m
        if p.face_group and observation.pose is not None and observation.group_known:
            error = _heading_error(observation.pose, observation.group_centre_m)
            if abs(error) > 0.3:
                return Command(0.0, float(np.clip(2.0 * error, -p.turn_rate_radps, p.turn_rate_radps)))
        return Command.stop()


@dataclass
class FetchParams:
    near_distance_m: float = 0.35    # back with the group when its centre is this close
    speed_mps: float = 0.08
    turn_gain: float = 2.0
    turn_rate_radps: float = 1.5


class Fetch(Primitive):
    """Go back towards the group's centre until it is near; stop while the group is unknown."""

    Params = FetchParams

    def reset(self) -> None:
        super().reset()
        self.distance_m = math.nan

    @property
    def done(self) -> bool:
        return self.distance_m < self.params.near_distance_m

    def step(self, observation: Observation, dt_s: float) -> Command:
        self.elapsed_s += dt_s
        p = self.params
        self.distance_m = observation.robot_group_distance_m
        if observation.pose is None or not observation.group_known or self.done:
            return Command.stop()
        return _steer(observation.pose, observation.group_centre_m, p.speed_mps, p.turn_gain, p.turn_rate_radps)


@dataclass
class RestParams:
    duration_s: float = 20.0


class Rest(Primitive):
    """Stand still for a set time."""

    Params = RestParams

    @property
    def done(self) -> bool:
        return self.elapsed_s >= self.params.duration_s

    def step(self, observation: Observation, dt_s: float) -> Command:
        self.elapsed_s += dt_s
        return Command.stop()


@dataclass
class StopParams:
    pass


class Stop(Primitive):
    """Motors held (idle, end of an experiment)."""

    Params = StopParams

    def step(self, observation: Observation, dt_s: float) -> Command:
        self.elapsed_s += dt_s
        return Command.stop()


@dataclass
class CallingParams:
    sound_name: str = "maternal"
    volume: float = 0.8
    duration_s: float = 0.3
    repetition_rate_hz: float = 1.0
    repetitions: int = 0             # 0 = until the behaviour ends


class Calling(Primitive):
    """Emit a call while active; the composition sends `stop_command()` when it ends."""

    kind = "signal"
    Params = CallingParams

    def reset(self) -> None:
        super().reset()
        self._sent: CallCommand | None = None

    def current(self) -> CallCommand:
        p = self.params
        return CallCommand(True, p.sound_name, p.volume, p.duration_s, p.repetition_rate_hz, int(p.repetitions))

    def step(self, observation: Observation, dt_s: float) -> Command:
        self.elapsed_s += dt_s
        call = self.current()
        if call == self._sent:
            return Command()
        self._sent = call
        return Command(call=call)

    def stop_command(self) -> Command:
        return Command(call=CallCommand(play=False, sound_name=self.params.sound_name))


@dataclass
class ColourPatternParams:
    pattern_name: str = "imprinting"
    red: float = 1.0
    green: float = 0.0
    blue: float = 0.0
    intensity: float = 1.0
    blink_period_s: float = 0.0
    # The experiment's `led_patterns:` (set by its parser, not a setting): a pattern_name naming one shows it.
    led_patterns: Mapping[str, LedPatternSpec] = field(default_factory=dict)


class ColourPattern(Primitive):
    """Show one colour, or the experiment's pattern that `pattern_name` names, on the LED rings; the LEDs keep it
    until another pattern is shown."""

    kind = "signal"
    Params = ColourPatternParams

    def reset(self) -> None:
        super().reset()
        self._sent: LedCommand | None = None

    def current(self) -> LedCommand:
        p = self.params
        return LedCommand(p.pattern_name, (p.red, p.green, p.blue), p.intensity, p.blink_period_s,
                          p.led_patterns.get(p.pattern_name))

    def step(self, observation: Observation, dt_s: float) -> Command:
        self.elapsed_s += dt_s
        leds = self.current()
        if leds == self._sent:
            return Command()
        self._sent = leds
        return Command(leds=leds)


class RandomWalkPrimitive(Primitive):
    """The random walk (poulbot.behavior.random_walk) as a primitive: its dataclass holds its parameters."""

    Params = RandomWalk

    def step(self, observation: Observation, dt_s: float) -> Command:
        self.elapsed_s += dt_s
        return self.params.step(observation, dt_s)


# The robot answers a localised distress call (poulbot_audio's `audio/calls`): it turns towards the caller, or
# goes to it, as a mother hen goes to a chick that gives distress calls (isolated chicks' calls bring the hen;
# Collias 2000, Collias & Joos 1953). It reads `distress_call_m` and `distress_call_age_s` of the observation,
# which the behaviour node fills, or a call handed to `hear()`; without a fresh call (older than
# `max_call_age_s`) it stops and is done, so that the composition moves on.
@dataclass
class DistressReactionParams:
    mode: str = "go"                 # "turn": face the caller; "go": drive to it
    approach_distance_m: float = 0.25   # "go" stops this far from the caller (the chick is not run over)
    facing_tolerance_rad: float = 0.2   # "turn" is done when facing within this
    max_call_age_s: float = 5.0      # a call older than this is no longer answered
    speed_mps: float = 0.12
    turn_gain: float = 2.0
    turn_rate_radps: float = 1.5

    def __post_init__(self) -> None:
        if self.mode not in ("turn", "go"):
            raise ValueError(f"distress_reaction mode must be 'turn' or 'go', got {self.mode!r}")


class DistressReaction(Primitive):
    kind = "motion"
    Params = DistressReactionParams

    def reset(self) -> None:
        super().reset()
        self._heard: tuple[np.ndarray, float] | None = None   # (position, time_s) from hear()
        self._done = False
        self.target_m: np.ndarray | None = None

    @property
    def done(self) -> bool:
        return self._done

    def hear(self, position_m, time_s: float) -> None:
        """A distress call at `position_m` heard at `time_s` (observation time base)."""
        self._heard = (np.asarray(position_m, float)[:2], float(time_s))

    def _call(self, observation: Observation) -> tuple[np.ndarray, float] | None:
        position = np.asarray(observation.distress_call_m, float)[:2]
        age = float(observation.distress_call_age_s)
        if self._heard is not None:
            heard_age = observation.time_s - self._heard[1]
            if not np.all(np.isfinite(position)) or heard_age < age:
                position, age = self._heard[0], heard_age
        if not np.all(np.isfinite(position)) or not age <= self.params.max_call_age_s:
            return None
        return position, age

    def step(self, observation: Observation, dt_s: float) -> Command:
        self.elapsed_s += dt_s
        p = self.params
        call = self._call(observation)
        if observation.pose is None or call is None:
            self._done = call is None
            return Command.stop()
        self.target_m = call[0]
        pose = observation.pose
        offset = self.target_m - pose[:2]
        distance = float(np.hypot(*offset))
        error = math.atan2(offset[1], offset[0]) - pose[2]
        error = math.atan2(math.sin(error), math.cos(error))
        angular = float(np.clip(p.turn_gain * error, -p.turn_rate_radps, p.turn_rate_radps))
        if p.mode == "turn" or distance <= p.approach_distance_m:
            self._done = abs(error) <= p.facing_tolerance_rad if p.mode == "turn" else True
            return Command(0.0, 0.0 if self._done else angular)
        self._done = False
        slow = min(1.0, (distance - p.approach_distance_m) / 0.2)
        # drive only as much as it faces the caller: it never drives off sideways
        return Command(p.speed_mps * max(0.2, slow) * max(0.0, math.cos(error)) ** 2, angular)


PRIMITIVES: dict[str, type[Primitive]] = {
    "obstacle_avoidance": ObstacleAvoidance,
    "wall_following": WallFollowing,
    "random_walk": RandomWalkPrimitive,
    "goal_following": GoalFollowing,
    "wait": Wait,
    "fetch": Fetch,
    "rest": Rest,
    "stop": Stop,
    "calling": Calling,
    "colour_pattern": ColourPattern,
    "distress_reaction": DistressReaction,
}


def parameter_names(primitive: str) -> list[str]:
    """The settable parameters of a primitive (the random walk's arena and seed are fixed at construction)."""
    return [f.name for f in fields(PRIMITIVES[primitive].Params) if f.name not in ("arena", "led_patterns")]


def make_primitive(primitive: str, values: dict, arena: Arena | None = None) -> Primitive:
    cls = PRIMITIVES[primitive]
    if cls is RandomWalkPrimitive:
        return cls(RandomWalk(**values) if arena is None else RandomWalk(**values, arena=arena))
    return cls(cls.Params(**values))



# Accepted range of each numeric setting of each primitive, inclusive, in the field's unit: what a manual
# `set_behavior` (or any literal setting) may ask. A setting named like one of the behaviour node's parameters
# takes that parameter's range instead (e.g. speed_mps, turn_rate_radps), so the two never disagree.
SETTING_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "obstacle_avoidance": {"avoid_distance_m": (0.0, 0.25), "stop_distance_m": (0.0, 0.25),
                           "sector_half_width_rad": (0.0, math.pi), "speed_mps": (0.0, 0.3),
                           "turn_rate_radps": (0.0, 3.0)},
    "wall_following": {"side": (-1, 1), "distance_m": (0.0, 0.25), "speed_mps": (0.0, 0.3),
                       "gain_radps_per_m": (0.0, 100.0), "angle_gain_radps_per_m": (0.0, 100.0),
                       "turn_rate_radps": (0.0, 3.0)},
    "random_walk": {"speed_mps": (0.0, 0.3), "turn_rate_radps": (0.0, 3.0), "mean_run_s": (0.5, 60.0),
                    "wall_margin_m": (0.1, 1.0), "body_radius_m": (0.01, 0.5), "seed": (0, 2**31 - 1)},
    "goal_following": {"speed_mps": (0.0, 0.3), "arrival_radius_m": (0.02, 1.0), "slow_radius_m": (0.0, 3.0),
                       "turn_gain": (0.0, 20.0), "turn_rate_radps": (0.0, 3.0)},
    "wait": {"join_distance_m": (0.05, 2.0), "turn_rate_radps": (0.0, 3.0)},
    "fetch": {"near_distance_m": (0.05, 2.0), "speed_mps": (0.0, 0.3), "turn_gain": (0.0, 20.0),
              "turn_rate_radps": (0.0, 3.0)},
    "rest": {"duration_s": (0.0, 3600.0)},
    "stop": {},
    "calling": {"volume": (0.0, 1.0), "duration_s": (0.01, 10.0), "repetition_rate_hz": (0.0, 10.0),
                "repetitions": (0, 10000)},
    "colour_pattern": {"red": (0.0, 1.0), "green": (0.0, 1.0), "blue": (0.0, 1.0), "intensity": (0.0, 1.0),
                       "blink_period_s": (0.0, 10.0)},
    "distress_reaction": {"approach_distance_m": (0.0, 3.0), "facing_tolerance_rad": (0.0, math.pi),
                          "max_call_age_s": (0.0, 60.0), "speed_mps": (0.0, 0.3), "turn_gain": (0.0, 20.0),
                          "turn_rate_radps": (0.0, 3.0)},
}
