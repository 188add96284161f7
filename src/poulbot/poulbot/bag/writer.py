"""A rosbag2 bag (version 9) written with rosbags, split into files by duration or size, optionally compressed as
rosbag2 compresses (bag.storage), and safe against a crash.

Layout, as rosbag2's: DIR/metadata.yaml listing DIR/DIR_0.mcap, DIR/DIR_1.mcap, ... Each file is written by one
rosbags Writer; metadata.yaml merges theirs and is rewritten whenever a file is closed, so a bag killed during
its third file still lists the first two.

Crash safety (SIGKILL, power loss of the process): rosbags keeps an MCAP chunk in memory until it reaches 1 MiB,
and its file object buffers. Here a chunk is also closed once it is `flush_interval_s` old, and the file is
flushed to the kernel after every closed chunk, so everything older than the pending chunk (at most
`flush_interval_s` of data) is in complete chunks on disk. MCAP files are renamed to their final place as soon
as they are opened (the open file descriptor follows), so a killed bag has its files where readers look. SQLITE3
files are committed every `flush_interval_s` and stay in DIR/DIR_N/ until closed (SQLite's journal is found by
file name; moving an open database would orphan it).
"""
from __future__ import annotations

import errno
import os
import shutil
import sqlite3
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from ruamel.yaml import YAML

from poulbot.bag.storage import COMPRESSION_FORMATS, COMPRESSION_MODES, compress_file, open_writer, rosbag2_information
from poulbot.bag.typestore import BagTypestore

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
EXTENSIONS = {"mcap": ".mcap", "sqlite3": ".db3"}
DEFAULT_FLUSH_INTERVAL_S = 1.0


CHUNK_CRC_OFFSET = 1 + 8 + 8 + 8 + 8  # in a chunk record: opcode, record length, start and end times, size


class BagError(Exception):
    """A bag that cannot be written or read as asked; the message says why and what to do."""


class DiskFullError(BagError):
    """The disk (or the file size limit) has no room for the next message: the recording cannot go on."""


def with_chunk_crcs(writer: Writer) -> Writer:
    """Make an open rosbags MCAP Writer store each chunk's CRC32 (rosbags 0.11.9 writes 0, "no CRC"), so that
    readers (rosbags' own, poulbot.bag.integrity) detect bytes changed after writing. The record is written by
    rosbags, then its CRC field is filled in; `close_chunk` is looked up on the instance by rosbags' write() and
    close(), so every chunk gets one."""
    if not isinstance(writer.storage, McapWriter):
        return writer  # SQLITE3: no chunks
    storage: McapWriter = writer.storage
    close_chunk = storage.close_chunk

    def close_chunk_with_crc() -> None:
        crc = zlib.crc32(storage.chunk.bio.getbuffer())
        start = storage.bio.tell()
        close_chunk()
        end = storage.bio.tell()
        storage.bio.seek(start + CHUNK_CRC_OFFSET)
        storage.bio.write(crc.to_bytes(4, "little"))
        storage.bio.seek(end)

    storage.close_chunk = close_chunk_with_crc  # type: ignore[method-assign]  # rosbags' method, wrapped
    return writer


def _mcap_storage(writer: Writer) -> McapWriter:
    """The open MCAP storage writer of `writer`: the flush policy uses its internals (the pending chunk, the
    file object, the chunk list), which rosbags' StorageWriter protocol does not declare."""
    if not isinstance(writer.storage, McapWriter):
        raise BagError(f"the bag's storage writer is {type(writer.storage).__name__}, not an open MCAP writer")
    return writer.storage


def _sqlite_storage(writer: Writer) -> Sqlite3Writer:
    """The open SQLITE3 storage writer of `writer` (its connection, committed by the flush policy)."""
    if not isinstance(writer.storage, Sqlite3Writer):
        raise BagError(f"the bag's storage writer is {type(writer.storage).__name__}, not an open SQLITE3 writer")
    return writer.storage


