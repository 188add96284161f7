"""A fast kinematic arena: one robot on a differential-drive base and N chicks of three behavioural classes.

It is the light stand-in used until (and beside) the MuJoCo arena: no bodies, no camera, only positions,
so that the node graph and the behaviour logic can be exercised in real or faster time. The chicks' behaviour is
`poulbot.sim.chick_model.ChickModel` (imprinted chicks follow the robot, non-imprinted stay near their release
point and sometimes sleep, avoiding ones run along the walls away from it; all are drawn to their mates); this
module only integrates it: each chick's velocity follows the model's desired velocity with a first-order lag
(chicks do not turn on the spot), and positions are kept inside the walls.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from poulbot.arena import Arena
from poulbot.chicks import AVOIDING, CLASS_NAMES, IMPRINTED, NON_IMPRINTED  # noqa: F401  (re-exported)
from poulbot.sim.chick_model import ChickModel, ChickPopulation, PerClass, RobotCues  # noqa: F401  (re-exported)
from poulbot.sim.diff_drive import DiffDriveBase
from poulbot.sim.ground_truth import GroundTruth
from poulbot.tooling.stamps import seconds_to_ns

VELOCITY_RESPONSE_PER_S = 4.0  # 1 / time constant of a chick's velocity following the desired one
WALL_CLEARANCE_M = 0.03        # a chick's centre stays this far from the walls (its body radius)


@dataclass
class KinematicArena:
    chick_count: int = 8
    seed: int = 0
    population: ChickPopulation = field(default_factory=ChickPopulation)
    arena: Arena = field(default_factory=Arena)
    release_point_m: tuple[float, float] = (0.4, 0.4)
    robot: DiffDriveBase = field(default_factory=DiffDriveBase)
    time_s: float = 0.0
    robot_calling: bool = False            # the robot's speaker plays a call (seen by the chicks)
    robot_pattern_intensity: float = 0.0   # its imprinting LED pattern's intensity, 0..1

    def __post_init__(self) -> None:
        self.model = ChickModel(self.chick_count, population=self.population, arena=self.arena, seed=self.seed,
                                release_m=self.release_point_m)
        self.rng = self.model.rng
        self.positions_m = self.arena.clip(self.model.initial_positions(), WALL_CLEARANCE_M)
        self.velocities_mps = np.zeros((self.chick_count, 2))

    @property
    def classes(self) -> np.ndarray:
        return self.model.classes

    @property
    def home_m(self) -> np.ndarray:
        return self.model.home_m

    @property
    def sleeping(self) -> np.ndarray:
        """The model's own array: setting entries puts chicks to sleep (or wakes them) in the model."""
        return self.model.sleeping

    @sleeping.setter
    def sleeping(self, value) -> None:
        self.model.sleeping[:] = value

    def robot_cues(self) -> RobotCues:
        x, y, heading = self.robot.pose
        v = self.robot.velocity[0]
        return RobotCues.single((x, y), (v * np.cos(heading), v * np.sin(heading)), calling=self.robot_calling,
                                pattern_intensity=self.robot_pattern_intensity)

    def step(self, dt_s: float) -> None:
        self.robot.step(dt_s, self.arena.size_m)
        desired = self.model.update(dt_s, self.positions_m, self.velocities_mps, self.robot_cues())
        # First-order response: chicks do not turn on the spot.
        self.velocities_mps += (desired - self.velocities_mps) * min(1.0, VELOCITY_RESPONSE_PER_S * dt_s)
        self.positions_m = self.arena.clip(self.positions_m + self.velocities_mps * dt_s, WALL_CLEARANCE_M)
        self.time_s += dt_s

    def activities(self) -> list[str]:
        return self.model.activities()

    def ground_truth(self, robot_id: str, step: int) -> GroundTruth:
        x, y, heading = self.robot.pose
        v = self.robot.velocity[0]
        return GroundTruth(
            time_ns=seconds_to_ns(self.time_s), step=step, robot_ids=[robot_id],
            robot_poses=self.robot.pose.reshape(1, 3).copy(),
            robot_velocities=np.array([[v * np.cos(heading), v * np.sin(heading)]]),
            chick_positions=self.positions_m.copy(),
            chick_headings=np.arctan2(self.velocities_mps[:, 1], self.velocities_mps[:, 0]),
            chick_velocities=self.velocities_mps.copy(), chick_classes=self.classes.copy(),
            chick_activities=self.activities(), chick_visible=np.ones(self.chick_count, dtype=bool),
            chick_calling=np.zeros(self.chick_count, dtype=bool))
