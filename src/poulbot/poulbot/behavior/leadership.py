"""How well the robot leads the group (paper, section VI-B and Fig. 8): the robot's and the group centre's
positions projected on the A-B diagonal over time, their correlation, and the lag at which the group's position
best matches the robot's; the figure as a small SVG (no plotting library needed)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from poulbot.arena import Arena


@dataclass(frozen=True)
class Following:
    correlation: float    # Pearson correlation of the two diagonal positions, same instants
    lag_s: float          # delay of the group behind the robot that maximises the correlation
    lagged_correlation: float
    duration_s: float
    samples: int


def resample(times_s: np.ndarray, values: np.ndarray, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """`values` at a regular `period_s` over the span of `times_s` (linear interpolation; NaN rows dropped)."""
    times_s, values = np.asarray(times_s, dtype=float), np.asarray(values, dtype=float)
    keep = np.isfinite(times_s) & np.isfinite(values)
    times_s, values = times_s[keep], values[keep]
    if len(times_s) < 2:
        return np.empty(0), np.empty(0)
    order = np.argsort(times_s)
    grid = np.arange(times_s[order][0], times_s[order][-1], period_s)
    return grid, np.interp(grid, times_s[order], values[order])


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) < 3 or np.std(a) < 1e-9 or np.std(b) < 1e-9:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def following(times_s, robot_xy, group_xy, arena: Arena | None = None, period_s: float = 0.1,
              max_lag_s: float = 20.0) -> Following:
    """Correlation and lag of the group's diagonal position behind the robot's."""
    arena = arena or Arena()
    robot = arena.diagonal_projection(np.asarray(robot_xy, dtype=float))
    group = arena.diagonal_projection(np.asarray(group_xy, dtype=float))
    both = np.isfinite(robot) & np.isfinite(group)
    grid, r = resample(np.asarray(times_s)[both], robot[both], period_s)
    _, g = resample(np.asarray(times_s)[both], group[both], period_s)
    if len(grid) < 3:
        return Following(float("nan"), float("nan"), float("nan"), 0.0, len(grid))
    best_lag, best = 0, _pearson(r, g)
    for lag in range(1, min(int(max_lag_s / period_s), len(grid) - 3) + 1):
        value = _pearson(r[:-lag], g[lag:])
        if np.isfinite(value) and (not np.isfinite(best) or value > best):
            best_lag, best = lag, value
    return Following(_pearson(r, g), best_lag * period_s, best, float(grid[-1] - grid[0]), len(grid))


def diagonal_svg(times_s, robot_xy, group_xy, arena: Arena | None = None, width_px: int = 800,
                 height_px: int = 300) -> str:
    """The paper's Fig. 8: robot (green) and group centre (red) on the A-B diagonal against time."""
    arena = arena or Arena()
    t = np.asarray(times_s, dtype=float)
    series = [(arena.diagonal_projection(np.asarray(robot_xy, dtype=float)), "#2a9d3a", "robot"),
              (arena.diagonal_projection(np.asarray(group_xy, dtype=float)), "#d03030", "group centre")]
    length = arena.size_m * np.sqrt(2)
    margin = 40
    t0, t1 = (float(np.nanmin(t)), float(np.nanmax(t))) if len(t) else (0.0, 1.0)
    span = max(t1 - t0, 1e-6)

    def x(time):
        return margin + (time - t0) / span * (width_px - 2 * margin)

    def y(position):
        return height_px - margin - position / length * (height_px - 2 * margin)

    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width_px}" height="{height_px}">',
             '<rect width="100%" height="100%" fill="white"/>',
             f'<line x1="{margin}" y1="{y(0):.1f}" x2="{width_px - margin}" y2="{y(0):.1f}" stroke="black"/>',
             f'<line x1="{margin}" y1="{y(0):.1f}" x2="{margin}" y2="{y(length):.1f}" stroke="black"/>',
             f'<text x="{width_px / 2:.0f}" y="{height_px - 8}" font-size="12" text-anchor="middle">time (s), '
             f'{t0:.0f} to {t1:.0f}</text>',
             f'<text x="12" y="{height_px / 2:.0f}" font-size="12" transform="rotate(-90 12 {height_px / 2:.0f})" '
             f'text-anchor="middle">position on the A-B diagonal (m)</text>']
    for index, (values, colour, label) in enumerate(series):
        points = " ".join(f"{x(a):.1f},{y(b):.1f}" for a, b in zip(t, values) if np.isfinite(a) and np.isfinite(b))
        parts.append(f'<polyline fill="none" stroke="{colour}" stroke-width="1.5" points="{points}"/>')
        parts.append(f'<text x="{margin + 10}" y="{margin + 14 * index}" font-size="12" fill="{colour}">{label}</text>')
    parts.append("</svg>")
    return "\n".join(parts) + "\n"
