"""Time sanity (poulbot.tooling.message_time): every kind of stamp, judged on the node's clock, and the age the
safety layer reads never below the time since the last accepted message."""
from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from poulbot.tooling import message_time as mt
from poulbot.tooling.message_time import StampedInput, stamp_seconds

NOW = 1_700_000_000.0  # a wall clock


def test_a_fresh_message_is_accepted_and_ages_from_its_stamp_or_its_reception():
    stream = StampedInput("tracking/group", future_tolerance_s=0.2)
    assert stream.age_s(NOW) == math.inf  # nothing yet
    assert stream.accept(NOW - 0.03, NOW) is None
    assert stream.age_s(NOW) == pytest.approx(0.03)  # the latency the stamp shows
    assert stream.age_s(NOW + 0.5) == pytest.approx(0.53)


def test_one_message_stamped_an_hour_ahead_is_refused_and_the_age_goes_on_growing():
    """Issue 21: one +1 h message switched the stale stop off (a negative age counted as fresh)."""
    stream = StampedInput("vision/robots", future_tolerance_s=0.2)
    assert stream.accept(NOW, NOW) is None
    refusal = stream.accept(NOW + 3600.0, NOW + 0.05)
    assert refusal.kind == mt.IN_THE_FUTURE and "3599.950 s ahead" in refusal.detail
    assert "future_stamp_tolerance_s" in refusal.detail
    assert stream.age_s(NOW + 0.6) == pytest.approx(0.6)  # from the last good one
    assert stream.age_s(NOW + 23.0) == pytest.approx(23.0)


def test_a_stamp_within_the_tolerance_ahead_is_accepted_but_counts_as_just_received():
    stream = StampedInput("pose", future_tolerance_s=0.2)
    assert stream.accept(NOW + 0.15, NOW) is None  # clock skew between two machines
    assert stream.age_s(NOW) == 0.0  # never below 0
    assert stream.age_s(NOW + 0.5) == pytest.approx(0.5)  # reception age, not 0.35
    assert stream.accept(NOW + 0.21, NOW).kind == mt.IN_THE_FUTURE


def test_a_zero_stamp_is_unstamped_and_ages_from_its_reception():
    stream = StampedInput("proximity")
    assert stream.accept(0.0, NOW) is None
    assert stream.age_s(NOW + 0.4) == pytest.approx(0.4)


@pytest.mark.parametrize("stamp", [math.nan, math.inf, -math.inf, -1.0, "soon", None])
def test_a_stamp_that_is_not_a_time_is_refused(stamp):
    stream = StampedInput("pose")
    assert stream.accept(stamp, NOW).kind == mt.NOT_A_TIME
    assert stream.age_s(NOW) == math.inf


def test_a_huge_stamp_is_in_the_future():
    stream = StampedInput("pose")
    assert stream.accept(1e300, NOW).kind == mt.IN_THE_FUTURE
    assert stream.accept(2.0**31, NOW).kind == mt.IN_THE_FUTURE  # the largest builtin_interfaces/Time sec


def test_stamps_that_jump_backwards_are_refused_and_do_not_refresh():
    stream = StampedInput("tracking/group", future_tolerance_s=0.2)
    assert stream.accept(NOW, NOW) is None
    assert stream.accept(NOW - 0.1, NOW + 0.05) is None  # two publishers' small reordering: within tolerance
    refusal = stream.accept(NOW - 5.0, NOW + 0.1)
    assert refusal.kind == mt.BACKWARDS and "5.000 s before" in refusal.detail
    assert stream.age_s(NOW + 0.1) == pytest.approx(0.2)  # since the stamp NOW - 0.1, received at NOW + 0.05
    # Still refused on the next message from the clock that went back: the newest stamp is the reference.
    assert stream.accept(NOW - 4.9, NOW + 0.2).kind == mt.BACKWARDS
    assert stream.accept(NOW + 0.25, NOW + 0.25) is None


def test_an_old_stamp_is_accepted_and_old():
    stream = StampedInput("tracking/group")
    assert stream.accept(NOW - 10.0, NOW) is None  # a lagging sender: its data is 10 s old
    assert stream.age_s(NOW) == pytest.approx(10.0)


