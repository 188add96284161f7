"""A recorder killed with SIGKILL mid-recording (no chance to close anything) leaves a bag whose complete
chunks (MCAP) or commits (SQLITE3) hold every message received up to one flush interval before the kill, in
order and without a gap, readable by independent readers; `bag info` then says what to do, and after
`bag reindex` the bag is whole again."""
from __future__ import annotations

import importlib
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from test.helpers.bag_readers import mcap_messages, sequence_number, sqlite_rows, stamp_ns
from test.helpers.ros_testing import HELPERS, process, ros_node

pytestmark = pytest.mark.graph

PEER = HELPERS / "bag_graph_peer.py"
FLUSH_S = 0.5
DELIVERY_MARGIN_S = 0.5  # publish -> recorder callback on a loaded machine, and the flush timer's period
CHECKED = ("/camera/image_raw", "/tracking/chicks", "/tracking/group")


def recorded(log: Path, topic: str) -> int:
    lines = [line for line in log.read_text().splitlines() if line.startswith("[record] ") and " msgs " in line]
    match = re.search(re.escape(topic) + r" (\d+) msgs", lines[-1]) if lines else None
    return int(match.group(1)) if match else 0


def get_message(msgtype: str):
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def kill_while_recording(tmp_path: Path, storage: str):
    """Record the live graph, SIGKILL the recorder after ~3 s; return the kill time and the stamps of every
    message this test itself received (reliably) up to then, per topic."""
    from poulbot_msgs.msg import ExperimentEvent, GroupState, TrackedChickArray
    from sensor_msgs.msg import Image

    from poulbot.tooling.qos import event_qos, sensor_qos, state_qos

    bag, log = tmp_path / "bag", tmp_path / "record.log"
    witnessed = {topic: [] for topic in CHECKED}
    command = ["poulbot", "bag", "record", "-o", str(bag), "--storage", storage, "--flush-interval", str(FLUSH_S),
               "--status-interval", "0.2", "-a", "--exclude", "^/(rosout|parameter_events)$"]
    with ros_node("bag_kill_witness") as ros, process(command, log) as recorder:
        for cls, topic, qos in ((Image, "/camera/image_raw", sensor_qos(50)), (TrackedChickArray, "/tracking/chicks",
                                state_qos(50)), (GroupState, "/tracking/group", state_qos(50)),
                                (ExperimentEvent, "/experiment/events", event_qos())):
            ros.node.create_subscription(cls, topic, lambda m, t=topic: witnessed.get(t, []).append(stamp_ns(m)), qos)
        peer = [sys.executable, str(PEER), "--duration", "60", "--counts", str(tmp_path / "sent.json"),
                "--image-size", "64x48", "--subscribers", "2"]  # ~170 KB/s: chunks close on time, not at 1 MiB
        with process(peer, tmp_path / "peer.log"):
            ros.spin_until(lambda: recorded(log, "/tracking/chicks") >= 30, 60, "3 s of recording")
            killed_ns = time.time_ns()
            os.killpg(recorder.pid, signal.SIGKILL)
            recorder.wait(timeout=10)
    return bag, killed_ns, witnessed


def check_prefix(bag_messages: dict[str, list[tuple[int, int]]], killed_ns: int, witnessed: dict) -> None:
    deadline_ns = killed_ns - int((FLUSH_S + DELIVERY_MARGIN_S) * 1e9)
    for topic in CHECKED:
        sequences = [seq for seq, _stamp in bag_messages[topic]]
        assert sequences == list(range(len(sequences))), f"{topic}: a gap or disorder in what survived"
        on_disk = {stamp for _seq, stamp in bag_messages[topic]}
        due = [stamp for stamp in witnessed[topic] if stamp < deadline_ns]
        assert len(due) >= 20, topic
        missing = [stamp for stamp in due if stamp not in on_disk]
        assert not missing, f"{topic}: {len(missing)} messages older than the flush interval were lost"
        # No more than was published. The witness is another subscriber: when the recorder is killed, a message
        # or two that reached the recorder may not yet have reached it.
        assert len(sequences) <= len(witnessed[topic]) + 2, f"{topic}: more messages than were published"


def test_sigkill_leaves_every_complete_mcap_chunk_readable(tmp_path):
    bag, killed_ns, witnessed = kill_while_recording(tmp_path, "mcap")
    assert not (bag / "metadata.yaml").exists()
    messages, complete = mcap_messages(bag / "bag_0.mcap")
    assert not complete  # killed: no summary, no footer; the chunks before are whole
    per_topic = {topic: [(sequence_number(topic, m), stamp_ns(m)) for t, _log_time, m in messages if t == topic]
                 for topic in CHECKED}
    check_prefix(per_topic, killed_ns, witnessed)
    info = subprocess.run(["poulbot", "bag", "info", str(bag)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 2 and "no metadata.yaml" in info.stderr and "poulbot bag reindex" in info.stderr
    check_reindexed(bag, len(messages))


def check_reindexed(bag: Path, survivors: int) -> None:
    """After `bag reindex`, the bag is whole: info and rosbags read exactly what survived."""
    from rosbags.highlevel import AnyReader

    result = subprocess.run(["poulbot", "bag", "reindex", str(bag)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert f"recovered {survivors} messages" in result.stdout
    info = subprocess.run(["poulbot", "bag", "info", str(bag)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0 and f"Messages:          {survivors}" in info.stdout
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == survivors
    assert sorted(p.name for p in bag.iterdir()) in (["bag_0.mcap", "metadata.yaml"], ["bag_0.db3", "metadata.yaml"])


def test_sigkill_leaves_every_sqlite3_commit_readable(tmp_path):
    from rclpy.serialization import deserialize_message

    bag, killed_ns, witnessed = kill_while_recording(tmp_path, "sqlite3")
    rows = sqlite_rows(bag / "bag_0" / "bag_0.db3")
    per_topic = {topic: [] for topic in CHECKED}
    for topic, msgtype, _timestamp, data in rows:
        if topic in per_topic:
            message = deserialize_message(data, get_message(msgtype))
            per_topic[topic].append((sequence_number(topic, message), stamp_ns(message)))
    check_prefix(per_topic, killed_ns, witnessed)
    check_reindexed(bag, len(rows))