@dataclass
class TopicRecord:
    topic: str
    msgtype: str
    offered_qos: list[Qos]
    type_hash: str
    messages: int = 0
    bytes: int = 0
    connection: Connection | None = None  # the current file's


@dataclass
class _OpenFile:
    writer: Writer
    stage_dir: Path
    final_path: Path
    start_ns: int | None = None
    bytes: int = 0  # message bytes written (before compression), for --max-bag-size
    chunk_count: int = 0
    chunk_opened: float | None = None  # monotonic time the pending chunk got its first message
    last_commit: float = field(default_factory=time.monotonic)


@dataclass(frozen=True)
class Compression:
    """rosbag2's --compression-mode none|file|message with --compression-format zstd."""

    mode: str = "none"
    format: str = "zstd"

    def __post_init__(self) -> None:
        if self.mode not in COMPRESSION_MODES:
            raise BagError(f"--compression-mode {self.mode!r}: choose one of {', '.join(COMPRESSION_MODES)}")
        if self.format not in COMPRESSION_FORMATS:
            raise BagError(f"--compression-format {self.format!r}: choose one of {', '.join(COMPRESSION_FORMATS)}")


class SplitBagWriter:
    """One bag: topics added as they are discovered, messages written in arrival order, a new file every
    `max_duration_s` of receive time or `max_size_bytes` of messages (0: no limit). The flush policy reaches
    into rosbags 0.11.9's storage writers (the pending MCAP chunk, its file object, the SQLite connection); the
    kill tests pin that down."""

    def __init__(self, path: Path | str, storage: str = "mcap", max_duration_s: float = 0.0,
                 flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S, typestore: BagTypestore | None = None,
                 max_size_bytes: int = 0, compression: Compression | None = None):
        if storage not in STORAGES:
            raise BagError(f"unknown storage '{storage}': choose one of {', '.join(STORAGES)}")
        if max_duration_s < 0:
            raise BagError(f"--max-bag-duration {max_duration_s:g}: must be >= 0 (0 = one file)")
        if max_size_bytes < 0:
            raise BagError(f"--max-bag-size {max_size_bytes}: must be >= 0 bytes (0 = no size limit)")
        self.compression = compression or Compression()
        self.max_size_bytes = int(max_size_bytes)
        if flush_interval_s <= 0:
            raise BagError(f"flush interval {flush_interval_s:g} s: must be > 0")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path} exists already: give a new output folder (-o), a bag is never overwritten")
        self.storage = storage
        self.max_duration_ns = int(max_duration_s * 1e9)
        self.flush_interval_s = flush_interval_s
        self.typestore = typestore or BagTypestore()
        self.topics: dict[str, TopicRecord] = {}
        self.closed_files: list[dict] = []  # each closed file's rosbag2_bagfile_information
        self.failed: BagError | None = None  # set when the disk filled up (or another write error)
        self.path.mkdir(parents=True)
        self._file: _OpenFile | None = None
        self._open_file()

    # -- files ---------------------------------------------------------------------------------------------
    def _open_file(self) -> None:
        index = len(self.closed_files)
        name = f"{self.path.name}_{index}"
        stage = self.path / name
        writer = open_writer(stage, STORAGES[self.storage], self.compression.mode)
        with_chunk_crcs(writer)
        final = self.path / f"{name}{EXTENSIONS[self.storage]}"
        if self.storage == "mcap":
            storage = _mcap_storage(writer)
            os.rename(storage.path, final)
            storage.bio.flush()  # the header, so that even an empty killed file is an MCAP file
        self._file = _OpenFile(writer, stage, final)
        for record in self.topics.values():
            record.connection = self._add_connection(record)

    def _open(self) -> _OpenFile:
        if self._file is None:
            raise BagError(f"{self.path}: the bag is closed, it takes no more topics or messages")
        return self._file

    def _add_connection(self, record: TopicRecord) -> Connection:
        return self._open().writer.add_connection(record.topic, record.msgtype, typestore=self.typestore.store,
                                                serialization_format="cdr",
                                                offered_qos_profiles=record.offered_qos)

    def _close_file(self) -> None:
        file, self._file = self._open(), None
        file.writer.close()
        yaml = YAML(typ="safe")
        stage_metadata = file.stage_dir / "metadata.yaml"
        info = yaml.load(stage_metadata.read_text())["rosbag2_bagfile_information"]
        stage_file = file.stage_dir / f"{file.stage_dir.name}{EXTENSIONS[self.storage]}"
        if stage_file.exists():
            os.replace(stage_file, file.final_path)
        shutil.rmtree(file.stage_dir)
        info = rosbag2_information(info)
        if self.compression.mode == "file":
            info = compress_file(file.final_path, info)
        self.closed_files.append(info)
        self._write_metadata()

    def _write_metadata(self) -> None:
        write_metadata(self.path, merge_file_metadata(self.closed_files))

    # -- topics and messages -------------------------------------------------------------------------------
    def add_topic(self, topic: str, msgtype: str, offered_qos: list[Qos]) -> TopicRecord:
        """Register a topic (its type from the type store: UnknownTypeError if it is nowhere)."""
        if topic in self.topics:
            return self.topics[topic]
        record = TopicRecord(topic, msgtype, list(offered_qos), self.typestore.hash_rihs01(msgtype))
        record.connection = self._add_connection(record)
        self.topics[topic] = record
        return record

    def _failure(self, error: BaseException) -> BagError:
        """The writer cannot go on: a full disk (ENOSPC, a quota, or EFBIG past the file size limit: SQLite says
        "database or disk is full") or another write error. Later writes raise the same error; close() keeps
        what is on disk."""
        name = self._file.final_path.name if self._file else self.path.name
        full = (isinstance(error, OSError) and error.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)) or \
            (isinstance(error, sqlite3.OperationalError) and "full" in str(error)) or \
            (isinstance(error, sqlite3.OperationalError) and "I/O" in str(error) and self._no_room())
        total = sum(r.messages for r in self.topics.values())
        kept = (f"recording stopped; the messages written until then are kept ({total} taken so far, the last "
                f"{self.flush_interval_s:g} s may be lost): free some space, then run "
                f"`poulbot bag reindex {self.path}`")
        if full:
            self.failed = DiskFullError(f"{self.path}: the disk is full (or the file size limit is reached) while "
                                        f"writing {name}: {kept}")
        else:
            self.failed = BagError(f"{self.path}: cannot write {name} ({type(error).__name__}: {error}): {kept}")
        return self.failed

    def _no_room(self) -> bool:
        """Past the file size limit SQLite reports EFBIG as "disk I/O error": was that it, or a full disk?"""
        import resource

        # SQLite has rolled its journal (the file that hit the limit) back by now: any limit at all says it.
        return resource.getrlimit(resource.RLIMIT_FSIZE)[0] != resource.RLIM_INFINITY or \
            shutil.disk_usage(self.path).free < (1 << 20)

    def write(self, record: TopicRecord, timestamp_ns: int, data: bytes | memoryview) -> None:
        if self.failed is not None:
            raise self.failed
        try:
            self._write(record, timestamp_ns, data)
        except (OSError, sqlite3.Error) as error:
            raise self._failure(error) from None

    def _write(self, record: TopicRecord, timestamp_ns: int, data: bytes | memoryview) -> None:
        file = self._open()
        if file.start_ns is None:
            file.start_ns = timestamp_ns
        elif (self.max_duration_ns and timestamp_ns - file.start_ns >= self.max_duration_ns) or \
                (self.max_size_bytes and file.bytes + len(data) > self.max_size_bytes and file.bytes):
            self._close_file()
            self._open_file()
            file = self._open()
            file.start_ns = timestamp_ns
        if record.connection is None:
            raise BagError(f"topic {record.topic} has no connection in {file.final_path.name}: add it with add_topic")
        file.writer.write(record.connection, timestamp_ns, data)
        file.bytes += len(data)
        record.messages += 1
        record.bytes += len(data)
        if self.storage == "mcap":
            if file.chunk_opened is None:
                file.chunk_opened = time.monotonic()
            self._flush_if_chunk_closed(file)

    def _flush_if_chunk_closed(self, file: _OpenFile) -> None:
        storage = _mcap_storage(file.writer)
        if len(storage.chunks) != file.chunk_count:  # rosbags closed a full chunk: push it to the kernel
            file.chunk_count = len(storage.chunks)
            file.chunk_opened = time.monotonic() if storage.chunk.bio.tell() else None
            storage.bio.flush()

    def flush_due(self, now: float | None = None) -> None:
        """Call periodically: closes and flushes an MCAP chunk older than the flush interval; commits SQLITE3."""
        now = time.monotonic() if now is None else now
        file = self._file
        if file is None or self.failed is not None:
            return
        try:
            self._flush_due(file, now)
        except (OSError, sqlite3.Error) as error:
            raise self._failure(error) from None

    def _flush_due(self, file: _OpenFile, now: float) -> None:
        if self.storage == "mcap":
            if file.chunk_opened is not None and now - file.chunk_opened >= self.flush_interval_s:
                _mcap_storage(file.writer).close_chunk()
                self._flush_if_chunk_closed(file)
        elif now - file.last_commit >= self.flush_interval_s:
            _sqlite_storage(file.writer).conn.commit()
            file.last_commit = now

    def close(self) -> None:
        """Close the open file (after a failure: leave it as a killed recorder would, for `bag reindex`)."""
        if self._file is None:
            return
        if self.failed is None:
            try:
                self._close_file()
                return
            except (OSError, sqlite3.Error) as error:
                self._failure(error)
        file, self._file = self._file, None
        storage = file.writer.storage
        for release in (getattr(getattr(storage, "conn", None), "close", None),
                        getattr(getattr(storage, "bio", None), "close", None)):
            try:
                if release is not None:
                    release()  # SQLite rolls the transaction cut short back; MCAP keeps its complete chunks
            except (OSError, sqlite3.Error):
                pass

    @property
    def file_paths(self) -> list[Path]:
        return [self.path / name for info in self.closed_files for name in info["relative_file_paths"]]


