"""`poulbot bag reindex DIR`: makes a bag whose recorder was killed whole again, as `ros2 bag reindex` does, and
rebuilds metadata.yaml when it is damaged or lists a file that is missing, empty, cut short or not a bag file
(each such file is named in the report; one that is not a bag file is moved aside, never overwritten).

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
import struct
from dataclasses import dataclass, field
from pathlib import Path

from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos
from ruamel.yaml import YAML

from poulbot.bag.typestore import BagTypestore, UnknownTypeError
from poulbot.bag.writer import BagError, merge_file_metadata, with_chunk_crcs, write_metadata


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
        with_chunk_crcs(self.writer)
        self.store = store
        self.connections: dict[object, Connection] = {}  # the caller's key of a source connection -> its copy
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
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel) and record.id not in copy.connections:  # again in the summary
                    schema = schemas[record.schema_id]
                    copy.add(record.id, record.topic, schema.name, schema.data.decode(), record.message_encoding,
                             record.metadata.get("offered_qos_profiles", ""))
                elif isinstance(record, Message):
                    copy.write(record.channel_id, record.log_time, record.data)
        except (McapError, EOFError, ValueError, KeyError, UnicodeDecodeError, struct.error, BagError):
            pass  # the record cut short by the kill (or damaged), and nothing after it
    info = copy.finish()
    os.replace(copy.final, path)  # the indexed copy takes the truncated file's place and name
    info["relative_file_paths"] = [path.name]
    for entry in info["files"]:
        entry["path"] = path.name
    return info, copy.messages


def _recover_sqlite3(database: Path, store: BagTypestore, final: Path) -> tuple[dict, int]:
    """Copy the committed messages of `database` (a killed recording's DIR_N/DIR_N.db3, or a closed file
    metadata.yaml does not list) into an indexed file at `final`; a damaged database gives what it can."""
    # Opening read-write lets SQLite roll the hot journal (the transaction cut short) back.
    connection = sqlite3.connect(database)
    try:
        topics = connection.execute("SELECT id, name, type, serialization_format, offered_qos_profiles "
                                    "FROM topics").fetchall()
        try:
            definitions = dict(connection.execute("SELECT topic_type, encoded_message_definition "
                                                  "FROM message_definitions").fetchall())
        except sqlite3.DatabaseError:
            definitions = {}
        staged = final.parent / f".reindex_{final.stem}.db3"
        copy = _Copy(staged, StoragePlugin.SQLITE3, store)
        for topic_id, name, msgtype, serialization, qos_text in topics:
            copy.add(topic_id, name, msgtype, definitions.get(msgtype) or store.msgdef(msgtype), serialization,
                     qos_text)
        try:
            for topic_id, timestamp, data in connection.execute(
                    "SELECT topic_id, timestamp, data FROM messages ORDER BY id"):
                if topic_id in copy.connections:
                    copy.write(topic_id, timestamp, data)
        except sqlite3.DatabaseError:
            pass  # a damaged page: the messages before it are kept
    finally:
        connection.close()
    info = copy.finish()
    if database.parent != final.parent:
        shutil.rmtree(database.parent)  # the killed recording's staging folder
    os.replace(staged, final)
    info["relative_file_paths"] = [final.name]
    for entry in info["files"]:
        entry["path"] = final.name
    return info, copy.messages


def _problem(file: Path) -> str | None:
    """Why a file metadata.yaml lists cannot be read as it is (None: it can)."""
    from poulbot.bag.integrity import MCAP_MAGIC, SQLITE_MAGIC

    size = file.stat().st_size
    with file.open("rb") as stream:
        head = stream.read(len(SQLITE_MAGIC))
        stream.seek(max(0, size - len(MCAP_MAGIC)))
        tail = stream.read(len(MCAP_MAGIC))
    if size == 0:
        return "empty"
    if file.suffix == ".mcap":
        if not head.startswith(MCAP_MAGIC):
            return "not an MCAP file"
        return None if tail == MCAP_MAGIC else "cut short"
    from poulbot.bag.integrity import sqlite_cut_short

    if head != SQLITE_MAGIC:
        return "not an SQLite database"
    return "cut short" if sqlite_cut_short(file) else None


def _aside(file: Path, why: str) -> Path:
    return file.with_name(f"{file.name}.{why.split()[0]}")


def reindex(path: Path | str, typestore: BagTypestore | None = None) -> list[str]:
    """Recover the files metadata.yaml does not list, and rebuild it when it is damaged or lists a file that is
    missing or broken; returns one line per recovered, missing or set-aside file."""
    path = Path(path)
    if not path.is_dir():
        raise BagError(f"no bag folder at {path}: give the folder that `poulbot bag record -o` wrote")
    job = _Reindex(path, typestore or BagTypestore())
    job.read_old_metadata()
    if job.check_listed_files():
        job.old, job.listed = None, set()  # metadata.yaml is rebuilt from the files that remain
    job.recover_mcap_files()
    job.recover_sqlite3_files()
    job.remove_empty_staging_folders()
    return job.finish()


@dataclass
class _Reindex:
    """One reindex of the bag folder `path`: what the old metadata.yaml said, the report so far, the files to
    set aside (moved only once a new metadata.yaml is written) and the metadata of each recovered file."""

    path: Path
    store: BagTypestore
    report: list[str] = field(default_factory=list)
    set_aside: list[tuple[Path, Path]] = field(default_factory=list)
    old: dict | None = None
    listed: set[str] = field(default_factory=set)
    recovered: list[dict] = field(default_factory=list)

    def read_old_metadata(self) -> None:
        """The old metadata.yaml, if there is one; a damaged one is set aside and rebuilt."""
        from poulbot.bag.reading import read_metadata

        metadata_path = self.path / "metadata.yaml"
        if metadata_path.exists():
            try:
                self.old = read_metadata(self.path)
            except BagError as error:
                aside = _aside(metadata_path, "damaged")
                self.set_aside.append((metadata_path, aside))
                self.report.append(f"metadata.yaml: damaged ({str(error).split(': ', 1)[-1].split(': the file')[0]}"
                                   f"): rebuilt from the bag's files; the old one is {aside.name}")
        self.listed = set(self.old["relative_file_paths"]) if self.old else set()

    def check_listed_files(self) -> bool:
        """Whether a file the old metadata lists is missing, broken, of another storage or cut short (then the
        metadata is rebuilt from the files that remain)."""
        broken = False
        old = self.old or {}  # files are listed only when there is an old metadata.yaml
        for name in sorted(self.listed):
            file = self.path / Path(name).name
            entry = next((f for f in old.get("files") or []
                          if isinstance(f, dict) and f.get("path") == name), {})
            held = f" (it held {entry['message_count']} messages)" if isinstance(entry.get("message_count"), int) \
                else ""
            if not file.is_file():
                self.report.append(f"{file.name}: listed in metadata.yaml but missing{held}: left out; restore it "
                                   f"from a copy and reindex again to get it back")
                broken = True
                continue
            why = _problem(file)
            if why in ("empty", "not an MCAP file", "not an SQLite database"):
                self.set_aside.append((file, _aside(file, why)))
                self.report.append(f"{file.name}: {why}{held}: left out, set aside as {_aside(file, why).name}")
                broken = True
            elif file.suffix != {"mcap": ".mcap", "sqlite3": ".db3"}[old["storage_identifier"]]:
                self.report.append(f"{file.name}: metadata.yaml says storage {old['storage_identifier']}: "
                                   f"rebuilt")
                broken = True
            elif why == "cut short":
                broken = True  # recovered below, as the file of a killed recording
        return broken

    def _unreadable(self, file: Path) -> bool:
        """A file that is no bag file at all (not merely cut short) is set aside once and left out."""
        why = _problem(file)
        if not why or why == "cut short":
            return False
        if (file, _aside(file, why)) not in self.set_aside:
            self.set_aside.append((file, _aside(file, why)))
            self.report.append(f"{file.name}: {why}: left out, set aside as {_aside(file, why).name}")
        return True

    def recover_mcap_files(self) -> None:
        for file in sorted(self.path.glob("*.mcap"), key=lambda p: _file_index(p.name)):
            if file.name in self.listed or self._unreadable(file):
                continue
            info, count = _recover_mcap(file, self.store)
            self.recovered.append(info)
            self.report.append(f"{file.name}: recovered {count} messages")

    def recover_sqlite3_files(self) -> None:
        """Closed databases metadata.yaml does not list, and a killed recording's DIR_N/DIR_N.db3."""
        databases = [(d / f"{d.name}.db3", self.path / f"{d.name}.db3") for d in self.path.iterdir()
                     if d.is_dir() and (d / f"{d.name}.db3").exists()]
        databases += [(f, f) for f in self.path.glob("*.db3")]
        for database, final in sorted(databases, key=lambda pair: _file_index(pair[1].name)):
            if final.name in self.listed or self._unreadable(database):
                continue
            try:
                info, count = _recover_sqlite3(database, self.store, final)
            except sqlite3.DatabaseError as error:
                self.set_aside.append((database, _aside(database, "damaged")))
                self.report.append(f"{database.name}: SQLite cannot read it ({error}): left out, set aside as "
                                   f"{_aside(database, 'damaged').name}")
                continue
            self.recovered.append(info)
            self.report.append(f"{final.name}: recovered {count} messages")

    def remove_empty_staging_folders(self) -> None:
        staging = re.compile(re.escape(self.path.name) + r"_\d+")
        for folder in self.path.iterdir():  # a killed MCAP recording's staging folder, empty
            if folder.is_dir() and staging.fullmatch(folder.name) and not any(folder.iterdir()):
                folder.rmdir()

    def finish(self) -> list[str]:
        """Set the broken files aside and write the new metadata.yaml, or say why there is nothing to do."""
        path, report, old = self.path, self.report, self.old
        if not self.recovered:
            if old is None and not report:
                raise BagError(f"{path} holds no bag file (*.mcap, or DIR_N/DIR_N.db3 of a killed SQLITE3 recording)")
            if old is None:
                raise BagError("; ".join([line.split(": left out")[0] for line in report] +
                                         [f"{path} holds no readable bag file (*.mcap, *.db3, or DIR_N/DIR_N.db3 of "
                                          f"a killed SQLITE3 recording): nothing was changed; restore the bag from a "
                                          f"copy"]))
            return report + [f"nothing to do: metadata.yaml lists every file of {path}, and each is there"]
        files = ([old] if old else []) + self.recovered
        for file, aside in self.set_aside:
            os.replace(file, aside)
        write_metadata(path, merge_file_metadata(files))
        return report
