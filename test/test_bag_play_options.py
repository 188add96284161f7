"""`poulbot bag play`'s options against a subscriber in this process: one /clock (the recorded one when the bag
has it, else the player's, never both), --remap, --exclude and --start-offset, keys on a terminal (start
paused, step one message, resume), a progress line, and a bag split in files played as one."""
from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from test.helpers.ros_testing import process, ros_node, wait_for

pytestmark = pytest.mark.graph

START_NS = 1_797_000_000_000_000_000
SIM_START_NS = 1_000 * 10**9
PERIOD_NS = 50_000_000  # /chatter and /other at 20 Hz
CLOCK_PERIOD_NS = 20_000_000  # a simulator's /clock at 50 Hz
TICK_NS = 10_000_000


def write_bag(path: Path, seconds: float = 2.0, with_clock: bool = True, **options) -> int:
    """/chatter and /other (std_msgs/String "0", "1", ...) and, `with_clock`, the simulator's /clock (sim time
    from 1000 s) recorded at wall receive times from START_NS. Returns the messages per String topic."""
    from poulbot.bag.typestore import BagTypestore
    from poulbot.bag.writer import SplitBagWriter

    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    zero = QosTime(0, 0)
    reliable = [Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE, zero, zero,
                    QosLiveliness.AUTOMATIC, zero, False)]
    store = BagTypestore()
    types = store.store.types
    writer = SplitBagWriter(path, "mcap", typestore=store, **options)
    topics = [writer.add_topic(t, "std_msgs/msg/String", reliable) for t in ("/chatter", "/other")]
    clock = writer.add_topic("/clock", "rosgraph_msgs/msg/Clock", reliable) if with_clock else None
    count = int(seconds * 1e9 / PERIOD_NS)
    for tick in range(int(seconds * 1e9 / TICK_NS)):
        t = tick * TICK_NS
        if clock is not None and t % CLOCK_PERIOD_NS == 0:
            sim = SIM_START_NS + t
            message = types["rosgraph_msgs/msg/Clock"](clock=types["builtin_interfaces/msg/Time"](
                sec=sim // 10**9, nanosec=sim % 10**9))
            writer.write(clock, START_NS + t, bytes(store.store.serialize_cdr(message, "rosgraph_msgs/msg/Clock")))
        if t % PERIOD_NS == 0:
            for record in topics:
                data = types["std_msgs/msg/String"](data=str(t // PERIOD_NS))
                writer.write(record, START_NS + t + 1, bytes(store.store.serialize_cdr(data, "std_msgs/msg/String")))
    writer.close()
    return count


class Heard:
    """What a subscriber in this process heard on String topics and /clock."""

    def __init__(self, ros, topics: list[str]):
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        self.ros, self.strings, self.clock = ros, {t: [] for t in topics}, []
        for topic in topics:
            ros.node.create_subscription(String, topic, lambda m, t=topic: self.strings[t].append(int(m.data)), 100)
        ros.node.create_subscription(Clock, "/clock", lambda m: self.clock.append(
            m.clock.sec * 10**9 + m.clock.nanosec), 100)

    def play(self, bag: Path, *args: str, log: Path) -> str:
        with process(["poulbot", "bag", "play", str(bag), "--wait-for-subscribers", "30", *args], log) as player:
            self.ros.spin_until(lambda: player.poll() is not None, 120, f"the player to exit ({log})")
            assert player.returncode == 0, log.read_text()
        return log.read_text()


def test_the_recorded_clock_is_played_and_the_player_adds_none(tmp_path):
    bag = tmp_path / "bag"
    count = write_bag(bag)
    with ros_node("clock_listener") as ros:
        heard = Heard(ros, ["/chatter"])
        log = heard.play(bag, "--clock", "--exclude", "^/other$", log=tmp_path / "play.log")
        ros.spin_until(lambda: len(heard.strings["/chatter"]) >= count, 10, "every message")
    assert "playing the recorded one (the player publishes none)" in log
    assert heard.clock and heard.clock == sorted(heard.clock)
    assert all(SIM_START_NS <= value < SIM_START_NS + 3 * 10**9 for value in heard.clock)  # sim time only


def test_without_a_recorded_clock_the_player_publishes_the_recording_time(tmp_path):
    bag = tmp_path / "bag"
    count = write_bag(bag, with_clock=False)
    with ros_node("clock_listener") as ros:
        heard = Heard(ros, ["/chatter"])
        heard.play(bag, "--clock", "50", "--topics", "chatter", log=tmp_path / "play.log")
        ros.spin_until(lambda: len(heard.strings["/chatter"]) >= count, 10, "every message")
    assert len(heard.clock) >= 20 and heard.clock == sorted(heard.clock)
    assert START_NS <= heard.clock[0] and heard.clock[-1] <= START_NS + 2 * 10**9 + 10**8


def test_remap_exclude_and_start_offset(tmp_path):
    bag = tmp_path / "bag"
    count = write_bag(bag, seconds=3.0, max_duration_s=1.0)  # three files, played as one bag
    assert len(list(bag.glob("*.mcap"))) == 3
    with ros_node("remap_listener") as ros:
        heard = Heard(ros, ["/replayed", "/chatter", "/other"])
        log = heard.play(bag, "--remap", "chatter:=replayed", "--exclude", "^/(other|clock)$", "--start-offset",
                         "1.5", log=tmp_path / "play.log")
        ros.spin_until(lambda: len(heard.strings["/replayed"]) >= count - 30, 10, "the replay")
    assert heard.strings["/replayed"] == list(range(30, count))  # from 1.5 s at 20 Hz, across the files
    assert heard.strings["/chatter"] == [] and heard.strings["/other"] == [] and heard.clock == []
    assert "/chatter as /replayed" in log and "[play] published" in log


def test_keys_on_a_terminal_start_step_and_resume_and_progress_is_printed(tmp_path):
    bag = tmp_path / "bag"
    count = write_bag(bag, with_clock=False)
    controller, terminal = os.openpty()
    log = tmp_path / "play.log"
    try:
        with ros_node("keys_listener") as ros:
            heard = Heard(ros, ["/chatter"])
            with process(["poulbot", "bag", "play", str(bag), "--topics", "chatter", "--start-paused",
                          "--wait-for-subscribers", "30"], log, stdin=terminal) as player:
                wait_for(lambda: "[play] keys: space" in log.read_text(), 60, "the player's key help")
                with pytest.raises(TimeoutError):  # paused: nothing is played
                    ros.spin_until(lambda: heard.strings["/chatter"], 1.0, "a message while paused")
                os.write(controller, b"s")
                ros.spin_until(lambda: heard.strings["/chatter"], 20, "the stepped message")
                with pytest.raises(TimeoutError):  # one step: one message, then paused again
                    ros.spin_until(lambda: len(heard.strings["/chatter"]) > 1, 1.0, "a second message")
                os.write(controller, b" ")
                ros.spin_until(lambda: player.poll() is not None, 60, "the replay to end")
                assert player.returncode == 0, log.read_text()
            ros.spin_until(lambda: len(heard.strings["/chatter"]) >= count, 10, "every message")
    finally:
        os.close(controller)
        os.close(terminal)
    assert heard.strings["/chatter"] == list(range(count))
    text = log.read_text()
    assert "[play] 0.0 / 2.0 s (0 %), rate 1.00, 0 messages, paused" in text  # not a terminal: every 10 s
    assert f"[play] published {count} messages" in text


def test_bad_options_are_clear_errors(tmp_path):
    bag = tmp_path / "bag"
    write_bag(bag, seconds=0.5)
    for args, expected in ((["--remap", "chatter"], "expected FROM:=TO"),
                           (["--exclude", "("], "not a valid regular expression"),
                           (["--exclude", "."], "no topic left to play"),
                           (["--start-offset", "-1"], "must be >= 0")):
        result = subprocess.run(["poulbot", "bag", "play", str(bag), *args], capture_output=True, text=True,
                                timeout=60)
        assert result.returncode == 2 and expected in result.stderr, (args, result.stderr)


def test_bag_info_into_a_closed_pipe_exits_quietly(tmp_path):
    """`poulbot bag info BAG | head -1`: the reader is gone before the report is written (here: at once)."""
    bag = tmp_path / "bag"
    write_bag(bag, seconds=0.5)
    info = subprocess.Popen(["poulbot", "bag", "info", str(bag)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    info.stdout.close()  # as `head` does once it has its line
    _out, errors = info.communicate(timeout=120)
    assert info.returncode == 0 and errors == b"", errors.decode()
