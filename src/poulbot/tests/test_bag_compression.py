"""Bags written as rosbag2 (Jazzy) writes them, without ROS: --compression-mode file|message with zstd, splits
by size, `ros_distro: jazzy`, MCAP channels with `topic_type_hash`; each read back by rosbags, by the mcap +
mcap-ros2-support readers, and by `bag info` (which checks every message) as one bag."""
from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from ruamel.yaml import YAML

from poulbot.bag.info import bag_info_text
from poulbot.bag.reading import open_bag
from poulbot.bag.storage import decompress_message
from poulbot.bag.typestore import BagTypestore
from poulbot.bag.writer import BagError, Compression, SplitBagWriter

IMAGE = "sensor_msgs/msg/Image"
WIDTH, HEIGHT = 160, 120
START_NS = 1_700_000_000_000_000_000
PERIOD_NS = 100_000_000


def qos() -> Qos:
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE, zero, zero,
               QosLiveliness.AUTOMATIC, zero, False)


def frame(index: int) -> np.ndarray:
    """A camera-like frame: a smooth floor with a moving bright blob (compresses like real footage, not noise)."""
    ys, xs = np.mgrid[0:HEIGHT, 0:WIDTH]
    floor = (90 + 20 * np.sin(xs / 17.0) + 10 * np.cos(ys / 11.0)).astype(np.uint8)
    blob = ((xs - (20 + 3 * index)) ** 2 + (ys - 60) ** 2) < 64
    floor[blob] = 230
    return np.repeat(floor[:, :, None], 3, axis=2)


def write_images(path: Path, storage: str, count: int = 30, **options) -> tuple[SplitBagWriter, list[bytes]]:
    store = BagTypestore()
    writer = SplitBagWriter(path, storage, typestore=store, **options)
    record = writer.add_topic("/camera/image_raw", IMAGE, [qos()])
    types = store.store.types
    sent = []
    for index in range(count):
        stamp_ns = START_NS + index * PERIOD_NS
        message = types[IMAGE](header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
            frame_id="camera"), height=HEIGHT, width=WIDTH, encoding="bgr8", is_bigendian=0, step=WIDTH * 3,
            data=frame(index).reshape(-1))
        data = bytes(store.store.serialize_cdr(message, IMAGE))
        writer.write(record, stamp_ns, data)
        sent.append(data)
    writer.close()
    return writer, sent


def metadata(bag: Path) -> dict:
    return YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def rosbags_messages(bag: Path) -> list[tuple[int, bytes]]:
    with AnyReader([bag]) as reader:
        return [(timestamp, bytes(data)) for _c, timestamp, data in reader.messages()]


