"""Stamp conversions (poulbot.tooling.stamps): integer nanoseconds survive a round trip exactly, seconds to the
nearest nanosecond, and a stamp's seconds are the sum its two fields say."""
from __future__ import annotations

from types import SimpleNamespace

import pytest

from poulbot.tooling.stamps import NS_PER_S, seconds_to_ns, split_ns, stamp_to_ns, stamp_to_s

EDGES_NS = [0, 1, NS_PER_S - 1, NS_PER_S, 1_766_337_000_123_456_789, 2**31 * NS_PER_S - 1]


@pytest.mark.parametrize("time_ns", EDGES_NS)
def test_split_ns_keeps_every_nanosecond_and_nanoseconds_below_a_second(time_ns):
    sec, nanosec = split_ns(time_ns)
    assert 0 <= nanosec < NS_PER_S
    assert stamp_to_ns(SimpleNamespace(sec=sec, nanosec=nanosec)) == time_ns


def test_a_time_before_the_epoch_splits_as_ros_does():
    """builtin_interfaces/Time: sec may be negative, nanosec is always 0..999999999 and adds."""
    assert split_ns(-1) == (-1, NS_PER_S - 1)


def test_stamp_to_s_is_seconds_plus_nanoseconds():
    assert stamp_to_s(SimpleNamespace(sec=3, nanosec=500_000_000)) == 3.5
    assert stamp_to_s(SimpleNamespace(sec=1_766_337_000, nanosec=250_000_000)) == 1_766_337_000.25


def test_seconds_round_to_the_nearest_nanosecond():
    assert seconds_to_ns(1.5) == 1_500_000_000
    assert seconds_to_ns(0.1 + 0.2) == 300_000_000  # 0.30000000000000004 s
    assert seconds_to_ns(-0.25) == -250_000_000


def test_stamp_from_ns_and_from_s_build_builtin_interfaces_time():
    pytest.importorskip("builtin_interfaces.msg", reason="builtin_interfaces comes with the ROS wheels (source env.sh)")
    from builtin_interfaces.msg import Time

    from poulbot.tooling.stamps import stamp_from_ns, stamp_from_s

    stamp = stamp_from_ns(1_766_337_000_123_456_789)
    assert isinstance(stamp, Time) and (stamp.sec, stamp.nanosec) == (1_766_337_000, 123_456_789)
    assert (stamp_from_s(12.75).sec, stamp_from_s(12.75).nanosec) == (12, 750_000_000)
