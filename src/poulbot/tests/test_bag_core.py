"""poulbot.bag without ROS: type hashes equal rosidl's, the QoS rule, split files and metadata, the flush policy
that keeps a killed MCAP bag readable, SQLITE3 commits, topic selection and `bag info`."""
from __future__ import annotations

import io
import json
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from poulbot.bag.info import bag_info_text
from poulbot.bag.player import PlaybackClock, check_bag_dir, select_topics
from poulbot.bag.qos_profiles import matching_qos
from poulbot.bag.recorder import TopicSelection, status_line
from poulbot.bag.typestore import BagTypestore, UnknownTypeError, find_msg_file
from poulbot.bag.writer import BagError, SplitBagWriter

MCAP_MAGIC = b"\x89MCAP0\r\n"


def qos(reliable: bool, transient: bool) -> Qos:
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if transient else QosDurability.VOLATILE, zero, zero,
               QosLiveliness.AUTOMATIC, zero, False)


def test_project_type_hashes_equal_those_rosidl_generated():
    store = BagTypestore()
    msg_dir = find_msg_file("poulbot_msgs/msg/TrackedChickArray").parent
    checked = 0
    for json_path in sorted(msg_dir.glob("*.json")):
        for entry in json.loads(json_path.read_text())["type_hashes"]:
            assert store.hash_rihs01(entry["type_name"]) == entry["hash_string"], entry["type_name"]
            checked += 1
    assert checked > 50  # every project type and everything it references
    assert "poulbot_msgs/msg/TrackedChick" in store.registered_from_files


def test_unknown_type_is_a_clear_error():
    with pytest.raises(UnknownTypeError, match="not_a_package/msg/Nothing.msg"):
        BagTypestore().ensure("not_a_package/msg/Nothing")
    with pytest.raises(UnknownTypeError, match="pkg/msg/Name"):
        BagTypestore().ensure("Nothing")


def test_recording_qos_connects_to_every_publisher():
    assert matching_qos([qos(True, True), qos(True, True)]).reliability == QosReliability.RELIABLE
    assert matching_qos([qos(True, True), qos(True, True)]).durability == QosDurability.TRANSIENT_LOCAL
    mixed = matching_qos([qos(True, True), qos(False, False)])
    assert (mixed.reliability, mixed.durability) == (QosReliability.BEST_EFFORT, QosDurability.VOLATILE)
    half = matching_qos([qos(True, True), qos(True, False)])
    assert (half.reliability, half.durability) == (QosReliability.RELIABLE, QosDurability.VOLATILE)


def _write_messages(writer: SplitBagWriter, store: BagTypestore, count: int, period_ns: int, start_ns: int):
    record = writer.add_topic("/tracking/chicks", "poulbot_msgs/msg/TrackedChickArray", [qos(True, False)])
    event = writer.add_topic("/experiment/events", "poulbot_msgs/msg/ExperimentEvent", [qos(True, True)])
    cls = store.store.types["poulbot_msgs/msg/TrackedChickArray"]
    header = store.store.types["std_msgs/msg/Header"]
    stamp = store.store.types["builtin_interfaces/msg/Time"]
    for seq in range(count):
        message = cls(header=header(stamp=stamp(sec=0, nanosec=0), frame_id="arena"), frame_number=seq, chicks=[])
        writer.write(record, start_ns + seq * period_ns, bytes(store.store.serialize_cdr(message, cls.__msgtype__)))
        if seq % 10 == 0:
            event_msg = store.store.types["poulbot_msgs/msg/ExperimentEvent"](
                header=header(stamp=stamp(sec=0, nanosec=0), frame_id=""), type=0, source="test", session_id="",
                experiment="", trial=seq, robot_id="", description="", data=[])
            writer.write(event, start_ns + seq * period_ns,
                         bytes(store.store.serialize_cdr(event_msg, "poulbot_msgs/msg/ExperimentEvent")))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_split_by_duration_lists_every_file_and_loses_nothing(tmp_path, storage):
    store = BagTypestore()
    writer = SplitBagWriter(tmp_path / "trial", storage, max_duration_s=1.0, typestore=store)
    _write_messages(writer, store, count=50, period_ns=55_000_000, start_ns=1_700_000_000_000_000_000)
    writer.close()
    metadata = (tmp_path / "trial" / "metadata.yaml").read_text()
    files = sorted(p.name for p in (tmp_path / "trial").iterdir() if p.name != "metadata.yaml")
    extension = ".mcap" if storage == "mcap" else ".db3"
    assert files == [f"trial_{i}{extension}" for i in range(3)]  # 2.7 s of messages in 1 s files
    for name in files:
        assert name in metadata
    with AnyReader([tmp_path / "trial"]) as reader:
        frames = [reader.deserialize(data, c.msgtype).frame_number
                  for c, _t, data in reader.messages() if c.topic == "/tracking/chicks"]
        assert frames == list(range(50))
        assert reader.topics["/experiment/events"].msgcount == 5
        assert reader.message_count == 55
        assert reader.duration == 49 * 55_000_000 + 1


