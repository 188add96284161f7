"""`poulbot bag record` against a live graph in another process (bag_graph_peer.py: images at 10 Hz,
TrackedChickArray, GroupState, transient-local ExperimentEvent): every message sent is in the bag, with its
receive time, the publishers' type hashes and QoS, readable by independent readers; new topics are picked up;
SIGINT and SIGTERM close a valid bag; splitting lists every file; bad input gets a clear error."""
from __future__ import annotations

import importlib
import re
import signal
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from ruamel.yaml import YAML

from test.helpers.bag_readers import mcap_messages, sequence_number, sqlite_rows, stamp_ns
from test.helpers.bag_live import HEIGHT, TOPICS, WIDTH, record_live_graph, wait_for
from test.helpers.ros_testing import process

pytestmark = pytest.mark.graph


def check_metadata(bag: Path, sent: dict, hashes: dict) -> dict:
    info = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    for topic in TOPICS:
        assert topics[topic]["message_count"] == sent[topic], topic
        assert hashes[topic] == {topics[topic]["topic_metadata"]["type_description_hash"]}, topic
        assert topics[topic]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    assert info["version"] == 9
    assert info["message_count"] == sum(t["message_count"] for t in topics.values())
    return info


def check_messages(messages: list[tuple[str, int, object]], sent: dict) -> None:
    """Every sequence number once, in order; stamped with the receive time (after the send time, by little)."""
    sequences, delays = defaultdict(list), []
    for topic, timestamp, message in messages:
        if topic not in sent:
            continue
        sequences[topic].append(sequence_number(topic, message))
        delays.append(timestamp - stamp_ns(message))
    for topic, count in sent.items():
        assert sequences[topic] == list(range(count)), topic
    assert min(delays) > 0 and np.median(delays) < 0.2e9, "timestamps are receive times"


def get_message(msgtype: str):
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def expected_pixels() -> bytes:
    return np.random.default_rng(1).integers(0, 255, (HEIGHT, WIDTH, 3), dtype=np.uint8).tobytes()


def test_mcap_recording_of_a_live_graph_loses_nothing_and_splits(tmp_path):
    bag, sent, code, log, hashes = record_live_graph(
        tmp_path, ["--max-bag-duration", "1", "camera/image_raw", "tracking/chicks", "tracking/group",
                   "experiment/events"], signal.SIGINT)
    assert code == 0, log
    assert sent["/camera/image_raw"] >= 25 and sent["/experiment/events"] >= 5
    info = check_metadata(bag, sent, hashes)
    files = info["relative_file_paths"]
    assert len(files) >= 3 and sorted(p.name for p in bag.glob("*.mcap")) == sorted(files)  # 3 s in 1 s files
    messages, complete = [], True
    for name in files:
        file_messages, file_complete = mcap_messages(bag / name)
        messages += file_messages
        complete &= file_complete
    assert complete
    check_messages(messages, sent)
    from mcap.reader import make_reader  # the indexed path: each file's summary and chunk index
    from mcap_ros2.decoder import DecoderFactory

    indexed = []
    for name in files:
        with (bag / name).open("rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            indexed += [(c.topic, m.log_time, d) for _s, c, m, d in reader.iter_decoded_messages(log_time_order=True)]
    check_messages(indexed, sent)
    image = next(m for t, _s, m in messages if t == "/camera/image_raw")
    assert (image.width, image.height, image.encoding) == (WIDTH, HEIGHT, "bgr8")
    assert bytes(image.data) == expected_pixels()

    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability, QosReliability

    with AnyReader([bag]) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
        assert (qos["/experiment/events"].reliability, qos["/experiment/events"].durability) == \
            (QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)
        assert qos["/camera/image_raw"].reliability == QosReliability.BEST_EFFORT
        assert qos["/tracking/chicks"].reliability == QosReliability.RELIABLE
    assert re.search(r"/camera/image_raw \d+ msgs [\d.]+ [KM]iB", log)  # the status line
    assert "subscribed to /experiment/events (poulbot_msgs/msg/ExperimentEvent, reliable, transient_local)" in log


def test_sqlite3_recording_of_every_topic_is_closed_by_sigterm(tmp_path):
    bag, sent, code, log, hashes = record_live_graph(
        tmp_path, ["-a", "--exclude", "^/(rosout|parameter_events)$", "--storage", "sqlite3"], signal.SIGTERM)
    assert code == 0, log
    info = check_metadata(bag, sent, hashes)
    assert info["storage_identifier"] == "sqlite3" and info["relative_file_paths"] == ["bag_0.db3"]
    rows = sqlite_rows(bag / "bag_0.db3")
    assert {topic for topic, _type, _t, _d in rows} == set(TOPICS)  # excluded topics are not there

    from rclpy.serialization import deserialize_message

    messages = [(topic, stamp, deserialize_message(data, get_message(msgtype))) for topic, msgtype, stamp, data in rows]
    check_messages(messages, sent)

    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        decoded = [(c.topic, t, reader.deserialize(d, c.msgtype)) for c, t, d in reader.messages()]
    check_messages(decoded, sent)
    image = next(m for topic, _t, m in decoded if topic == "/camera/image_raw")
    assert image.data.tobytes() == expected_pixels()


def test_a_topic_never_seen_is_an_error_and_the_bag_is_still_closed(tmp_path):
    bag, log = tmp_path / "bag", tmp_path / "record.log"
    with process(["poulbot", "bag", "record", "-o", str(bag), "/no/such/topic"], log) as recorder:
        wait_for(lambda: "recording to" in log.read_text(), 30, "the recorder to start")
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(timeout=30) == 1
    assert "never saw a publisher of /no/such/topic" in log.read_text()
    assert (bag / "metadata.yaml").exists()


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["poulbot", *args], capture_output=True, text=True, timeout=60)


