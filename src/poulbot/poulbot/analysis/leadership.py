"""The group test's leadership measures (paper, VI-B and Fig. 8): the robot's and the group centre's positions
projected on the A->B diagonal over time, the behaviour's waiting / fetching / resting episodes from the recorded
`behavior_change` events (the behaviour node's state machine: data `to` = the state entered), how closely the
group follows (the correlation of the two diagonal positions) and how late (the lag at the peak of the normalised
cross-correlation of their velocities nearest zero: two positions that both trend from A to B correlate at any
lag, their moves and stops do not), and the group's
dispersion (RMS distance to its centre, as `tracking/group`) and distance to the robot over time.

By default the measures cover the experiment session (session_start to session_end events) when the recording
has one. When there is too little to correlate (no robot pose, too few frames with both, a robot or group that
did not move along the diagonal), the correlation is NaN and `no_correlation_why` says which.
Lag convention: a positive lag is the group behind the robot (the group's position at t + lag best matches the
robot's at t).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from poulbot.analysis.trajectories import RecordedEvent, Trajectories
from poulbot.arena import Arena

EPISODE_COLOURS = {"waiting": "#f2a93b", "fetching": "#9b59b6", "resting": "#bbbbbb"}
MIN_CORRELATED_FRAMES = 3  # a Pearson correlation needs at least three pairs
MIN_DIAGONAL_SPREAD_M = 1e-3  # below a millimetre of movement along the diagonal, a position is a constant


@dataclass(frozen=True)
class Episode:
    state: str
    start_s: float
    end_s: float

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


def state_episodes(events: list[RecordedEvent], end_s: float) -> list[Episode]:
    """The behaviour's states, each from its behavior_change event to the next (the last one to `end_s`); the
    priority layers' take-overs (events with `layer`, no `to`) are not states."""
    changes = sorted((e for e in events if e.kind == "behavior_change" and e.data.get("to")), key=lambda e: e.time_s)
    ends = [e.time_s for e in changes[1:]] + [end_s]
    stops = [e.time_s for e in events if e.kind == "session_end"]
    episodes = []
    for change, end in zip(changes, ends):
        later_stops = [s for s in stops if s >= change.time_s]
        end = min([end, *later_stops])
        if end > change.time_s:
            episodes.append(Episode(change.data["to"], change.time_s, end))
    return episodes


