"""`poulbot bag reindex DIR`: makes a bag whose recorder was killed whole again, as `ros2 bag reindex` does.

The file being written when the recorder died has no index (MCAP: no summary and footer; SQLITE3: still in its
DIR/DIR_N/ folder, its last transaction in the journal) and metadata.yaml does not list it. Its complete records
are copied into a new, indexed file in its place (MCAP: the chunks before the one cut short; SQLITE3: every
committed message, SQLite rolling back the rest), and metadata.yaml is rewritten to list every file.
"""
from __future__ import annotations

import os
import re
import shutil
import sqlite3
from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos
from ruamel.yaml import YAML

from poulbot.bag.typestore import BagTypestore, UnknownTypeError
from poulbot.bag.writer import BagError, merge_file_metadata, write_metadata


def _file_index(name: str) -> tuple[int, str]:
    match = re.search(r"_(\d+)\.(mcap|db3)$", name)
    return (int(match.group(1)) if match else -1, name)


class _Copy:
    """A rosbags Writer for one recovered file, staged next to the bag, then moved to `final`."""

    def __init__(self, final: Path, plugin: StoragePlugin, store: BagTypestore):
        self.final = final
        self.stage = final.parent / f".reindex_{final.stem}"
        if self.stage.exists():
            shutil.rmtree(self.stage)  # left by an interrupted reindex
        self.writer = Writer(self.stage, version=9, storage_plugin=plugin)
        self.writer.open()
        self.store = store
        self.connections = {}
        self.messages = 0

    def add(self, key, topic: str, msgtype: str, msgdef: str, serialization: str, qos_text: str) -> None:
        try:
            rihs01 = self.store.hash_rihs01(msgtype)
        except UnknownTypeError as error:
            raise BagError(f"cannot reindex {topic}: {error}") from None
        self.connections[key] = self.writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=rihs01, serialization_format=serialization,
            offered_qos_profiles=parse_qos(qos_text) if qos_text else [])

    def write(self, key, timestamp: int, data: bytes) -> None:
        self.writer.write(self.connections[key], timestamp, data)
        self.messages += 1

    def finish(self) -> dict:
        self.writer.close()
        info = YAML(typ="safe").load((self.stage / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        staged = self.stage / f"{self.stage.name}{self.final.suffix}"
        os.replace(staged, self.final)
        shutil.rmtree(self.stage)
        info["relative_file_paths"] = [self.final.name]
        for entry in info["files"]:
            entry["path"] = self.final.name
        return info


def _recover_mcap(path: Path, store: BagTypestore) -> tuple[dict, int]:
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    copy = _Copy(path.parent / f"{path.stem}.recovered.mcap", StoragePlugin.MCAP, store)
    schemas = {}
    with path.open("rb") as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    schema = schemas[record.schema_id]
                    copy.add(record.id, record.topic, schema.name, schema.data.decode(), record.message_encoding,
                             record.metadata.get("offered_qos_profiles", ""))
                elif isinstance(record, Message):
                    copy.write(record.channel_id, record.log_time, record.data)
        except (McapError, EOFError, ValueError):
            pass  # the record cut short by the kill, and nothing after it
    info = copy.finish()
    os.replace(copy.final, path)  # the indexed copy takes the truncated file's place and name
    info["relative_file_paths"] = [path.name]
    for entry in info["files"]:
        entry["path"] = path.name
    return info, copy.messages


def _recover_sqlite3(stage: Path, store: BagTypestore) -> tuple[dict, int]:
    database = stage / f"{stage.name}.db3"
    # Opening read-write lets SQLite roll the hot journal (the transaction cut short) back.
    with sqlite3.connect(database) as connection:
        topics = connection.execute("SELECT id, name, type, serialization_format, offered_qos_profiles "
                                    "FROM topics").fetchall()
        definitions = dict(connection.execute("SELECT topic_type, encoded_message_definition "
                                              "FROM message_definitions").fetchall())
        copy = _Copy(stage.parent / f"{stage.name}.db3", StoragePlugin.SQLITE3, store)
        for topic_id, name, msgtype, serialization, qos_text in topics:
            copy.add(topic_id, name, msgtype, definitions.get(msgtype) or store.msgdef(msgtype), serialization,
                     qos_text)
        for topic_id, timestamp, data in connection.execute(
                "SELECT topic_id, timestamp, data FROM messages ORDER BY id"):
            copy.write(topic_id, timestamp, data)
    info = copy.finish()
    shutil.rmtree(stage)
    return info, copy.messages


def reindex(path: Path | str, typestore: BagTypestore | None = None) -> list[str]:
    """Recover the files metadata.yaml does not list; returns one line per recovered file."""
    path = Path(path)
    if not path.is_dir():
        raise BagError(f"no bag folder at {path}: give the folder that `poulbot bag record -o` wrote")
    store = typestore or BagTypestore()
    metadata_path = path / "metadata.yaml"
    old = YAML(typ="safe").load(metadata_path.read_text())["rosbag2_bagfile_information"] \
        if metadata_path.exists() else None
    listed = set(old["relative_file_paths"]) if old else set()
    recovered, report = [], []
    for file in sorted(path.glob("*.mcap"), key=lambda p: _file_index(p.name)):
        if file.name not in listed:
            info, count = _recover_mcap(file, store)
            recovered.append(info)
            report.append(f"{file.name}: recovered {count} messages")
    for stage in sorted((d for d in path.iterdir() if d.is_dir() and (d / f"{d.name}.db3").exists()),
                        key=lambda d: _file_index(f"{d.name}.db3")):
        if f"{stage.name}.db3" not in listed:
            info, count = _recover_sqlite3(stage, store)
            recovered.append(info)
            report.append(f"{stage.name}.db3: recovered {count} messages")
    staging = re.compile(re.escape(path.name) + r"_\d+")
    for folder in path.iterdir():  # a killed MCAP recording's staging folder, empty
        if folder.is_dir() and staging.fullmatch(folder.name) and not any(folder.iterdir()):
            folder.rmdir()
    if not recovered:
        if old is None:
            raise BagError(f"{path} holds no bag file (*.mcap, or DIR_N/DIR_N.db3 of a killed SQLITE3 recording)")
        return [f"nothing to do: metadata.yaml lists every file of {path}"]
    files = ([old] if old else []) + recovered
    write_metadata(path, merge_file_metadata(files))
    return report