def write_metadata(path: Path, information: dict) -> None:
    """DIR/metadata.yaml, replaced atomically (a reader never sees half of it)."""
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    temporary = path / "metadata.yaml.tmp"
    with temporary.open("w") as stream:
        yaml.dump({"rosbag2_bagfile_information": information}, stream)
    os.replace(temporary, path / "metadata.yaml")


def merge_file_metadata(files: list[dict]) -> dict:
    """One bag's rosbag2_bagfile_information from those of its parts (each a file rosbags wrote, or an
    already merged bag)."""
    first = files[0]
    starts = [f["starting_time"]["nanoseconds_since_epoch"] for f in files if f["message_count"]]
    ends = [f["starting_time"]["nanoseconds_since_epoch"] + f["duration"]["nanoseconds"]
            for f in files if f["message_count"]]
    start = min(starts) if starts else first["starting_time"]["nanoseconds_since_epoch"]
    topics: dict[str, dict] = {}
    for info in files:
        for entry in info["topics_with_message_count"]:
            name = entry["topic_metadata"]["name"]
            if name in topics:
                topics[name]["message_count"] += entry["message_count"]
            else:
                topics[name] = {"topic_metadata": dict(entry["topic_metadata"]),
                                "message_count": entry["message_count"]}
    return {
        "version": first["version"],
        "storage_identifier": first["storage_identifier"],
        "relative_file_paths": [p for info in files for p in info["relative_file_paths"]],
        "duration": {"nanoseconds": (max(ends) - start) if ends else 0},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(info["message_count"] for info in files),
        "topics_with_message_count": list(topics.values()),
        "compression_format": first["compression_format"],
        "compression_mode": first["compression_mode"],
        "files": [dict(entry, path=entry.get("path") or info["relative_file_paths"][0])
                  for info in files for entry in info["files"]],
        "custom_data": first.get("custom_data"),
        "ros_distro": first["ros_distro"],
    }
