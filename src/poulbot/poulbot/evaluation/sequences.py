"""Sequences to score trackers on: per frame, what the detector gives the tracker (weighted foreground points,
blob summaries, robot positions) and the ground truth it is scored against.

- `simulated_sequence`: the MuJoCo arena rendered by its camera, through the real robot-marker and foreground
  detectors; the robot shuttles back and forth along a wall from corner A so that imprinted chicks follow it in a clump
  and pass beside and behind its body when it turns back (occlusion); the truth is the simulator's.

Real clips (zebrafish, flies) are in real_clips.py; `cache.cached` keeps built sequences on disk.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class Observation:
    """One frame as the tracker sees it."""
    time_s: float
    points: np.ndarray  # (N, 2) m, foreground bin centres
    weights: np.ndarray  # (N,) full-resolution pixels per bin
    blobs: np.ndarray  # (B, 5) x, y, pixel count, major-axis sigma, major-axis angle
    robots: np.ndarray  # (M, 2) m

    @property
    def blob_centres(self) -> np.ndarray:
        return self.blobs[:, :2]


@dataclass
class TruthFrame:
    ids: np.ndarray  # (K,) int
    positions: np.ndarray  # (K, 2) m
    visible: np.ndarray  # (K,) bool: in the camera's view (not behind a robot)
    # Where animals are but the reference does not say which (e.g. touching animals it leaves out): a track
    # there that matches no truth object is neither right nor wrong, as in MOTChallenge's ignore regions.
    ignore_centres: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    ignore_radii: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass
class Sequence:
    name: str
    observations: list[Observation]
    truth: list[TruthFrame]
    gate_m: float  # the distance within which a track matches a truth object

    @property
    def duration_s(self) -> float:
        return self.observations[-1].time_s - self.observations[0].time_s if self.observations else 0.0


def blob_rows(blobs) -> np.ndarray:
    """(B, 5) rows from the foreground detector's blobs: centre, pixel count, major-axis sigma and angle."""
    rows = []
    for b in blobs:
        xx, xy, yy = b.covariance_m2
        major_sigma = np.sqrt(0.5 * (xx + yy) + np.sqrt(0.25 * (xx - yy) ** 2 + xy * xy))
        rows.append((b.x_m, b.y_m, b.pixel_count, major_sigma, b.orientation_rad))
    return np.array(rows, dtype=float).reshape(-1, 5)


def observation(time_s: float, result, robot_xy: np.ndarray) -> Observation:
    """An Observation from a ForegroundResult and the robots' detected positions."""
    return Observation(time_s, np.column_stack([result.x_m, result.y_m]).astype(float),
                       np.asarray(result.weight, dtype=float), blob_rows(result.blobs),
                       np.asarray(robot_xy, dtype=float).reshape(-1, 2))


# The robot shuttles along the wall from corner A, far from the camera's axis (where a robot hides more floor
# behind it), turning back through the group that follows it: that is where chicks pass beside and behind
# its body.
SHUTTLE_FROM_M = np.array([0.45, 0.45])
SHUTTLE_TO_M = np.array([1.85, 0.45])


def shuttle_command(pose: np.ndarray, goal_m: np.ndarray, speed_mps: float = 0.08) -> tuple[float, float]:
    """Linear and angular speed that turn the robot towards `goal_m` and drive it there (slowly while turning)."""
    heading_error = np.arctan2(goal_m[1] - pose[1], goal_m[0] - pose[0]) - pose[2]
    heading_error = (heading_error + np.pi) % (2 * np.pi) - np.pi
    linear = speed_mps if abs(heading_error) < 0.5 else 0.2 * speed_mps
    return linear, float(np.clip(2.0 * heading_error, -1.5, 1.5))


DEFAULT_SCENARIO = Path(__file__).resolve().parents[4] / "poulbot_sim" / "config" / "scenarios" / "group_test.yaml"


def simulated_sequence(chicks: int, duration_s: float, seed: int = 1, scenario_path: str | Path | None = None,
                       robot_speed_mps: float = 0.08, release_radius_m: float | None = None,
                       preset: str | None = None) -> Sequence:
    """Render `duration_s` of the group test with `chicks` chicks (imprinted, as in the scenario's mix)
    released around the robot's corner (within `release_radius_m` of one point, by default a disc that grows
    with the group; the simulator keeps chicks a body apart, so a tight disc is widened as much as that
    needs), the robot shuttling along the wall, and run the real detectors on every frame. `preset` (easy, lab,
    hard: poulbot.sim.presets) as in load_scenario; pass it here rather than by $POULBOT_SIM_PRESET so that the
    sequence cache, keyed by the arguments, tells the presets apart."""
    from poulbot.sim.mujoco_arena import MujocoArena
    from poulbot.sim.scenario import load_scenario
    from poulbot.vision.foreground import ForegroundDetector
    from poulbot.vision.robot_markers import STATUS_OK, RobotMarkerDetector, RobotModel

    scenario = load_scenario(DEFAULT_SCENARIO if scenario_path is None else scenario_path, preset)
    if release_radius_m is None:
        release_radius_m = 0.12 + 0.04 * np.sqrt(chicks)
    scenario = dataclasses.replace(scenario, seed=seed, chick_count=chicks, chick_classes=None,
                                   release_m=(0.55, 0.55), release_radius_m=release_radius_m)
    arena = MujocoArena(scenario)
    try:
        geometry = scenario.camera.geometry()
        robot_id = scenario.robots[0].robot_id
        markers = RobotMarkerDetector(geometry, [RobotModel(r.robot_id, np.array(r.marker_colours))
                                                 for r in scenario.robots])
        foreground = ForegroundDetector(geometry)
        observations, truth = [], []
        goal = SHUTTLE_TO_M
        frames = int(round(duration_s * scenario.camera.rate_hz))
        for _ in range(frames):
            pose = arena.robot_poses()[0]
            if np.linalg.norm(pose[:2] - goal) < 0.15:
                goal = SHUTTLE_FROM_M if goal is SHUTTLE_TO_M else SHUTTLE_TO_M
            arena.set_command(robot_id, *shuttle_command(pose, goal, robot_speed_mps))
            arena.step_frame()
            image = arena.render()
            poses = np.array([r.pose for r in markers.detect(image) if r.status == STATUS_OK]).reshape(-1, 3)
            observations.append(observation(arena.time_s, foreground.detect(image, poses), poses[:, :2]))
            state = arena.ground_truth()
            truth.append(TruthFrame(np.arange(chicks), state.chick_positions.copy(), state.chick_visible.copy()))
    finally:
        arena.close()
    return Sequence(f"simulated, {chicks} chicks", observations, truth, gate_m=0.05)