def group_centre_and_dispersion(chick_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(T, 2) centre, (T,) RMS distance to it and (T,) count of the tracked chicks in each frame."""
    xy = np.asarray(chick_xy, dtype=float)
    tracked = np.all(np.isfinite(xy), axis=2)
    count = tracked.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        centre = np.where(tracked[..., None], xy, 0.0).sum(axis=1) / count[:, None]
        squared = np.where(tracked, np.sum((np.nan_to_num(xy) - centre[:, None, :]) ** 2, axis=2), 0.0)
        dispersion = np.sqrt(squared.sum(axis=1) / count)
    centre[count == 0] = np.nan
    dispersion[count == 0] = np.nan
    return centre, dispersion, count


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) < 3 or np.std(a) < 1e-9 or np.std(b) < 1e-9:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def cross_correlation(robot: np.ndarray, group: np.ndarray, max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Pearson correlation of robot[t] with group[t + lag] over the overlap, for lag in -max_lag..max_lag
    (regularly sampled, NaN-free series)."""
    lags = np.arange(-max_lag, max_lag + 1)
    values = np.array([_pearson(robot[max(0, -k):len(robot) - max(0, k)], group[max(0, k):len(group) - max(0, -k)])
                       for k in range(-max_lag, max_lag + 1)])
    return lags, values


def _velocity(x: np.ndarray, period_s: float, smoothing_s: float) -> np.ndarray:
    """Rate of change of a regularly sampled series, averaged over `smoothing_s` (the tracker's jitter out)."""
    width = max(1, int(round(smoothing_s / period_s)))
    return np.convolve(np.gradient(x, period_s), np.ones(width) / width, mode="same")


def nearest_peak(values: np.ndarray, share: float = 0.8) -> int | None:
    """Index of the local maximum nearest the middle (zero lag) among those at least `share` of the highest.
    A robot that leads and waits in turn moves periodically, so the correlation peaks again one period away;
    the delay is the nearest of those peaks, not whichever is a hair higher."""
    finite = np.where(np.isfinite(values), values, -np.inf)
    if not np.any(np.isfinite(values)):
        return None
    padded = np.concatenate([[-np.inf], finite, [-np.inf]])
    peaks = np.flatnonzero((finite >= padded[:-2]) & (finite >= padded[2:]) & np.isfinite(finite))
    top = finite[peaks].max()
    strong = peaks[finite[peaks] >= (share * top if top > 0 else top)]
    middle = (len(values) - 1) / 2
    return int(strong[np.argmin(np.abs(strong - middle))])


@dataclass
class Leadership:
    time_s: np.ndarray                 # (T,) from the recording's start (as the episodes' times)
    robot_diagonal_m: np.ndarray       # (T,)
    group_diagonal_m: np.ndarray       # (T,)
    dispersion_m: np.ndarray           # (T,)
    robot_group_distance_m: np.ndarray  # (T,)
    episodes: list[Episode]
    correlation: float                 # of the two diagonal positions, same instants
    lag_s: float                       # peak of the cross-correlation of the two diagonal velocities
    lag_correlation: float             # the velocities' correlation at that lag
    lags_s: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    correlations: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))  # velocities, per lag
    no_correlation_why: str = ""  # when `correlation` is NaN: why there is too little data

    def headline(self) -> str:
        """The figure's and the report's one line: the correlation and lag, or why there is none."""
        if not np.isfinite(self.correlation):
            return f"no correlation: {self.no_correlation_why or 'too little data'}"
        lag = f", group {self.lag_s:.1f} s behind the robot" if np.isfinite(self.lag_s) else ", no following lag"
        return f"correlation {self.correlation:.2f}{lag}"

    def summary(self) -> dict:
        by_state: dict[str, dict] = {}
        for e in self.episodes:
            entry = by_state.setdefault(e.state, {"count": 0, "total_s": 0.0})
            entry["count"] += 1
            entry["total_s"] += e.duration_s
        finite = lambda a: a[np.isfinite(a)]  # noqa: E731
        dispersion, distance = finite(self.dispersion_m), finite(self.robot_group_distance_m)
        return {
            "duration_s": float(self.time_s[-1] - self.time_s[0]) if len(self.time_s) > 1 else 0.0,
            "correlation_zero_lag": self.correlation, "following_lag_s": self.lag_s,
            "velocity_correlation_at_lag": self.lag_correlation, "no_correlation_why": self.no_correlation_why,
            "dispersion_mean_m": float(dispersion.mean()) if len(dispersion) else float("nan"),
            "dispersion_max_m": float(dispersion.max()) if len(dispersion) else float("nan"),
            "robot_group_distance_mean_m": float(distance.mean()) if len(distance) else float("nan"),
            "episodes": by_state,
        }

    def episodes_rows(self) -> list[dict]:
        return [{"state": e.state, "start_s": e.start_s, "end_s": e.end_s, "duration_s": e.duration_s}
                for e in self.episodes]


def leadership(trajectories: Trajectories, arena: Arena | None = None, period_s: float = 0.1,
               max_lag_s: float = 30.0, robot_index: int = 0, session_only: bool = True,
               smoothing_s: float = 2.0) -> Leadership:
    """The Fig. 8 series and the following measures of one group-test recording; with `session_only`, over the
    recorded experiment session alone (before it starts the chicks roam while the robot stands: that is no
    leading), when the events give one."""
    span = trajectories.session_span() if session_only else None
    if span is not None:
        trajectories = trajectories.between(*span)
    centre, dispersion, _count = group_centre_and_dispersion(trajectories.chick_xy)
    return leadership_from_series(trajectories.time_s, trajectories.robot(robot_index), centre, dispersion,
                                  trajectories.events, arena, period_s, max_lag_s, smoothing_s)