def test_bad_arguments_get_a_clear_error(tmp_path):
    result = run_cli("bag", "record", "-a", "--storage", "rosbag1", "-o", str(tmp_path / "x"))
    assert result.returncode == 2 and "invalid choice: 'rosbag1'" in result.stderr
    result = run_cli("bag", "record", "-o", str(tmp_path / "x"))
    assert result.returncode == 2 and "nothing to record" in result.stderr
    (tmp_path / "exists").mkdir()
    result = run_cli("bag", "record", "-a", "-o", str(tmp_path / "exists"))
    assert result.returncode == 2 and "exists already" in result.stderr
    for verb in ("info", "play"):
        result = run_cli("bag", verb, str(tmp_path / "missing"))
        assert result.returncode == 2 and f"poulbot bag {verb}: error: no bag at" in result.stderr
    result = run_cli("bag", "reindex", str(tmp_path / "missing"))
    assert result.returncode == 2 and "poulbot bag reindex: error: no bag folder at" in result.stderr
    result = run_cli("bag", "reindex", str(tmp_path / "exists"))
    assert result.returncode == 2 and "holds no bag file" in result.stderr


@pytest.mark.parametrize("verb, expected", [
    ("record", ["-o DIR", "--storage {mcap,sqlite3}", "--exclude REGEX", "--max-bag-duration S", "-a, --all",
                "receive time", "examples:"]),
    ("play", ["--rate RATE", "--loop", "--topics TOPIC", "--clock [HZ]", "original timing", "examples:"]),
    ("info", ["DIR", "files, size, storage, duration"]),
    ("reindex", ["DIR", "recorder was killed", "metadata.yaml lists every file"]),
])
def test_help_of_each_verb(verb, expected):
    result = run_cli("bag", verb, "--help")
    assert result.returncode == 0
    text = " ".join(result.stdout.split())
    for fragment in expected:
        assert fragment in text, fragment