def test_before_the_clock_runs_nothing_is_accepted():
    stream = StampedInput("pose")  # use_sim_time with no /clock yet: now = 0
    assert stream.accept(12.5, 0.0).kind == mt.NO_CLOCK
    assert stream.accept(0.0, 0.0).kind == mt.NO_CLOCK
    assert stream.age_s(0.0) == math.inf


def test_sim_time_small_stamps_are_times():
    stream = StampedInput("pose", future_tolerance_s=0.2)
    assert stream.accept(0.04, 0.06) is None  # 40 ms into a simulation
    assert stream.age_s(0.56) == pytest.approx(0.52)


def test_when_the_node_clock_goes_back_what_was_known_is_forgotten():
    stream = StampedInput("pose")
    assert stream.accept(100.0, 100.0) is None
    assert stream.age_s(5.0) == math.inf  # the simulator restarted: stale until a new message
    assert stream.accept(5.0, 5.01) is None  # and the new timeline's stamps are not "backwards"
    assert stream.age_s(5.11) == pytest.approx(0.11)


def test_stamp_seconds_of_a_message_stamp():
    assert stamp_seconds(SimpleNamespace(sec=3, nanosec=500_000_000)) == 3.5
    refusal = stamp_seconds(SimpleNamespace(sec=3, nanosec=1_000_000_000))
    assert refusal.kind == mt.MALFORMED and "nanosec 1000000000" in refusal.detail


@pytest.mark.parametrize("tolerance", [-0.1, math.nan, math.inf])
def test_a_tolerance_that_is_not_a_duration_is_an_error(tolerance):
    with pytest.raises(ValueError, match="future_tolerance_s"):
        StampedInput("pose", tolerance)


# --- fuzz: random stamp sequences on a clock that advances, stalls and jumps ----------------------------------
import os  # noqa: E402

# The full run (POULBOT_FUZZ_EXAMPLES=10000) takes minutes on a loaded machine: the test timeout follows the count.
FUZZ_TIMEOUT_S = max(300.0, 0.1 * int(os.environ.get("POULBOT_FUZZ_EXAMPLES", "200")))
from hypothesis import given, strategies as st  # noqa: E402

from poulbot.tooling.refusals import RefusalCounter  # noqa: E402

KINDS = {mt.NOT_A_TIME, mt.IN_THE_FUTURE, mt.BACKWARDS, mt.NO_CLOCK, mt.MALFORMED}
_offsets = st.one_of(st.floats(-1.0, 1.0), st.floats(allow_nan=True, allow_infinity=True),
                     st.sampled_from([3600.0, -3600.0, 0.2, 0.2000001, 1e300, -1e300]))
_events = st.tuples(
    st.one_of(st.floats(0.0, 0.5), st.floats(-5.0, 5.0), st.sampled_from([0.0, -1e6, 1e6])),  # clock step
    st.one_of(st.tuples(st.just("offset"), _offsets), st.tuples(st.just("absolute"), _offsets),
              st.tuples(st.just("zero"), st.just(0.0))))


@pytest.mark.fuzz
@pytest.mark.timeout(FUZZ_TIMEOUT_S)
@given(start_s=st.one_of(st.just(0.0), st.floats(0.0, 100.0), st.just(NOW)),
       tolerance_s=st.floats(0.0, 5.0), events=st.lists(_events, max_size=40))
def test_fuzz_the_age_is_never_below_the_time_since_the_last_accepted_message(start_s, tolerance_s, events):
    stream, counter = StampedInput("fuzzed", tolerance_s), RefusalCounter()
    now_s, last_received_s, accepted = start_s, None, 0
    for step_s, (how, value) in events:
        now_s = max(now_s + step_s, 0.0)
        if last_received_s is not None and now_s < last_received_s:
            last_received_s = None  # another timeline
        stamp = {"offset": now_s + value, "absolute": value, "zero": 0.0}[how]
        refusal = stream.accept(stamp, now_s)
        if refusal is None:
            last_received_s, accepted = now_s, accepted + 1
        else:
            assert refusal.kind in KINDS and refusal.detail
            counter.count(refusal.kind)
        for later_s in (now_s, now_s + 0.3, now_s + 3600.0):
            age = stream.age_s(later_s)
            if last_received_s is None:
                assert age == math.inf
            else:
                assert age >= later_s - last_received_s >= 0.0
    assert accepted + counter.total == len(events)
