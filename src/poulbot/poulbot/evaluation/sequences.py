"""Sequences to score trackers on: per frame, what the detector gives the tracker (weighted foreground points,
blob summaries, robot positions) and the ground truth it is scored against.

- `simulated_sequence`: the MuJoCo arena rendered by its camera, through the real robot-marker and foreground
  detectors; the robot shuttles back and forth along a wall from corner A so that imprinted chicks follow it in a clump
  and pass beside and behind its body when it turns back (occlusion); the truth is the simulator's.
- `zebrafish_sequence`: the real frames of FastTrack's 14 zebrafish (../shared/data, see its README) through the
  same foreground detector in background mode, with a camera model that maps 1 px to `scale_m_per_px` on the
  "floor", so the tracker runs unchanged; the truth is FastTrack's reference tracking (body centroids).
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


def simulated_sequence(chicks: int, duration_s: float, seed: int = 1, scenario_path: str | Path | None = None,
                       robot_speed_mps: float = 0.08) -> Sequence:
    """Render `duration_s` of the group test with `chicks` chicks (imprinted, as in the scenario's mix)
    released around the robot's corner, the robot shuttling along the wall, and run the real detectors on every
    frame."""
    from poulbot.sim.mujoco_arena import MujocoArena
    from poulbot.sim.scenario import load_scenario
    from poulbot.vision.foreground import ForegroundDetector
    from poulbot.vision.robot_markers import STATUS_OK, RobotMarkerDetector, RobotModel

    if scenario_path is None:
        scenario_path = Path(__file__).resolve().parents[4] / "poulbot_sim" / "config" / "scenarios" / "group_test.yaml"
    scenario = load_scenario(scenario_path)
    scenario = dataclasses.replace(scenario, seed=seed, chick_count=chicks, chick_classes=None,
                                   release_m=(0.55, 0.55), release_radius_m=0.12 + 0.04 * np.sqrt(chicks))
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


ZEBRAFISH_FOLDER = Path(__file__).resolve().parents[4].parent / "shared" / "data" / "fasttrack-14-zebrafish"


def pixel_camera(width_px: int, height_px: int, scale_m_per_px: float):
    """A camera looking straight down on which one pixel spans `scale_m_per_px` on the floor, image column 0 at
    x = 0 and the bottom row at y = 0: pixel (u, v) centre is at (u + 0.5, height - v - 0.5) * scale."""
    from poulbot.vision.camera_geometry import CameraGeometry

    height_m = 2.0
    focal = height_m / scale_m_per_px
    camera_matrix = np.array([[focal, 0.0, width_px / 2 - 0.5], [0.0, focal, height_px / 2 - 0.5], [0, 0, 1]])
    centre = (width_px / 2 * scale_m_per_px, height_px / 2 * scale_m_per_px, height_m)
    return CameraGeometry.looking_down(camera_matrix, np.zeros(5), centre, width_px, height_px)


def read_fasttrack_reference(path: str | Path) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """FastTrack's tracking.txt: {image number: (ids, body centroids in px)} (README of the data folder)."""
    path = Path(path)
    with path.open() as table:
        header = table.readline().split()
        rows = np.loadtxt(table, ndmin=2)
    column = {name: i for i, name in enumerate(header)}
    missing = {"xBody", "yBody", "imageNumber", "id"} - set(column)
    if missing:
        raise ValueError(f"{path}: no column {sorted(missing)} in the header {header}")
    frames: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    numbers = rows[:, column["imageNumber"]].astype(int)
    for number in np.unique(numbers):
        chosen = rows[numbers == number]
        frames[int(number)] = (chosen[:, column["id"]].astype(int),
                               chosen[:, [column["xBody"], column["yBody"]]].astype(float))
    return frames


def zebrafish_sequence(folder: str | Path = ZEBRAFISH_FOLDER, scale_m_per_px: float = 0.005, rate_hz: float = 25.0,
                       threshold: int = 60, max_fish_pixels: int = 170, frames: int | None = None) -> Sequence:
    """FastTrack's 14 zebrafish through our foreground detector (background mode, FastTrack's threshold 60 on
    its own background image); metres are pixels times `scale_m_per_px`; the gate is FastTrack's 15 px."""
    import cv2

    from poulbot.arena import Arena
    from poulbot.vision.foreground import ForegroundDetector

    folder = Path(folder)
    paths = sorted((folder / "frames").glob("*.pgm"))
    if not paths:
        raise FileNotFoundError(f"no frames/*.pgm in {folder}")
    paths = paths[:frames] if frames else paths
    background = cv2.imread(str(folder / "reference" / "Tracking_Result" / "background.pgm"), cv2.IMREAD_GRAYSCALE)
    if background is None:
        raise FileNotFoundError(f"cannot read {folder / 'reference/Tracking_Result/background.pgm'}")
    height_px, width_px = background.shape
    geometry = pixel_camera(width_px, height_px, scale_m_per_px)
    side_m = max(width_px, height_px) * scale_m_per_px
    detector = ForegroundDetector(geometry, arena=Arena(size_m=side_m), feature_height_m=0.0, downsample=1,
                                  mode="background", background=cv2.cvtColor(background, cv2.COLOR_GRAY2BGR),
                                  min_difference=threshold, bin_size_m=scale_m_per_px, robot_mask_radius_m=0.0,
                                  min_blob_pixels=10)
    reference = read_fasttrack_reference(folder / "reference" / "Tracking_Result" / "tracking.txt")
    observations, truth = [], []
    for number, path in enumerate(paths):
        grey = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if grey is None or grey.shape != background.shape:
            raise ValueError(f"{path}: unreadable or not {width_px}x{height_px}")
        result = detector.detect(cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR))
        observations.append(observation(number / rate_hz, result, np.zeros((0, 2))))
        ids, pixels = reference.get(number, (np.zeros(0, int), np.zeros((0, 2))))
        xy = np.column_stack([(pixels[:, 0] + 0.5) * scale_m_per_px, (height_px - pixels[:, 1] - 0.5) * scale_m_per_px])
        # FastTrack leaves out the fish it sees touching (its blob above its maximum area; its segmentation
        # joins some pairs that ours separates): blobs above that area, and blobs that hold no reference fish,
        # are ignore regions, a blob's extent being three sigmas along its major axis.
        blobs = observations[-1].blobs
        extent = 3.0 * blobs[:, 3]
        empty = (np.linalg.norm(blobs[:, None, :2] - xy[None, :, :], axis=2) > extent[:, None]).all(axis=1) \
            if len(xy) else np.ones(len(blobs), dtype=bool)
        ignored = empty | (blobs[:, 2] > max_fish_pixels)
        truth.append(TruthFrame(ids, xy, np.ones(len(ids), dtype=bool), blobs[ignored, :2].copy(), extent[ignored]))
    return Sequence("FastTrack 14 zebrafish", observations, truth, gate_m=15 * scale_m_per_px)
