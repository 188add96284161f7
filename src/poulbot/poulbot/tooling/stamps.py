"""Stamps (builtin_interfaces/Time, rosbags' QosTime, anything with whole seconds and nanoseconds) <-> seconds
and integer nanoseconds: the one place where the project converts them. Message types are imported inside the
functions, so that the core library imports without ROS."""
from __future__ import annotations

NS_PER_S = 1_000_000_000


def stamp_to_s(stamp) -> float:
    """Seconds of a stamp with `sec` and `nanosec` (float; the nanoseconds are kept to float precision)."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_to_ns(stamp) -> int:
    """Integer nanoseconds of a stamp with `sec` and `nanosec` (exact)."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def split_ns(time_ns: int) -> tuple[int, int]:
    """(whole seconds, nanoseconds 0..999999999) of an integer count of nanoseconds, for any Time-like type."""
    return divmod(int(time_ns), NS_PER_S)


def seconds_to_ns(seconds: float) -> int:
    """Integer nanoseconds of a time in seconds, rounded to the nearest nanosecond."""
    return int(round(seconds * NS_PER_S))


def stamp_from_ns(time_ns: int):
    """builtin_interfaces/Time of an integer count of nanoseconds (sim or wall time)."""
    from builtin_interfaces.msg import Time

    sec, nanosec = split_ns(time_ns)
    return Time(sec=sec, nanosec=nanosec)


def stamp_from_s(seconds: float):
    """builtin_interfaces/Time of a time in seconds, rounded to the nearest nanosecond."""
    return stamp_from_ns(seconds_to_ns(seconds))
