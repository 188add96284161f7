"""`poulbot bag play` and `bag info` on a bag recorded from a live graph: a subscriber in another process gets
every message with the recording's timing, transient-local events, /clock with the
recording's time; --rate, --topics and --loop do what they say; `bag info` reports what the bag holds."""
from __future__ import annotations

import signal
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from test.helpers.bag_live import TOPICS, record_live_graph, wait_for
from test.helpers.bag_readers import sequence_number
from test.helpers.ros_testing import HELPERS, process

pytestmark = pytest.mark.graph

LISTENER = HELPERS / "bag_listener.py"


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A bag of the live graph and, per (topic, sequence number), the receive time it was recorded with."""
    from rosbags.highlevel import AnyReader

    bag, sent, code, log, _hashes = record_live_graph(tmp_path_factory.mktemp("play"), [*TOPICS], signal.SIGINT)
    assert code == 0, log
    stamps = {}
    with AnyReader([bag]) as reader:
        for connection, timestamp, data in reader.messages():
            message = reader.deserialize(data, connection.msgtype)
            stamps[(connection.topic, sequence_number(connection.topic, message))] = timestamp
        span = (reader.start_time, reader.end_time)
    return bag, sent, stamps, span


def heard(path: Path) -> dict[str, list[tuple[int, int]]]:
    lines = defaultdict(list)
    if path.exists():
        for line in path.read_text().splitlines():
            topic, value, received = line.split()
            lines[topic].append((int(value), int(received)))
    return lines


def play(bag: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["poulbot", "bag", "play", str(bag), "--wait-for-subscribers", "30", "--delay", "0.5",
                           *args], capture_output=True, text=True, timeout=120)


def test_replay_has_the_recorded_timing_every_message_and_the_clock(recording, tmp_path):
    bag, sent, stamps, (start_ns, end_ns) = recording
    output = tmp_path / "heard.txt"
    with process([sys.executable, str(LISTENER), "--output", str(output)], tmp_path / "listener.log"):
        result = play(bag, "--clock", "100")
        assert result.returncode == 0, result.stderr
        wait_for(lambda: all(len(heard(output)[t]) >= sent[t] for t in TOPICS), 20, "every replayed message")
    lines = heard(output)
    for topic in TOPICS:
        assert sorted(seq for seq, _r in lines[topic]) == list(range(sent[topic])), topic
    # Timing: arrival minus recorded receive time is the same for every message, up to the player's error.
    offsets = np.array([received - stamps[(topic, seq)] for topic in ("/camera/image_raw", "/tracking/chicks",
                                                                       "/tracking/group")
                        for seq, received in lines[topic]], dtype=np.int64)
    errors_ms = np.abs(offsets - np.median(offsets)) / 1e6
    print(f"replay timing error: median {np.median(errors_ms):.2f} ms, 90th percentile "
          f"{np.percentile(errors_ms, 90):.2f} ms over {len(errors_ms)} messages")
    # Judged loosely (a player that ignored the timing would be seconds off; a loaded machine delivers some
    # messages late): the timing error's figures are the bag_play bench's.
    assert np.median(errors_ms) < 100.0
    clock = [value for value, _r in lines["/clock"]]
    assert len(clock) >= 100 * (end_ns - start_ns) / 1e9 * 0.5
    assert clock == sorted(clock) and start_ns <= clock[0] and clock[-1] <= end_ns + 20_000_000


def test_rate_and_topics(recording, tmp_path):
    bag, sent, stamps, _span = recording
    output = tmp_path / "heard.txt"
    with process([sys.executable, str(LISTENER), "--output", str(output)], tmp_path / "listener.log"):
        result = play(bag, "--rate", "2", "--topics", "tracking/chicks")
        assert result.returncode == 0, result.stderr
        wait_for(lambda: len(heard(output)["/tracking/chicks"]) >= sent["/tracking/chicks"], 20, "the replay")
        lines = heard(output)
        assert set(lines) == {"/tracking/chicks"}
        received = sorted(r for _s, r in lines["/tracking/chicks"])
        recorded = sorted(t for (topic, _s), t in stamps.items() if topic == "/tracking/chicks")
        # At rate 2 the replay takes about half the recorded span (rate 1: all of it). Judged loosely: a loaded
        # machine delivers some messages late; the replay's timing error is the record bench's figure.
        ratio = (received[-1] - received[0]) / (recorded[-1] - recorded[0])
        assert 0.35 < ratio < 0.8, ratio



def test_loop_plays_again_until_ctrl_c(recording, tmp_path):
    bag, sent, _stamps, _span = recording
    output = tmp_path / "heard.txt"
    with process([sys.executable, str(LISTENER), "--output", str(output)], tmp_path / "listener.log"):
        with process(["poulbot", "bag", "play", str(bag), "--loop", "--rate", "4", "--topics", "/tracking/group",
                      "--wait-for-subscribers", "30", "--delay", "0.5"], tmp_path / "loop.log") as player:
            wait_for(lambda: len(heard(output)["/tracking/group"]) >= 2 * sent["/tracking/group"] + 5, 30,
                     "two passes and more")
            player.send_signal(signal.SIGINT)
            assert player.wait(timeout=10) == 0
    sequences = [seq for seq, _r in heard(output)["/tracking/group"]]
    count = sent["/tracking/group"]
    assert sequences[:2 * count] == list(range(count)) * 2


def test_unknown_topic_and_bad_rate_are_errors(recording):
    bag = recording[0]
    result = subprocess.run(["poulbot", "bag", "play", str(bag), "--topics", "/no/such"], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 2
    assert "/no/such not in the bag; it has: /camera/image_raw, /experiment/events" in result.stderr
    result = subprocess.run(["poulbot", "bag", "play", str(bag), "--rate", "0"], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2 and "must be > 0" in result.stderr


def test_info_reports_the_recorded_graph(recording):
    bag, sent, stamps, (start_ns, end_ns) = recording
    result = subprocess.run(["poulbot", "bag", "info", str(bag)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    text = result.stdout
    assert text.startswith("Files:             bag_0.mcap\nBag size:          ")
    assert "Storage id:        mcap" in text
    assert f"Messages:          {sum(sent.values())}" in text
    assert f"Duration:          {(end_ns - start_ns - 1) / 1e9:.3f}s" in text
    for topic, count in sent.items():
        assert f"Topic: {topic} | Type: " in text and f"{topic} | Type: " in text
        line = next(line for line in text.splitlines() if f"Topic: {topic} |" in line)
        assert line.endswith(f"| Count: {count} | Serialization Format: cdr")
    assert "Type: sensor_msgs/msg/Image" in text and "Type: poulbot_msgs/msg/ExperimentEvent" in text
