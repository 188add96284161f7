"""The player's decisions without ROS: pause, step and rate changes keep bag time continuous, keys typed on a
terminal become commands, --remap and --exclude are parsed and checked, and the progress line says where the
replay is."""
import math

import pytest

from poulbot.bag.player import (
    KEYS,
    PlaybackClock,
    apply_command,
    key_commands,
    parse_remaps,
    progress_line,
    select_topics,
)
from poulbot.bag.writer import BagError

S = 1_000_000_000


def test_pause_holds_bag_time_and_resume_continues_from_it():
    clock = PlaybackClock(bag_start_ns=10 * S, wall_start_s=100.0)
    assert clock.bag_time_ns(102.0) == 12 * S
    clock.pause(102.0)
    assert clock.bag_time_ns(110.0) == 12 * S and math.isinf(clock.due(13 * S))
    clock.resume(110.0)  # eight seconds of wall time paused: the bag goes on from 12 s
    assert clock.bag_time_ns(111.0) == 13 * S and clock.due(13 * S) == pytest.approx(111.0)


def test_a_rate_change_keeps_bag_time_continuous():
    clock = PlaybackClock(0, 0.0, rate=1.0)
    clock.set_rate(2.0, 4.0)  # at 4 s of bag time
    assert clock.bag_time_ns(4.0) == 4 * S and clock.bag_time_ns(5.0) == 6 * S
    assert clock.due(8 * S) == pytest.approx(6.0)
    with pytest.raises(BagError, match="must be > 0"):
        clock.set_rate(0.0, 5.0)


def test_keys_become_commands_and_a_step_only_plays_while_paused():
    assert key_commands(b" s\x1b[A\x1b[Bq\x1b[C\x1b[D") == ["pause", "step", "faster", "slower", "step"]
    assert set(KEYS.values()) == {"pause", "step", "faster", "slower"}
    clock = PlaybackClock(0, 0.0)
    assert not apply_command(clock, "step", 1.0)  # playing: a step is nothing
    assert apply_command(clock, "faster", 1.0) is False and clock.rate == pytest.approx(1.1)
    apply_command(clock, "slower", 1.0)
    assert clock.rate == pytest.approx(1.0)
    apply_command(clock, "pause", 2.0)
    assert clock.paused and apply_command(clock, "step", 3.0)
    clock.step_to(5 * S)  # the stepped message's time: bag time moves on to it, never back
    clock.step_to(4 * S)
    assert clock.bag_time_ns(9.0) == 5 * S
    apply_command(clock, "pause", 10.0)
    assert not clock.paused and clock.due(6 * S) == pytest.approx(11.0)


def test_remaps_and_excludes():
    assert parse_remaps(["camera/image_raw:=replay/image_raw", "/clock:=/old_clock"]) == {
        "/camera/image_raw": "/replay/image_raw", "/clock": "/old_clock"}
    for bad in ("camera/image_raw", ":=/x", "/a:="):
        with pytest.raises(BagError, match="expected FROM:=TO"):
            parse_remaps([bad])
    recorded = ["/camera/image_raw", "/experiment/events", "/tracking/chicks"]
    assert select_topics(recorded, None, "^/experiment/") == ["/camera/image_raw", "/tracking/chicks"]
    assert select_topics(recorded, ["tracking/chicks", "experiment/events"], "events") == ["/tracking/chicks"]
    with pytest.raises(BagError, match="not a valid regular expression"):
        select_topics(recorded, None, "(")


def test_the_progress_line_says_where_the_replay_is():
    clock = PlaybackClock(10 * S, 0.0, rate=2.0)
    line = progress_line(clock.bag_time_ns(3.0), 10 * S, 20 * S, clock, 42)
    assert line == "[play] 6.0 / 20.0 s (30 %), rate 2.00, 42 messages, playing"
    clock.pause(3.0)
    assert progress_line(clock.bag_time_ns(9.0), 10 * S, 20 * S, clock, 42).endswith("paused")
    assert "(100 %)" in progress_line(40 * S, 10 * S, 20 * S, clock, 0)