def mcap_channels_and_payloads(file: Path) -> tuple[list, list[tuple[int, bytes, object]]]:
    """The mcap package's view of one MCAP file: its channels and (log time, payload, decoded message)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with file.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        channels = list(summary.channels.values()) if summary else []
        schemas = summary.schemas if summary else {}
        decoders: dict[int, object] = {}
        out = []
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            payload = message.data
            if channel.id not in decoders:
                decoders[channel.id] = DecoderFactory().decoder_for(channel.message_encoding, schemas[schema.id])
            out.append((message.log_time, payload, decoders[channel.id]))
    return channels, out


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_message_compression_is_read_back_by_rosbags_mcap_and_bag_info(tmp_path, storage):
    bag = tmp_path / "bag"
    _writer, sent = write_images(bag, storage, compression=Compression("message"))
    info = metadata(bag)
    assert (info["compression_mode"], info["compression_format"], info["ros_distro"]) == ("MESSAGE", "zstd", "jazzy")
    assert rosbags_messages(bag) == [(START_NS + i * PERIOD_NS, data) for i, data in enumerate(sent)]
    name = info["relative_file_paths"][0]
    if storage == "mcap":
        _channels, payloads = mcap_channels_and_payloads(bag / name)
        stored = [payload for _t, payload, _d in payloads]
        # rosbag2's message mode: each message a zstd frame; decompressed, mcap-ros2-support decodes it.
        assert [decompress_message(p) for p in stored] == sent and sum(map(len, stored)) < sum(map(len, sent)) / 2
        decoded = payloads[3][2](decompress_message(payloads[3][1]))
        assert (decoded.width, decoded.height, bytes(decoded.data)) == (WIDTH, HEIGHT, frame(3).tobytes())
    else:
        with sqlite3.connect(bag / name) as connection:
            rows = [bytes(d) for (d,) in connection.execute("SELECT data FROM messages ORDER BY timestamp")]
        assert [decompress_message(r) for r in rows] == sent
    text = bag_info_text(bag)
    assert "Compression:       zstd (MESSAGE)" in text and f"ok: {len(sent)} messages" in text


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_file_compression_is_read_back_by_rosbags_mcap_and_bag_info(tmp_path, storage):
    from backports import zstd

    bag = tmp_path / "bag"
    _writer, sent = write_images(bag, storage, compression=Compression("file"), max_duration_s=1.0)
    info = metadata(bag)
    extension = ".mcap" if storage == "mcap" else ".db3"
    assert info["compression_mode"] == "FILE" and len(info["relative_file_paths"]) == 3
    assert info["relative_file_paths"] == [f"bag_{i}{extension}.zstd" for i in range(3)]
    assert sorted(p.name for p in bag.iterdir()) == sorted(info["relative_file_paths"] + ["metadata.yaml"])
    assert rosbags_messages(bag) == [(START_NS + i * PERIOD_NS, data) for i, data in enumerate(sent)]
    if storage == "mcap":
        inner = tmp_path / "bag_0.mcap"
        inner.write_bytes(zstd.decompress((bag / info["relative_file_paths"][0]).read_bytes()))
        channels, payloads = mcap_channels_and_payloads(inner)
        assert [p for _t, p, _d in payloads] == sent[:10]
        assert channels[0].metadata["topic_type_hash"] == info["topics_with_message_count"][0]["topic_metadata"][
            "type_description_hash"]
    text = bag_info_text(bag)
    assert "Compression:       zstd (FILE)" in text and f"Messages:          {len(sent)}" in text
    assert f"ok: {len(sent)} messages" in text


def test_a_damaged_compressed_file_is_named(tmp_path):
    bag = tmp_path / "bag"
    write_images(bag, "mcap", compression=Compression("file"))
    file = bag / "bag_0.mcap.zstd"
    data = bytearray(file.read_bytes())
    data[len(data) // 2] ^= 0xFF
    file.write_bytes(bytes(data))
    with pytest.raises(BagError, match="bag_0.mcap.zstd"):
        bag_info_text(bag)


def test_mcap_channels_carry_the_topic_type_hash_and_metadata_says_jazzy(tmp_path):
    bag = tmp_path / "bag"
    write_images(bag, "mcap", count=3)
    info = metadata(bag)
    assert info["ros_distro"] == "jazzy" and info["compression_mode"] == ""
    channels, _payloads = mcap_channels_and_payloads(bag / "bag_0.mcap")
    expected = BagTypestore().hash_rihs01(IMAGE)
    assert [c.metadata.get("topic_type_hash") for c in channels] == [expected] and expected.startswith("RIHS01_")
    assert "offered_qos_profiles" in channels[0].metadata
    with AnyReader([bag]) as reader:  # rosbags still reads the QoS next to the hash
        assert reader.connections[0].ext.offered_qos_profiles[0].reliability == QosReliability.RELIABLE


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_split_by_size_gives_consecutive_files_read_as_one_bag(tmp_path, storage):
    bag = tmp_path / "bag"
    one_message = WIDTH * HEIGHT * 3
    writer, sent = write_images(bag, storage, max_size_bytes=4 * one_message + 1000)
    files = metadata(bag)["relative_file_paths"]
    assert len(files) == 8 and [f.split("_")[1].split(".")[0] for f in files] == [str(i) for i in range(8)]
    assert [p.name for p in writer.file_paths] == files
    with open_bag(bag) as reader:
        assert [bytes(d) for _c, _t, d in reader.messages()] == sent
    text = bag_info_text(bag)
    assert text.startswith("Files:             " + files[0]) and f"Count: {len(sent)} |" in text
    with pytest.raises(BagError, match="max-bag-size"):
        SplitBagWriter(tmp_path / "other", storage, max_size_bytes=-1)
    with pytest.raises(BagError, match="compression-mode 'chunk'"):
        Compression("chunk")
