"""Who follows whom, when several robots share the arena: per chick (track) and robot, the time the chick spent
within `near_m` of the robot, and the leadership correlation of the pair (the chick's and the robot's
positions projected on the A->B diagonal, as Fig. 8 does for the group, and the lag of the velocity
cross-correlation); each chick is said to follow the robot it spent the most time near, if that is at least
`min_near_fraction` of its tracked time, else none.

Unlike the group measures, a chick's track is the tracker's: a chick lost and re-found is two tracks here
(merge them first when the identity is known, as a series' individual test does).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from poulbot.analysis.leadership import leadership_from_series
from poulbot.analysis.trajectories import Trajectories
from poulbot.arena import Arena

COLUMNS = ("chick_id", "robot", "tracked_s", "near_s", "near_fraction", "mean_distance_m", "correlation",
           "following_lag_s", "follows")


@dataclass(frozen=True)
class FollowingSettings:
    near_m: float = 0.3  # within this of a robot the chick is with it (the 0.3 m: ~3 body lengths)
    min_near_fraction: float = 0.2  # of its tracked time near a robot, for a chick to be said to follow it
    min_tracked_s: float = 5.0  # shorter tracks are too short to tell

    def __post_init__(self) -> None:
        if self.near_m <= 0 or not 0 <= self.min_near_fraction <= 1 or self.min_tracked_s < 0:
            raise ValueError("following settings: near_m > 0, min_near_fraction in 0..1, min_tracked_s >= 0")


def _intervals(time_s: np.ndarray) -> np.ndarray:
    """(T,) the time each frame stands for: half the gap to each neighbour (the ends: one half gap)."""
    t = np.asarray(time_s, float)
    if len(t) < 2:
        return np.zeros(len(t))
    gaps = np.diff(t)
    return (np.concatenate([[0.0], gaps]) + np.concatenate([gaps, [0.0]])) / 2.0


def _sessions_span(trajectories: Trajectories) -> tuple[float, float] | None:
    """From the first robot's session start to the last one's end (each robot's behaviour has its own
    session); None when no session was recorded."""
    starts = [e.time_s for e in trajectories.events if e.kind == "session_start"]
    if not starts or not len(trajectories.time_s):
        return None
    ends = [e.time_s for e in trajectories.events if e.kind == "session_end" and e.time_s >= min(starts)]
    return min(starts), (max(ends) if len(ends) >= len(starts) else float(trajectories.time_s[-1]))


def following_table(trajectories: Trajectories, settings: FollowingSettings | None = None,
                    arena: Arena | None = None) -> list[dict]:
    """One row per chick per robot (COLUMNS); `follows` is the robot the chick followed ('' on the other rows,
    'none' when it followed no robot)."""
    s = settings or FollowingSettings()
    arena = arena or Arena()
    span = _sessions_span(trajectories)
    traj = trajectories.between(*span) if span is not None else trajectories
    weight = _intervals(traj.time_s)
    rows: list[dict] = []
    for j, chick in enumerate(traj.chick_ids):
        xy = traj.chick_xy[:, j]
        seen = np.all(np.isfinite(xy), axis=1)
        tracked_s = float(weight[seen].sum())
        if tracked_s < s.min_tracked_s:
            continue
        chick_rows = [_pair(traj, xy, seen, index, weight, s, arena) for index in range(len(traj.robot_ids))]
        best = max(chick_rows, key=lambda r: r["near_fraction"], default=None)
        for row in chick_rows:
            row.update(chick_id=chick, tracked_s=tracked_s, follows="")
        if best is not None:
            best["follows"] = best["robot"] if best["near_fraction"] >= s.min_near_fraction else "none"
        rows += chick_rows
    return rows


def _pair(traj: Trajectories, chick_xy: np.ndarray, seen: np.ndarray, robot_index: int, weight: np.ndarray,
          s: FollowingSettings, arena: Arena) -> dict:
    robot_xy = traj.robot(robot_index)
    both = seen & np.all(np.isfinite(robot_xy), axis=1)
    distance = np.linalg.norm(chick_xy - robot_xy, axis=1)
    near = both & (np.nan_to_num(distance, nan=np.inf) <= s.near_m)
    tracked = float(weight[both].sum())
    lead = leadership_from_series(traj.time_s, robot_xy, chick_xy, arena=arena)
    return {"robot": traj.robot_ids[robot_index], "near_s": float(weight[near].sum()),
            "near_fraction": float(weight[near].sum() / tracked) if tracked > 0 else 0.0,
            "mean_distance_m": float(np.mean(distance[both])) if both.any() else float("nan"),
            "correlation": lead.correlation, "following_lag_s": lead.lag_s}


def followers_by_robot(rows: list[dict]) -> dict[str, list[str]]:
    """robot (and 'none') -> the chicks that followed it."""
    result: dict[str, list[str]] = {}
    for row in rows:
        if row["follows"]:
            result.setdefault(row["follows"], []).append(str(row["chick_id"]))
    return result


def html_table(rows: list[dict], recording: str = "") -> list[str]:
    """The who-follows-whom table of a report page (empty without rows)."""
    import html

    if not rows:
        return []
    e = html.escape
    parts = ["<h3>Who follows whom</h3><table><tr><th>chick</th><th>robot</th><th>time within "
             f"{FollowingSettings().near_m:g} m (s)</th><th>share</th><th>mean distance (m)</th>"
             "<th>correlation on the diagonal</th><th>lag (s)</th><th>follows</th></tr>"]
    for row in rows:
        correlation = "–" if not np.isfinite(row["correlation"]) else f"{row['correlation']:.2f}"
        lag = "–" if not np.isfinite(row["following_lag_s"]) else f"{row['following_lag_s']:.1f}"
        parts.append(f"<tr><td>{e(str(row['chick_id']))}</td><td>{e(row['robot'])}</td><td>{row['near_s']:.1f}</td>"
                     f"<td>{row['near_fraction']:.0%}</td><td>{row['mean_distance_m']:.2f}</td><td>{correlation}</td>"
                     f"<td>{lag}</td><td><b>{e(row['follows'])}</b></td></tr>")
    parts.append("</table>" + (f"<p><a href='recordings/{e(recording)}/who_follows_whom.csv'>who_follows_whom.csv"
                               f"</a></p>" if recording else ""))
    return parts