def leadership_from_series(times_s, robot_xy, group_xy, dispersion_m=None, events=(), arena: Arena | None = None,
                           period_s: float = 0.1, max_lag_s: float = 30.0, smoothing_s: float = 2.0) -> Leadership:
    """The same measures from plain series: times (T,), robot and group-centre positions (T, 2), the group's
    dispersion (T,) if known, and the recorded events (for the episodes)."""
    arena = arena or Arena()
    t = np.asarray(times_s, dtype=float)
    robot = np.asarray(robot_xy, dtype=float).reshape(-1, 2)
    centre = np.asarray(group_xy, dtype=float).reshape(-1, 2)
    dispersion = np.full(len(t), np.nan) if dispersion_m is None else np.asarray(dispersion_m, dtype=float)
    robot_diag = np.where(np.all(np.isfinite(robot), axis=1), arena.diagonal_projection(np.nan_to_num(robot)), np.nan)
    group_diag = np.where(np.all(np.isfinite(centre), axis=1), arena.diagonal_projection(np.nan_to_num(centre)),
                          np.nan)
    distance = np.linalg.norm(robot - centre, axis=1)
    both = np.isfinite(robot_diag) & np.isfinite(group_diag)
    correlation = lag_s = peak = float("nan")
    lags_s = correlations = np.empty(0)
    why = _why_no_correlation(robot_diag, group_diag, both)
    if not why:
        grid = np.arange(t[both][0], t[both][-1], period_s)
        r = np.interp(grid, t[both], robot_diag[both])
        g = np.interp(grid, t[both], group_diag[both])
        correlation = _pearson(r, g)
        lags, correlations = cross_correlation(_velocity(r, period_s, smoothing_s), _velocity(g, period_s, smoothing_s),
                                               min(int(round(max_lag_s / period_s)), max(len(grid) // 3, 0)))
        lags_s = lags * period_s
        best = nearest_peak(correlations)
        if best is not None:
            lag_s, peak = float(lags_s[best]), float(correlations[best])
    t0 = float(t[0]) if len(t) else 0.0
    episodes = [Episode(e.state, e.start_s - t0, e.end_s - t0)  # on the plot's time axis, from the start
                for e in state_episodes(list(events), float(t[-1]) if len(t) else 0.0)]
    return Leadership(t - t0, robot_diag, group_diag, dispersion, distance, episodes, correlation, lag_s, peak,
                      lags_s, correlations, why)


def _why_no_correlation(robot_diag: np.ndarray, group_diag: np.ndarray, both: np.ndarray) -> str:
    """Why the two diagonal positions cannot be correlated ("" when they can)."""
    robot_frames, group_frames, frames = int(np.isfinite(robot_diag).sum()), int(np.isfinite(group_diag).sum()), \
        int(both.sum())
    if robot_frames == 0:
        return f"no robot position in the {len(robot_diag)} frames (was the robot's pose recorded?)"
    if group_frames == 0:
        return f"no chick tracked in the {len(group_diag)} frames"
    if frames < MIN_CORRELATED_FRAMES:
        return (f"only {frames} frames with both the robot and the group (robot in {robot_frames}, group in "
                f"{group_frames}; at least {MIN_CORRELATED_FRAMES} needed)")
    for who, series in (("robot", robot_diag[both]), ("group centre", group_diag[both])):
        spread = float(np.ptp(series))
        if spread < MIN_DIAGONAL_SPREAD_M:
            return f"the {who} did not move along the diagonal ({spread * 1000:.1f} mm over {frames} frames)"
    return ""


def plot_diagonal(result: Leadership, path: str | Path, title: str = "", arena: Arena | None = None) -> Path:
    """Fig. 8: robot (green) and group centre (red) on the A->B diagonal against time, the waiting, fetching and
    resting episodes shaded; below, the group's dispersion and its distance to the robot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    arena = arena or Arena()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(9, 5.5), dpi=100, sharex=True,
                                         gridspec_kw={"height_ratios": [2, 1]})
    labelled = set()
    for e in result.episodes:
        colour = EPISODE_COLOURS.get(e.state)
        if colour is None:
            continue
        for axes in (top, bottom):
            axes.axvspan(e.start_s, e.end_s, color=colour, alpha=0.35, lw=0,
                         label=e.state if (axes is top and e.state not in labelled) else None)
        labelled.add(e.state)
    top.plot(result.time_s, result.robot_diagonal_m, color="#2a9d3a", lw=1.5, label="robot")
    top.plot(result.time_s, result.group_diagonal_m, color="#d03030", lw=1.5, label="group centre")
    top.set_ylim(0, arena.size_m * np.sqrt(2))
    top.set_ylabel("position on A->B diagonal (m)")
    top.set_title(title or f"group test (Fig. 8): {result.headline()}")
    top.legend(fontsize=8, loc="upper left", ncol=5)
    top.grid(alpha=0.3)
    bottom.plot(result.time_s, result.dispersion_m, color="#444444", lw=1.2, label="group dispersion (RMS)")
    bottom.plot(result.time_s, result.robot_group_distance_m, color="#1f77b4", lw=1.0, label="robot-group distance")
    bottom.set_xlabel("time (s)")
    bottom.set_ylabel("m")
    bottom.legend(fontsize=8, loc="upper left")
    bottom.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
    return path
