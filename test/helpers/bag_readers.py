"""Independent readers of the bags `poulbot bag record` writes (none of poulbot.bag's code): mcap's stream
reader with mcap_ros2's decoder for MCAP (it also reads a file cut short by SIGKILL, up to its last complete
record), Python's sqlite3 for SQLITE3, and the sequence number bag_graph_peer.py puts in each message."""
from __future__ import annotations

import io
import sqlite3
from pathlib import Path

from poulbot.tooling.stamps import stamp_to_ns


def mcap_messages(path: Path) -> tuple[list[tuple[str, int, object]], bool]:
    """(topic, log_time, decoded message) of every message in the file's complete records, and whether the
    file was complete (it ended with the MCAP footer)."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Footer, Message, Schema
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    schemas, channels, decoders, messages = {}, {}, {}, []
    complete = False
    try:
        for record in StreamReader(io.BytesIO(path.read_bytes())).records:
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
                decoders[record.id] = factory.decoder_for(record.message_encoding, schemas[record.schema_id])
            elif isinstance(record, Message):
                channel = channels[record.channel_id]
                messages.append((channel.topic, record.log_time, decoders[record.channel_id](record.data)))
            elif isinstance(record, Footer):
                complete = True
    except EndOfFile:
        pass
    return messages, complete


def sqlite_rows(path: Path) -> list[tuple[str, str, int, bytes]]:
    """(topic, type, timestamp, data) of every committed message, with no rosbags code."""
    # Read-write: after a kill, SQLite rolls the hot journal (the uncommitted transaction) back on opening.
    with sqlite3.connect(path) as connection:
        return connection.execute("SELECT topics.name, topics.type, messages.timestamp, messages.data FROM messages "
                                  "JOIN topics ON messages.topic_id = topics.id ORDER BY messages.id").fetchall()


def sequence_number(topic: str, message) -> int:
    """bag_graph_peer.py's sequence number of a message (rclpy, rosbags or mcap_ros2 object)."""
    if topic == "/camera/image_raw":
        return int(message.header.frame_id)
    if topic == "/tracking/chicks":
        return int(message.frame_number)
    if topic == "/tracking/group":
        return int(message.count)
    if topic == "/experiment/events":
        return int(message.trial)
    raise KeyError(topic)


def stamp_ns(message) -> int:
    return stamp_to_ns(message.header.stamp)
