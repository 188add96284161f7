"""The robot answers a localised distress call: it turns towards the caller, or goes to it, as a mother hen
goes to a chick that gives distress calls (isolated chicks' calls bring the hen; Collias 2000 / Collias & Joos
1953). A motion primitive with the interface of poulbot.behavior.primitives (`params`, `reset`, `done`,
`step(observation, dt_s) -> Command`).

What it reads of the observation: `distress_call_m` ((x, y) of the latest distress call, NaN if none) and
`distress_call_age_s` (seconds since it, inf if none), which the behaviour node fills from `audio/calls`; or a
call handed to `hear()`. Without a fresh call (older than `max_call_age_s`) it stops and reports done, so that
the composition moves on."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from poulbot.behavior.primitives import Primitive
from poulbot.behavior.types import Command, Observation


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
        position = np.asarray(getattr(observation, "distress_call_m", (np.nan, np.nan)), float)[:2]
        age = float(getattr(observation, "distress_call_age_s", math.inf))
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
