"""A differential-drive base with the real robot's limits: commanded speeds are capped, reached under an
acceleration limit, and dropped to zero when no command arrived within the command timeout."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from poulbot.robot.body import ROBOT_RADIUS_M, DiffDriveLimits

__all__ = ["DiffDriveBase", "DiffDriveLimits"]  # the limits live with the robot's body; re-exported here


@dataclass
class DiffDriveBase:
    """Pose (x, y, heading) in the arena frame; `command` sets the target twist, `step` integrates."""

    limits: DiffDriveLimits = field(default_factory=DiffDriveLimits)
    pose: np.ndarray = field(default_factory=lambda: np.array([0.3, 0.3, np.pi / 4]))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))  # linear m/s, angular rad/s
    _target: np.ndarray = field(default_factory=lambda: np.zeros(2))
    _command_age_s: float = np.inf

    def command(self, linear_mps: float, angular_radps: float) -> None:
        self._target = np.array([
            np.clip(linear_mps, -self.limits.max_linear_mps, self.limits.max_linear_mps),
            np.clip(angular_radps, -self.limits.max_angular_radps, self.limits.max_angular_radps),
        ])
        self._command_age_s = 0.0

    @property
    def timed_out(self) -> bool:
        return self._command_age_s > self.limits.command_timeout_s

    def shape(self, dt_s: float) -> np.ndarray:
        """Advance the commanded (linear, angular) velocity by `dt_s` towards the target under the
        acceleration limits (zero after the command timeout), and return it. A physics engine that moves the
        body itself (the MuJoCo arena) calls this alone; `step` also integrates the pose."""
        self._command_age_s += dt_s
        target = np.zeros(2) if self.timed_out else self._target
        max_change = np.array([self.limits.max_linear_accel_mps2, self.limits.max_angular_accel_radps2]) * dt_s
        self.velocity = self.velocity + np.clip(target - self.velocity, -max_change, max_change)
        return self.velocity

    def step(self, dt_s: float, arena_size_m: float = 3.0, radius_m: float = ROBOT_RADIUS_M) -> None:
        self.shape(dt_s)
        heading = self.pose[2] + self.velocity[1] * dt_s
        xy = self.pose[:2] + self.velocity[0] * dt_s * np.array([np.cos(heading), np.sin(heading)])
        # The walls stop the body (the bumper takes the contact).
        self.pose = np.array([*np.clip(xy, radius_m, arena_size_m - radius_m),
                              np.arctan2(np.sin(heading), np.cos(heading))])
