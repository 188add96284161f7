"""Per-chick measures of the individual test (paper, section VI-A; DESIGN.md "Individual test"), vectorised over
chicks and frames.

Speeds are finite differences of consecutive tracked positions (the tracker's positions are already filtered);
a pair of samples farther apart than `max_gap_s`, or with either one untracked, is no interval at all.
- time active: total duration of the runs of consecutive intervals faster than `active_speed_mps` that last at
  least `min_active_s` (a single noisy step is not activity);
- d_m: mean chick-robot distance over the frames where both are known;
- v_m: mean speed, path length over tracked time;
- delta_m: mean absolute angle (rad, 0..pi) between the chick's velocity over an interval and the chick->robot
  direction at its start, over the intervals faster than `active_speed_mps` (a standing chick has no direction);
  NaN if there is none;
- time near the walls: total duration of the intervals that start closer than `near_wall_m` to a wall, and the
  mean distance to the nearest wall over the tracked frames.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from poulbot.analysis.trajectories import Trajectories
from poulbot.arena import Arena
from poulbot.chicks import CLASS_NAMES

FEATURE_COLUMNS = ("tracked_s", "time_active_s", "active_fraction", "d_m", "v_m", "delta_m_rad",
                   "time_near_walls_s", "near_walls_fraction", "mean_wall_distance_m")


@dataclass(frozen=True)
class FeatureSettings:
    active_speed_mps: float = 0.03  # above a slow step (non-imprinted chicks "mainly stay on the spot")
    min_active_s: float = 1.0
    near_wall_m: float = 0.15       # a body length and a half from the wall: the avoiders' lane and then some
    max_gap_s: float = 1.0

    def __post_init__(self) -> None:
        if self.active_speed_mps < 0 or self.min_active_s < 0 or self.near_wall_m < 0 or self.max_gap_s <= 0:
            raise ValueError("feature settings: thresholds must be >= 0 and max_gap_s > 0")


@dataclass
class FeatureTable:
    """One row per chick: `recording`, `chick_id`, the FEATURE_COLUMNS (arrays), and the class when known."""

    recording: list[str]
    chick_id: list[str]
    values: dict[str, np.ndarray]
    true_class: np.ndarray  # (N,) class codes, 0 where unknown

    def __len__(self) -> int:
        return len(self.chick_id)

    def matrix(self, columns=("d_m", "v_m", "delta_m_rad")) -> np.ndarray:
        return np.column_stack([self.values[c] for c in columns]) if len(self) else np.empty((0, len(columns)))

    def rows(self) -> list[dict]:
        return [{"recording": self.recording[i], "chick_id": self.chick_id[i],
                 **{c: float(self.values[c][i]) for c in FEATURE_COLUMNS},
                 "true_class": CLASS_NAMES.get(int(self.true_class[i]), "")} for i in range(len(self))]

    def write_csv(self, path: str | Path, extra: dict[str, list] | None = None) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        rows = self.rows()
        for name, values in (extra or {}).items():
            for row, value in zip(rows, values):
                row[name] = value
        with path.open("w", newline="") as handle:
            header = ["recording", "chick_id", *FEATURE_COLUMNS, "true_class", *(extra or {})]
            writer = csv.DictWriter(handle, fieldnames=header)
            writer.writeheader()
            for row in rows:
                writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
        return path

    @staticmethod
    def concatenate(tables: list["FeatureTable"]) -> "FeatureTable":
        if not tables:
            return FeatureTable([], [], {c: np.empty(0) for c in FEATURE_COLUMNS}, np.empty(0, dtype=int))
        return FeatureTable(sum((t.recording for t in tables), []), sum((t.chick_id for t in tables), []),
                            {c: np.concatenate([t.values[c] for t in tables]) for c in FEATURE_COLUMNS},
                            np.concatenate([t.true_class for t in tables]))


def _safe_ratio(numerator: np.ndarray, denominator: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(denominator > 0, numerator / np.where(denominator > 0, denominator, 1.0), np.nan)


def chick_features(time_s, chick_xy, robot_xy, settings: FeatureSettings | None = None,
                   arena: Arena | None = None) -> dict[str, np.ndarray]:
    """The FEATURE_COLUMNS for (T,) times, (T, N, 2) chick positions and (T, 2) robot positions (NaN = unknown);
    each an (N,) array."""
    s = settings or FeatureSettings()
    arena = arena or Arena()
    t = np.asarray(time_s, dtype=float)
    xy = np.asarray(chick_xy, dtype=float)
    robot = np.asarray(robot_xy, dtype=float).reshape(len(t), 2)
    n = xy.shape[1]
    tracked = np.all(np.isfinite(xy), axis=2)                                     # (T, N)
    dt = np.diff(t)[:, None]                                                       # (T-1, 1)
    interval = tracked[:-1] & tracked[1:] & (dt <= s.max_gap_s) & (dt > 0)        # (T-1, N)
    step = np.where(interval[..., None], xy[1:] - xy[:-1], 0.0)                   # (T-1, N, 2)
    dt_used = np.where(interval, dt, 0.0)
    length = np.linalg.norm(step, axis=2)
    speed = _safe_ratio(length, dt_used)
    moving = interval & (np.nan_to_num(speed) > s.active_speed_mps)

    # Runs of consecutive moving intervals, per chick (chick-major so that runs never cross chicks).
    moving_c = np.pad(moving.T, ((0, 0), (1, 0)))                                 # (N, T) with a False column
    starts = moving_c[:, 1:] & ~moving_c[:, :-1]
    run_id = np.where(moving.T, np.cumsum(starts.ravel()).reshape(starts.shape), 0)  # 0 = not moving
    run_duration = np.bincount(run_id.ravel(), weights=dt_used.T.ravel())
    run_chick = np.zeros(len(run_duration), dtype=int)
    run_chick[run_id.ravel()] = np.repeat(np.arange(n), run_id.shape[1])
    kept = (np.arange(len(run_duration)) > 0) & (run_duration >= s.min_active_s)
    time_active = np.bincount(run_chick[kept], weights=run_duration[kept], minlength=n)

    tracked_s = dt_used.sum(axis=0)
    to_robot = robot[:, None, :] - xy                                              # (T, N, 2)
    distance = np.linalg.norm(to_robot, axis=2)
    both = tracked & np.all(np.isfinite(robot), axis=1)[:, None]
    d_m = _safe_ratio(np.where(both, distance, 0.0).sum(axis=0), both.sum(axis=0).astype(float))

    ahead = to_robot[:-1]
    cross = step[..., 0] * ahead[..., 1] - step[..., 1] * ahead[..., 0]
    dot = (step * ahead).sum(axis=2)
    angle = np.abs(np.arctan2(cross, dot))
    directed = moving & both[:-1] & (np.linalg.norm(np.nan_to_num(ahead), axis=2) > 0)
    delta_m = _safe_ratio(np.where(directed, angle, 0.0).sum(axis=0), directed.sum(axis=0).astype(float))

    wall = arena.wall_distance(np.nan_to_num(xy).reshape(-1, 2)).reshape(xy.shape[:2])
    near = interval & (wall[:-1] < s.near_wall_m)
    time_near = np.where(near, dt_used, 0.0).sum(axis=0)
    return {
        "tracked_s": tracked_s,
        "time_active_s": time_active,
        "active_fraction": _safe_ratio(time_active, tracked_s),
        "d_m": d_m,
        "v_m": _safe_ratio(length.sum(axis=0), tracked_s),
        "delta_m_rad": delta_m,
        "time_near_walls_s": time_near,
        "near_walls_fraction": _safe_ratio(time_near, tracked_s),
        "mean_wall_distance_m": _safe_ratio(np.where(tracked, wall, 0.0).sum(axis=0),
                                            tracked.sum(axis=0).astype(float)),
    }


def recording_features(trajectories: Trajectories, settings: FeatureSettings | None = None,
                       arena: Arena | None = None, robot_index: int = 0,
                       min_tracked_s: float = 0.0) -> FeatureTable:
    """Every chick of one recording (the chicks tracked for less than `min_tracked_s` left out: a track that
    flickered into existence is not an animal)."""
    values = chick_features(trajectories.time_s, trajectories.chick_xy, trajectories.robot(robot_index), settings,
                            arena)
    keep = values["tracked_s"] >= min_tracked_s
    ids = [i for i, k in zip(trajectories.chick_ids, keep) if k]
    return FeatureTable([trajectories.source] * len(ids), ids, {c: v[keep] for c, v in values.items()},
                        np.array([trajectories.chick_classes.get(i, 0) for i in ids], dtype=int))
