"""Safety for the chicks, above every behaviour: the robot stops when what it knows is stale (its own pose, the
tracking), when its link is down, on an emergency stop, and it stops advancing when a chick (anything the IR
sensors see ahead that is not a wall) is closer than a threshold in front. Then the commanded speeds and
accelerations are capped."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from poulbot.arena import Arena
from poulbot.behavior.proximity import non_wall_ranges, sector
from poulbot.behavior.types import Observation
from poulbot.robot.body import ROBOT_RADIUS_M


@dataclass
class SafetyParams:
    pose_timeout_s: float = 0.5
    tracking_timeout_s: float = 0.5
    require_tracking: bool = True       # an experiment that uses no tracking may run without it
    # IR range (from the bumper) ahead below which the robot stops advancing: about touching. Imprinted chicks
    # settle 0-3 cm from a standing robot's bumper, so a larger value can hold the robot for ever; between it and
    # chick_slow_distance_m the speed is capped in proportion, so that the robot only creeps into a chick's space
    # (and an imprinted chick steps back before it).
    chick_stop_distance_m: float = 0.005
    chick_slow_distance_m: float = 0.02
    front_half_width_rad: float = 0.8
    wall_tolerance_m: float = 0.03      # an IR reading this close to the wall's expected range is the wall
    body_radius_m: float = ROBOT_RADIUS_M
    hold_s: float = 0.5                 # a stop lasts at least this long after its cause last held, so that a
                                        # cause at its threshold does not stutter the motors (and the record)
    arena: Arena = field(default_factory=Arena)


@dataclass(frozen=True)
class SafetyVerdict:
    reason: str = ""           # empty: nothing to say
    halt: bool = False         # every motor stopped
    no_advance: bool = False   # forward motion stopped; turning on the spot stays allowed (it cannot push
                               # a chick in front, and lets the robot turn away from it)


class SafetyLayer:
    def __init__(self, params: SafetyParams | None = None):
        self.params = params or SafetyParams()
        self._held: SafetyVerdict | None = None
        self._since_cause_s = 0.0  # time since the held verdict's cause last held

    def check(self, observation: Observation, emergency_stop: bool = False, dt_s: float = 0.0) -> SafetyVerdict:
        """The verdict after `dt_s` more: the present cause, else the last one until it has been gone for
        `hold_s` (a halt is not replaced by a lesser cause while it is held)."""
        cause = self.cause(observation, emergency_stop)
        self._since_cause_s += dt_s
        held = self._held if self._held is not None and self._since_cause_s < self.params.hold_s else None
        if cause.reason:
            if held is None or cause.halt or not held.halt:
                self._held, self._since_cause_s = cause, 0.0
                return cause
            return held
        if held is not None:
            return held
        self._held = None
        return cause

    def cause(self, observation: Observation, emergency_stop: bool = False) -> SafetyVerdict:
        """What stops the robot in this observation alone."""
        p = self.params
        if emergency_stop:
            return SafetyVerdict("emergency stop", halt=True)
        if observation.link_lost:
            return SafetyVerdict("robot link lost", halt=True)
        if observation.pose is None or not observation.pose_age_s <= p.pose_timeout_s:
            return SafetyVerdict("robot pose stale", halt=True)
        if p.require_tracking and not observation.tracking_age_s <= p.tracking_timeout_s:
            return SafetyVerdict("tracking stale", halt=True)
        if self.chick_in_front(observation):
            return SafetyVerdict("chick in front", no_advance=True)
        return SafetyVerdict()

    def nearest_chick_ahead_m(self, observation: Observation) -> float:
        """Nearest IR reading in the front sector that is not a wall (+inf if none)."""
        p = self.params
        ranges = non_wall_ranges(observation.ir_ranges_m, observation.ir_bearings_rad, observation.pose, p.arena,
                                 p.body_radius_m, p.wall_tolerance_m)
        front = sector(observation.ir_bearings_rad, 0.0, p.front_half_width_rad)
        return float(np.min(ranges[front], initial=np.inf))

    def chick_in_front(self, observation: Observation) -> bool:
        return self.nearest_chick_ahead_m(observation) < self.params.chick_stop_distance_m

    def speed_factor(self, observation: Observation) -> float:
        """Fraction of the commanded forward speed allowed with the nearest chick ahead: 1 beyond
        chick_slow_distance_m, down to 0 at chick_stop_distance_m."""
        p = self.params
        room = (self.nearest_chick_ahead_m(observation) - p.chick_stop_distance_m) / max(
            p.chick_slow_distance_m - p.chick_stop_distance_m, 1e-6)
        return float(np.clip(room, 0.0, 1.0))


@dataclass
class LimiterParams:
    max_linear_mps: float = 0.2
    max_angular_radps: float = 2.0
    max_linear_accel_mps2: float = 0.3
    max_angular_accel_radps2: float = 4.0


class CommandLimiter:
    """Caps speed and acceleration of the commands sent to the robot. A safety stop brakes at once (it is not
    rate-limited): stopping is always the safe side."""

    def __init__(self, params: LimiterParams | None = None):
        self.params = params or LimiterParams()
        self.velocity = np.zeros(2)

    def limit(self, linear_mps: float, angular_radps: float, dt_s: float) -> tuple[float, float]:
        p = self.params
        target = np.array([np.clip(linear_mps, -p.max_linear_mps, p.max_linear_mps),
                           np.clip(angular_radps, -p.max_angular_radps, p.max_angular_radps)])
        max_change = np.array([p.max_linear_accel_mps2, p.max_angular_accel_radps2]) * max(dt_s, 0.0)
        self.velocity = self.velocity + np.clip(target - self.velocity, -max_change, max_change)
        return float(self.velocity[0]), float(self.velocity[1])

    def stop(self, keep_angular_radps: float | None = None, dt_s: float = 0.0) -> tuple[float, float]:
        """Linear speed to zero at once; the angular one too, unless `keep_angular_radps` (then rate-limited)."""
        angular = 0.0
        if keep_angular_radps is not None and math.isfinite(keep_angular_radps):
            p = self.params
            target = float(np.clip(keep_angular_radps, -p.max_angular_radps, p.max_angular_radps))
            step = p.max_angular_accel_radps2 * max(dt_s, 0.0)
            angular = float(self.velocity[1] + np.clip(target - self.velocity[1], -step, step))
        self.velocity = np.array([0.0, angular])
        return 0.0, angular
