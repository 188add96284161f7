"""Random walk: go straight at a set speed, turn by a random angle at random times, and turn back inwards
when the body would reach a wall within `wall_margin_m` of travel (the paper's individual-test primitive,
8 cm/s by default)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from poulbot.arena import Arena
from poulbot.behavior.types import Command, Observation
from poulbot.robot.body import ROBOT_RADIUS_M


@dataclass
class RandomWalk:
    speed_mps: float = 0.08
    turn_rate_radps: float = 1.0
    mean_run_s: float = 4.0  # mean time between random turns
    wall_margin_m: float = 0.35  # travel left before the body would touch a wall, below which it turns
    body_radius_m: float = ROBOT_RADIUS_M
    seed: int = 0
    arena: Arena = field(default_factory=Arena)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self._turn_left_s = 0.0
        self._turn_sign = 1.0
        self._avoiding = False

    def step(self, observation: Observation, dt_s: float) -> Command:
        """The primitive's verb: the twist from the observed pose; stopped while the pose is unknown."""
        if observation.pose is None:
            return Command.stop()
        return Command(*self.update(np.asarray(observation.pose, dtype=float), dt_s))

    def update(self, pose: np.ndarray, dt_s: float) -> tuple[float, float]:
        """Twist (linear m/s, angular rad/s) for a robot at `pose` (x, y, heading) after `dt_s`."""
        x, y, heading = pose
        to_centre = np.arctan2(self.arena.size_m / 2 - y, self.arena.size_m / 2 - x)
        error = np.arctan2(np.sin(to_centre - heading), np.cos(to_centre - heading))
        if self.travel_to_wall(pose) < self.wall_margin_m:
            self._avoiding = True
        elif abs(error) < np.pi / 4:
            self._avoiding = False
        if self._avoiding:
            # Turn until heading within 45 degrees of the arena's centre, slowly moving on so that the robot
            # never stalls at a wall; a random turn in progress is dropped, or it would steer back to the wall.
            self._turn_left_s = 0.0
            return 0.25 * self.speed_mps, float(np.clip(3.0 * error, -self.turn_rate_radps, self.turn_rate_radps))
        if self._turn_left_s > 0:
            self._turn_left_s -= dt_s
            return self.speed_mps, self._turn_sign * self.turn_rate_radps
        if self.rng.random() < dt_s / self.mean_run_s:
            self._turn_left_s = self.rng.uniform(0.3, 1.5)
            self._turn_sign = self.rng.choice([-1.0, 1.0])
        return self.speed_mps, 0.0

    def travel_to_wall(self, pose: np.ndarray) -> float:
        """Distance the body can travel straight ahead before touching a wall."""
        x, y, heading = pose
        direction = np.array([np.cos(heading), np.sin(heading)])
        low, high = self.body_radius_m, self.arena.size_m - self.body_radius_m
        with np.errstate(divide="ignore"):
            travel = np.where(direction > 1e-12, (high - np.array([x, y])) / direction,
                              np.where(direction < -1e-12, (low - np.array([x, y])) / direction, np.inf))
        return float(max(travel.min(), 0.0))