def test_a_late_recorder_still_gets_the_transient_local_history(tmp_path):
    """DESIGN.md: events are transient local so that a recorder started late still gets the session's events."""
    import json

    from test.helpers.bag_live import PEER, last_status

    counts, bag, log = tmp_path / "sent.json", tmp_path / "bag", tmp_path / "record.log"
    peer = [sys.executable, str(PEER), "--duration", "1.2", "--counts", str(counts), "--image-size", "8x8",
            "--subscribers", "0"]
    with process(peer, tmp_path / "peer.log"):
        wait_for(counts.exists, 60, "the graph to publish")  # every event is sent before the recorder exists
        events = json.loads(counts.read_text())["/experiment/events"]
        assert events >= 2
        with process(["poulbot", "bag", "record", "-o", str(bag), "--status-interval", "0.2",
                      "experiment/events"], log) as recorder:
            wait_for(lambda: last_status(log).get("/experiment/events", 0) >= events, 30, "the history")
            recorder.send_signal(signal.SIGINT)
            assert recorder.wait(timeout=30) == 0
    messages, complete = mcap_messages(bag / "bag_0.mcap")
    assert complete and [sequence_number(t, m) for t, _s, m in messages] == list(range(events))


def test_regex_file_compression_and_size_splits_make_one_bag_for_info_and_readers(tmp_path):
    from backports import zstd
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    bag, sent, code, log, hashes = record_live_graph(
        tmp_path, ["-e", "^/(camera|tracking|experiment)/", "--compression-mode", "file", "--max-bag-size",
                   "3000000"], signal.SIGINT)
    assert code == 0, log
    info = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    files = info["relative_file_paths"]
    assert len(files) >= 3 and files == [f"bag_{i}.mcap.zstd" for i in range(len(files))]
    assert (info["compression_mode"], info["compression_format"], info["ros_distro"]) == ("FILE", "zstd", "jazzy")
    recorded = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    wanted = sent  # -e: the graph's topics, not /rosout or /parameter_events
    assert recorded == wanted
    with AnyReader([bag]) as reader:
        decoded = [(c.topic, t, reader.deserialize(d, c.msgtype)) for c, t, d in reader.messages()]
    check_messages(decoded, wanted)
    first = tmp_path / "bag_0.mcap"
    first.write_bytes(zstd.decompress((bag / files[0]).read_bytes()))
    with first.open("rb") as stream:
        channels = make_reader(stream).get_summary().channels.values()
    assert {c.topic: c.metadata["topic_type_hash"] for c in channels} == \
        {t: next(iter(hashes[t])) for t in wanted}  # rosbag2's channel metadata: the publishers' hashes
    result = run_cli("bag", "info", str(bag))
    assert result.returncode == 0, result.stderr
    assert "Compression:       zstd (FILE)" in result.stdout
    assert f"Messages:          {sum(wanted.values())}" in result.stdout and files[-1] in result.stdout


def test_the_status_is_one_line_rewritten_on_a_terminal(tmp_path):
    import os
    import select
    import time

    controller, terminal = os.openpty()
    bag = tmp_path / "bag"
    counts = tmp_path / "sent.json"
    recorder = subprocess.Popen(["poulbot", "bag", "record", "-a", "-x", "^/(rosout|parameter_events)$", "-o",
                                 str(bag)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=terminal,
                                start_new_session=True)
    output = b""
    try:
        from test.helpers.bag_live import PEER

        peer = [sys.executable, str(PEER), "--duration", "3", "--counts", str(counts), "--image-size", "64x48"]
        with process(peer, tmp_path / "peer.log"):
            deadline = time.monotonic() + 90
            while output.count(b"\r\x1b[K[record]") < 3 and time.monotonic() < deadline:
                if select.select([controller], [], [], 0.5)[0]:
                    output += os.read(controller, 65536)
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(timeout=30) == 0
        while select.select([controller], [], [], 0.5)[0]:
            try:
                output += os.read(controller, 65536)
            except OSError:
                break
    finally:
        if recorder.poll() is None:
            recorder.kill()
        os.close(controller)
        os.close(terminal)
    text = output.decode(errors="replace")
    rewritten = [part.split("\r\n")[0] for part in text.split("\r\x1b[K")[1:]]
    assert len(rewritten) >= 3, text
    # One short line, rewritten in place: totals and the rate, not the 1.7 kB list of every topic.
    assert all(line.startswith("[record] ") and " | " not in line and len(line) < 120 for line in rewritten)
    assert re.search(r"\[record\] [\d.]+ s, \d+ topics, \d+ msgs [\d.]+ [KM]?i?B \(", rewritten[-1])
    final = [line for line in text.split("\r\n") if line.startswith("[record] ") and " | " in line]
    assert final, text  # at the end, the full per-topic status once
