"""Body twist <-> wheel (treel) speeds of a differential-drive robot, and the speed cap applied before sending."""
from __future__ import annotations

import math

from poulbot.robot.body import WHEEL_BASE_M as MARXBOT_WHEEL_BASE_M  # noqa: F401  (re-exported)


def twist_to_wheels(linear_mps: float, angular_radps: float, wheel_base_m: float) -> tuple[float, float]:
    """(left, right) wheel speeds in m/s; positive angular = counter-clockwise (ROS REP 103)."""
    half = angular_radps * wheel_base_m / 2.0
    return linear_mps - half, linear_mps + half


def wheels_to_twist(left_mps: float, right_mps: float, wheel_base_m: float) -> tuple[float, float]:
    return (left_mps + right_mps) / 2.0, (right_mps - left_mps) / wheel_base_m


def cap_wheels(left_mps: float, right_mps: float, max_wheel_mps: float) -> tuple[float, float]:
    """Scale both wheels down together so that neither exceeds the cap: the path's curvature is kept (clipping
    each wheel alone would turn a fast curve into a straighter one). Non-finite speeds give a stop."""
    if not (math.isfinite(left_mps) and math.isfinite(right_mps)):
        return 0.0, 0.0
    fastest = max(abs(left_mps), abs(right_mps))
    if fastest <= max_wheel_mps:
        return left_mps, right_mps
    factor = max_wheel_mps / fastest
    return left_mps * factor, right_mps * factor