def _mcap_messages_on_disk(path: Path) -> list[int]:
    """Log times of the messages an independent reader (mcap's non-seeking reader) gets from a file that may
    have no footer, as after SIGKILL."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    times = []
    try:
        for record in StreamReader(io.BytesIO(path.read_bytes())).records:
            if isinstance(record, Message):
                times.append(record.log_time)
    except EndOfFile:
        pass
    return times


def test_mcap_chunks_reach_the_disk_within_the_flush_interval(tmp_path):
    store = BagTypestore()
    writer = SplitBagWriter(tmp_path / "bag", "mcap", flush_interval_s=0.5, typestore=store)
    file = tmp_path / "bag" / "bag_0.mcap"
    assert file.exists() and file.read_bytes().startswith(MCAP_MAGIC)  # in place from the start
    _write_messages(writer, store, count=20, period_ns=1_000_000, start_ns=10**18)
    assert _mcap_messages_on_disk(file) == []  # 20 small messages: one pending chunk, in memory
    opened = writer._file.chunk_opened
    writer.flush_due(opened + 0.4)
    assert _mcap_messages_on_disk(file) == []  # younger than the interval
    writer.flush_due(opened + 0.5)
    assert len(_mcap_messages_on_disk(file)) == 22  # the chunk is complete on disk: a kill now loses nothing
    _write_messages(writer, store, count=3, period_ns=1_000_000, start_ns=2 * 10**18)
    assert len(_mcap_messages_on_disk(file)) == 22  # only the new, pending chunk is at risk
    writer.close()
    assert len(_mcap_messages_on_disk(file)) == 22 + 4


def test_sqlite3_commits_within_the_flush_interval(tmp_path):
    store = BagTypestore()
    writer = SplitBagWriter(tmp_path / "bag", "sqlite3", flush_interval_s=0.5, typestore=store)
    _write_messages(writer, store, count=20, period_ns=1_000_000, start_ns=10**18)
    database = tmp_path / "bag" / "bag_0" / "bag_0.db3"  # moved next to metadata.yaml when closed

    def committed() -> int:
        copy = tmp_path / "copy.db3"
        shutil.copy(database, copy)  # what a reader finds after a kill (the journal left behind)
        with sqlite3.connect(copy) as connection:
            return connection.execute("SELECT COUNT(*) FROM messages").fetchone()[0]

    assert committed() == 0
    writer.flush_due(writer._file.last_commit + 0.5)
    assert committed() == 22
    writer.close()
    assert (tmp_path / "bag" / "bag_0.db3").exists() and not database.exists()


def test_bag_errors_say_what_to_do(tmp_path):
    with pytest.raises(BagError, match="unknown storage 'rosbag1'"):
        SplitBagWriter(tmp_path / "a", "rosbag1")
    (tmp_path / "exists").mkdir()
    with pytest.raises(BagError, match="exists already"):
        SplitBagWriter(tmp_path / "exists")
    with pytest.raises(BagError, match="no bag at"):
        check_bag_dir(tmp_path / "missing")
    with pytest.raises(BagError, match="no metadata.yaml"):
        check_bag_dir(tmp_path / "exists")
    with pytest.raises(BagError, match=r"/nope.*it has: /a, /b"):
        select_topics(["/b", "/a"], ["nope"])
    assert select_topics(["/a", "/b"], ["b"]) == ["/b"]
    with pytest.raises(ValueError, match="either -a"):
        TopicSelection.from_arguments(["/a"], True, None)
    with pytest.raises(ValueError, match="nothing to record"):
        TopicSelection.from_arguments([], False, None)
    with pytest.raises(ValueError, match="not a valid regular expression"):
        TopicSelection.from_arguments([], True, "(")


def test_selection_and_status_line(tmp_path):
    selection = TopicSelection.from_arguments([], True, "^/rosout$")
    assert selection.wants("/camera/image_raw") and not selection.wants("/rosout")
    named = TopicSelection.from_arguments(["camera/image_raw", "/never"], False, None)
    assert named.wants("/camera/image_raw") and not named.wants("/tracking/chicks")
    assert named.never_seen({"/camera/image_raw"}) == ["/never"]
    store = BagTypestore()
    writer = SplitBagWriter(tmp_path / "bag", typestore=store)
    _write_messages(writer, store, count=11, period_ns=1_000_000, start_ns=10**18)
    line = status_line(2.0, list(writer.topics.values()))
    assert "\n" not in line
    assert "/tracking/chicks 11 msgs" in line and "/experiment/events 2 msgs" in line
    writer.close()


def test_playback_clock_scales_bag_time():
    clock = PlaybackClock(bag_start_ns=5_000_000_000, wall_start_s=100.0, rate=2.0)
    assert clock.due(7_000_000_000) == pytest.approx(101.0)
    assert clock.bag_time_ns(101.0) == 7_000_000_000
    with pytest.raises(BagError, match="--rate"):
        PlaybackClock(0, 0.0, rate=0.0)


def test_info_reports_what_independent_readers_count(tmp_path):
    store = BagTypestore()
    writer = SplitBagWriter(tmp_path / "trial", "mcap", max_duration_s=0.01, typestore=store)
    _write_messages(writer, store, count=30, period_ns=1_000_000, start_ns=1_797_000_000_000_000_000)
    writer.close()
    text = bag_info_text(tmp_path / "trial")
    lines = text.splitlines()
    assert lines[0].startswith("Files:             trial_0.mcap")
    assert lines[1].strip() == "trial_1.mcap"
    assert "Storage id:        mcap" in text
    assert "Duration:          0.029s" in text
    assert "Messages:          33" in text
    assert ("Topic: /tracking/chicks | Type: poulbot_msgs/msg/TrackedChickArray | Count: 30 | "
            "Serialization Format: cdr") in text
    assert "Topic: /experiment/events | Type: poulbot_msgs/msg/ExperimentEvent | Count: 3 |" in text
    with AnyReader([tmp_path / "trial"]) as reader:
        assert reader.message_count == 33


def _crash_image(source: Path, target: Path) -> Path:
    """The bag's folder as a SIGKILL at this instant leaves it: what the kernel has (the files), nothing the
    writer still holds in memory."""
    shutil.copytree(source, target)
    return target


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_reindex_recovers_a_killed_bag_up_to_its_last_flush(tmp_path, storage):
    from poulbot.bag.reindex import reindex

    store = BagTypestore()
    writer = SplitBagWriter(tmp_path / "trial", storage, max_duration_s=1.0, flush_interval_s=0.5, typestore=store)
    _write_messages(writer, store, count=30, period_ns=50_000_000, start_ns=10**18)  # 1.45 s: file 0 closed
    writer.flush_due(10**9)  # a flush: every message so far is on disk...
    _write_messages(writer, store, count=5, period_ns=1_000_000, start_ns=10**18 + 1_600_000_000)  # ...not these
    killed = _crash_image(tmp_path / "trial", tmp_path / "killed")
    writer.close()
    with AnyReader([killed]) as reader:
        assert reader.message_count == 22  # metadata.yaml lists the closed file only
    extension = ".mcap" if storage == "mcap" else ".db3"
    assert reindex(killed, store) == [f"trial_1{extension}: recovered 11 messages"]
    with AnyReader([killed]) as reader:
        frames = [reader.deserialize(data, c.msgtype).frame_number
                  for c, _t, data in reader.messages() if c.topic == "/tracking/chicks"]
        assert frames == list(range(30))  # the flushed 30 of 35, in order, over the two files
        assert reader.message_count == 33
    assert reindex(killed, store) == [f"nothing to do: metadata.yaml lists every file of {killed}, and each is there"]
    assert "Messages:          33" in bag_info_text(killed)


def test_a_message_that_fills_a_chunk_is_on_disk_at_once(tmp_path):
    """Full camera frames (2.4 MB, over rosbags' 1 MiB chunk size) each close their chunk, flushed there and then."""
    store = BagTypestore()
    writer = SplitBagWriter(tmp_path / "bag", "mcap", flush_interval_s=60.0, typestore=store)
    record = writer.add_topic("/camera/image_raw", "sensor_msgs/msg/Image", [qos(False, False)])
    types = store.store.types
    image = types["sensor_msgs/msg/Image"](
        header=types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=1, nanosec=2),
                                            frame_id="7"),
        height=778, width=1032, encoding="bgr8", is_bigendian=0, step=3096,
        data=np.full(1032 * 778 * 3, 9, dtype="uint8"))
    writer.write(record, 10**18, bytes(store.store.serialize_cdr(image, "sensor_msgs/msg/Image")))
    assert _mcap_messages_on_disk(tmp_path / "bag" / "bag_0.mcap") == [10**18]
    writer.close()
