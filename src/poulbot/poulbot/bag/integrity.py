"""Is a bag file whole? A walk over an MCAP file's records that checks what rosbags' reader takes on trust.

The walk (`check_mcap`) reads every record of the data section with its length checked against the file before
anything is read (a damaged length never makes it allocate or seek past the end), decompresses each chunk,
checks its CRC when the file has one (files written by poulbot.bag.writer do: rosbags writes 0, "none"), checks
the records inside it, and deserializes every message as its channel's declared type, so that a flipped byte in
a file without CRCs is caught where it breaks the CDR. Then it compares the summary section (schemas, channels,
chunk indexes and statistics: what a seeking reader uses) with what the data section holds, and checks the
footer. Each problem is a `Damage` naming the file, the place (byte offset, chunk number) and, when known, the
messages' time. SQLITE3 files get SQLite's integrity check and the same CDR check of every message.
"""
from __future__ import annotations

import sqlite3
import struct
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path

MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
CHUNK_CRC_OFFSET = 1 + 8 + 8 + 8 + 8  # opcode, record length, start and end times, uncompressed size
MAX_CHUNK_BYTES = 1 << 30  # a decompressed chunk larger than this is a damaged size field (rosbags closes at 1 MiB)
MAX_REPORTED = 20  # damages listed per file; the count says how many more

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_DATA_END = 0x07, 0x08, 0x0B, 0x0F
KNOWN_OPCODES = set(range(0x01, 0x10))


@dataclass(frozen=True)
class Damage:
    file: str
    where: str  # "chunk 3 at byte 4567", "summary", ...
    problem: str
    time_ns: int | None = None  # a message time inside the damaged part, when known

    def line(self, bag_start_ns: int | None = None) -> str:
        when = ""
        if self.time_ns is not None:
            when = f" (messages from {self.time_ns / 1e9:.3f} s since the epoch"
            if bag_start_ns is not None:
                when += f", {(self.time_ns - bag_start_ns) / 1e9:.3f} s into the bag"
            when += ")"
        return f"{self.file}: {self.where}{when}: {self.problem}"


@dataclass
class FileCheck:
    file: str
    damages: list[Damage] = field(default_factory=list)
    chunks: int = 0
    chunks_with_crc: int = 0
    messages: int = 0
    complete: bool = True  # has its summary and footer (False: cut short, e.g. a killed recorder)
    start_ns: int | None = None

    def damage(self, where: str, problem: str, time_ns: int | None = None) -> None:
        self.damages.append(Damage(self.file, where, problem, time_ns))

    @property
    def ok(self) -> bool:
        return not self.damages


class _Cut(Exception):
    """A record that runs past the end of what holds it."""


class _Bytes:
    """Little-endian fields read from a bytes object, every read checked against its end."""

    def __init__(self, data: bytes, offset: int = 0, end: int | None = None):
        self.data, self.pos, self.end = data, offset, len(data) if end is None else end

    def take(self, count: int) -> bytes:
        if count < 0 or self.pos < 0 or self.pos + count > self.end:
            raise _Cut(f"a length field says {count} bytes where {self.end - self.pos} are left")
        value = self.data[self.pos:self.pos + count]
        self.pos += count
        return value

    def u8(self) -> int:
        return self.take(1)[0]

    def u16(self) -> int:
        return struct.unpack("<H", self.take(2))[0]

    def u32(self) -> int:
        return struct.unpack("<I", self.take(4))[0]

    def u64(self) -> int:
        return struct.unpack("<Q", self.take(8))[0]

    def string(self) -> str:
        return self.take(self.u32()).decode("utf-8")

    def blob32(self) -> bytes:
        return self.take(self.u32())

    def blob64(self) -> bytes:
        return self.take(self.u64())

    def left(self) -> int:
        return self.end - self.pos


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if size > MAX_CHUNK_BYTES:
        raise ValueError(f"uncompressed size {size} bytes is implausible")
    if compression == "":
        return data
    if compression == "zstd":
        try:
            from compression import zstd
        except ImportError:
            from backports import zstd
        return zstd.decompress(data)
    if compression == "lz4":
        from lz4.frame import decompress

        return decompress(data)
    raise ValueError(f"unknown compression {compression!r}")


class _CdrChecker:
    """Deserializes messages as their declared type: installed types from the project's type store, others from
    the definition the file carries."""

    def __init__(self, typestore=None, zstd_messages: bool = False):
        from poulbot.bag.typestore import BagTypestore

        self.store = typestore or BagTypestore()
        self.failed_types: dict[str, str] = {}
        self.zstd_messages = zstd_messages  # each message a zstd frame (rosbag2's compression_mode MESSAGE)

    def learn(self, msgtype: str, definition: str) -> None:
        from poulbot.bag.typestore import UnknownTypeError

        if msgtype in self.store.store.fielddefs or msgtype in self.failed_types:
            return
        try:
            self.store.ensure(msgtype)
            return
        except UnknownTypeError:
            pass
        if not definition.strip():
            self.failed_types[msgtype] = "it is not installed here and the file carries no definition of it"
            return
        try:
            from rosbags.typesys import get_types_from_msg

            self.store.store.register(get_types_from_msg(definition, msgtype))
        except Exception as error:  # noqa: BLE001 - any parser failure means: the definition is unusable
            self.failed_types[msgtype] = f"its definition cannot be parsed ({type(error).__name__}: {error})"

    def problem(self, data: bytes, msgtype: str) -> str | None:
        """None if `data` is valid CDR of `msgtype`, else why not."""
        if msgtype in self.failed_types:
            return f"type {msgtype}: {self.failed_types[msgtype]}"
        if self.zstd_messages:
            from poulbot.bag.storage import decompress_message

            try:
                data = decompress_message(data)
            except Exception as error:  # noqa: BLE001 - any failure: not a zstd frame
                return f"not a zstd frame, as compression_mode MESSAGE says ({type(error).__name__}: {error})"
        try:
            self.store.store.deserialize_cdr(data, msgtype)
        except Exception as error:  # noqa: BLE001 - rosbags raises several kinds for bad bytes
            return f"not valid CDR of {msgtype} ({type(error).__name__}: {error})"
        return None


def _string_map(body: _Bytes) -> dict[str, str]:
    size = body.u32()
    entries = _Bytes(body.data, body.pos, body.pos + size)
    body.take(size)
    found = {}
    while entries.left():
        key = entries.string()
        found[key] = entries.string()
    return found


def _parse_other(op: int, body: _Bytes) -> None:
    """Read the records no reader here needs, so that a damaged one is still noticed: every field, exactly."""
    if op == 0x01:  # header: profile, library
        body.string(), body.string()
    elif op == 0x0C:  # metadata: name, map
        body.string(), _string_map(body)
    elif op == OP_MESSAGE_INDEX:
        body.u16()
        size = body.u32()
        if size % 16:
            raise _Cut(f"a message index of {size} bytes, not a whole number of entries")
        body.take(size)
    elif op == 0x0D:  # metadata index: offset, length, name
        body.u64(), body.u64(), body.string()
    elif op == 0x0E:  # summary offset: group opcode, start, length
        body.u8(), body.u64(), body.u64()
    else:
        return
    if body.left():
        raise _Cut(f"{body.left()} bytes left over at its end")


def _parse_schema(body: _Bytes) -> tuple[int, tuple[str, str, bytes]]:
    return body.u16(), (body.string(), body.string(), body.blob32())


def _parse_channel(body: _Bytes) -> tuple[int, tuple[int, str, str, bytes]]:
    channel_id, schema_id = body.u16(), body.u16()
    topic, encoding = body.string(), body.string()
    return channel_id, (schema_id, topic, encoding, body.blob32())


def check_mcap(path: Path, typestore=None, cdr: _CdrChecker | None = None) -> FileCheck:
    """Every problem of one MCAP file (see the module docstring)."""
    path = Path(path)
    check = FileCheck(path.name)
    data = path.read_bytes()
    if not data:
        check.damage("the file", "is empty (0 bytes)")
        check.complete = False
        return check
    if not data.startswith(MCAP_MAGIC):
        check.damage("the file", "does not start with the MCAP magic bytes: not an MCAP file")
        check.complete = False
        return check
    walk = _McapWalk(data, check, cdr or _CdrChecker(typestore))
    pos = walk.data_section()
    if walk.data_end is None:
        check.complete = False
        if not check.damages:
            check.damage("the file", "is cut short: no data end, summary or footer (its recorder was killed?)")
        return check
    _check_summary(data, pos, check, walk.schemas, walk.channels, walk.chunk_records, walk.counts)
    return check


class _McapWalk:
    """One walk over an MCAP file's data section: what it defines (schemas, channels), its chunks and its
    messages per channel, for the summary to be compared with; every problem goes to `check`."""

    def __init__(self, data: bytes, check: FileCheck, cdr: _CdrChecker):
        self.data, self.check, self.cdr = data, check, cdr
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.channels: dict[int, tuple[int, str, str, bytes]] = {}
        self.chunk_records: dict[int, tuple] = {}  # offset -> (record length, start, end, compression, sizes)
        self.counts: dict[int, int] = {}
        self.chunk_number = 0
        self.data_end: int | None = None
        self.indexed = _indexed_chunks(data)

    def data_section(self) -> int:
        """Walk the records after the magic bytes up to the data end (or the first one that cannot be framed);
        returns the offset where the walk stopped (the summary's start after a data end)."""
        pos = len(MCAP_MAGIC)
        while pos < len(self.data):
            framed = self._frame(pos)
            if framed is None:
                break
            op, body_start, next_pos = framed
            where = f"record at byte {pos}"
            try:
                if op == OP_CHUNK:
                    where = f"chunk {self.chunk_number} at byte {pos}"
                    self._chunk(pos, body_start, next_pos, where)
                elif op == OP_DATA_END:
                    self._data_end(pos, body_start, next_pos)
                    return next_pos
                elif op == OP_FOOTER or op not in KNOWN_OPCODES:
                    self.check.damage(where, f"an unexpected record (opcode {op:#04x}) in the data section")
                    break
                else:
                    self._record(op, _Bytes(self.data, body_start, next_pos), where, None)
            except (_Cut, UnicodeDecodeError, struct.error) as error:
                self.check.damage(where, f"malformed ({error}): its bytes changed after it was written",
                                  self.indexed.get(pos, (None, None))[1])
            pos = next_pos
        return pos

    def _frame(self, pos: int) -> tuple[int, int, int] | None:
        """(opcode, body start, next record's offset) of the record at `pos`, or None (the damage noted) when its
        length runs past the file."""
        head = _Bytes(self.data, pos)
        try:
            op, length = head.u8(), head.u64()
            if length > head.left():
                raise _Cut(f"its length field says {length} bytes, {head.left()} are left")
        except _Cut as cut:
            if pos in self.indexed:  # the summary knows this chunk: its header was damaged, the file goes on
                number_then, start = self.indexed[pos]
                self.check.damage(f"chunk {number_then} at byte {pos}", f"malformed ({cut}): its bytes changed "
                                                                         f"after it was written", start)
            else:
                self.check.damage(f"record at byte {pos}", f"runs past the end of the file ({cut}): the file is "
                                                           f"cut short there, or that length was damaged")
                self.check.complete = False
            return None
        return op, head.pos, head.pos + length

    def _record(self, op: int, record: _Bytes, where: str, chunk_span: tuple[int, int] | None) -> None:
        """A record outside a chunk (chunk_span None) or inside one."""
        if op == OP_MESSAGE:
            self._message(record, where, chunk_span)
        elif op in (OP_SCHEMA, OP_CHANNEL):
            self._definition(op, record, where)
        elif chunk_span is None:
            _parse_other(op, record)
        elif op not in KNOWN_OPCODES:
            self.check.damage(where, f"an unknown record (opcode {op:#04x}) inside it", chunk_span[0])

    def _chunk(self, pos: int, body_start: int, next_pos: int, where: str) -> None:
        """A chunk: its header, decompressed size and CRC, then the records inside it."""
        check = self.check
        self.chunk_number += 1
        check.chunks += 1
        chunk = _Bytes(self.data, body_start, next_pos)
        start, end, size, crc = chunk.u64(), chunk.u64(), chunk.u64(), chunk.u32()
        compression = chunk.string()
        compressed = chunk.blob64()
        self.chunk_records[pos] = (next_pos - pos, start, end, compression, len(compressed), size)
        try:
            raw = _decompress(compression, compressed, size)
        except Exception as error:  # noqa: BLE001 - zstd/lz4 raise their own kinds
            check.damage(where, f"cannot be decompressed ({error})", start)
            return
        if len(raw) != size:
            check.damage(where, f"holds {len(raw)} bytes, its header says {size}", start)
        elif crc and zlib.crc32(raw) != crc:
            check.chunks_with_crc += 1
            check.damage(where, f"fails its CRC (stored {crc:08x}, computed {zlib.crc32(raw):08x}): "
                                f"its bytes changed after it was written", start)
        else:
            check.chunks_with_crc += 1 if crc else 0
            self._chunk_contents(raw, where, (start, end))

    def _chunk_contents(self, raw: bytes, where: str, span: tuple[int, int]) -> None:
        inner = _Bytes(raw)
        while inner.left():
            record_op, record = inner.u8(), _Bytes(raw, 0)
            record_length = inner.u64()
            record.pos = inner.pos
            record.end = inner.pos + record_length
            inner.take(record_length)
            self._record(record_op, record, where, span)

    def _data_end(self, pos: int, body_start: int, next_pos: int) -> None:
        self.data_end = pos
        crc = _Bytes(self.data, body_start, next_pos).u32()
        if crc and zlib.crc32(self.data[:pos]) != crc:
            self.check.damage("data section", "fails its CRC: its bytes changed after it was written")

    def _message(self, record: _Bytes, where: str, chunk_span: tuple[int, int] | None) -> None:
        """A message: its channel and schema known, its time inside its chunk's, its payload valid CDR."""
        check, channels = self.check, self.channels
        channel_id, _sequence, log_time, _publish = record.u16(), record.u32(), record.u64(), record.u64()
        payload = record.take(record.left())
        check.messages += 1
        check.start_ns = log_time if check.start_ns is None else min(check.start_ns, log_time)
        if channel_id not in channels:
            check.damage(where, f"a message on channel {channel_id}, which no channel record defines", log_time)
            return
        self.counts[channel_id] = self.counts.get(channel_id, 0) + 1
        if chunk_span is not None and not chunk_span[0] <= log_time <= chunk_span[1]:
            check.damage(where, "a message time outside its chunk's time range", log_time)
        schema = self.schemas.get(channels[channel_id][0])
        if schema is None:
            check.damage(where, f"channel {channels[channel_id][1]} names schema {channels[channel_id][0]}, "
                                f"which no schema record defines", log_time)
            return
        why = self.cdr.problem(payload, schema[0])
        if why:
            check.damage(where, f"message on {channels[channel_id][1]}: {why}", log_time)

    def _definition(self, op: int, record: _Bytes, where: str) -> None:
        """A schema or channel record: defined once (or again identically); a schema teaches the CDR checker."""
        if op == OP_SCHEMA:
            schema_id, schema = _parse_schema(record)
            if self.schemas.setdefault(schema_id, schema) != schema:
                self.check.damage(where, f"schema {schema_id} defined twice, differently")
            self.cdr.learn(schema[0], schema[2].decode("utf-8", "replace"))
        else:
            channel_id, channel = _parse_channel(record)
            if self.channels.setdefault(channel_id, channel) != channel:
                self.check.damage(where, f"channel {channel_id} defined twice, differently")


def _indexed_chunks(data: bytes) -> dict[int, tuple[int, int]]:
    """Chunk offset -> (its number, its first message time), from the summary's chunk indexes (best effort:
    {} when the footer or summary is unreadable), to name a chunk whose own header is damaged."""
    footer_size = 1 + 8 + 8 + 8 + 4
    if len(data) < 2 * len(MCAP_MAGIC) + footer_size:
        return {}
    try:
        footer = _Bytes(data, len(data) - len(MCAP_MAGIC) - footer_size, len(data) - len(MCAP_MAGIC))
        if footer.u8() != OP_FOOTER or footer.u64() != 20:
            return {}
        pos, found = footer.u64(), []
        while 0 < pos < len(data) - footer_size:
            head = _Bytes(data, pos)
            op, length = head.u8(), head.u64()
            if op == OP_CHUNK_INDEX:
                record = _Bytes(data, head.pos, head.pos + length)
                start, _end, offset = record.u64(), record.u64(), record.u64()
                found.append((offset, start))
            elif op == OP_FOOTER:
                break
            pos = head.pos + length
    except (_Cut, struct.error):
        return {}
    return {offset: (number, start) for number, (offset, start) in enumerate(sorted(found))}


@dataclass
class _Summary:
    """What an MCAP summary section says: its schemas, channels, chunk indexes, statistics and footer."""

    start: int
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    chunks: dict = field(default_factory=dict)  # offset -> as _McapWalk.chunk_records
    statistics: tuple[int, dict[int, int]] | None = None  # (message count, per channel)
    footer: tuple[int, int, int, int] | None = None  # (its offset, summary start, offsets start, summary CRC)
    end: int = 0  # just after the footer


def _check_summary(data: bytes, pos: int, check: FileCheck, schemas, channels, chunk_records, counts) -> None:
    """The summary section and footer against what the data section holds."""
    summary = _read_summary(data, pos, check)
    if summary is None:
        return
    if summary.footer is None:
        check.complete = False
        check.damage("summary", "no footer: the file is cut short")
        return
    if data[summary.end:] != MCAP_MAGIC:
        check.damage("end of file", "the closing MCAP magic bytes are missing or damaged")
    footer_pos, footer_summary_start, _offsets_start, summary_crc = summary.footer
    if footer_summary_start not in (0, summary.start):
        check.damage("footer", f"says the summary starts at byte {footer_summary_start}, it starts at "
                               f"{summary.start}")
    if summary_crc and zlib.crc32(data[summary.start:footer_pos + 1 + 8 + 8 + 8]) != summary_crc:
        check.damage("summary", "fails its CRC: its bytes changed after it was written")
    _compare_summary(summary, check, schemas, channels, chunk_records, counts)


def _read_summary(data: bytes, pos: int, check: FileCheck) -> _Summary | None:
    """The records from `pos` up to the footer; None (the damage noted) at the first malformed one."""
    summary = _Summary(start=pos)
    while pos < len(data):
        head = _Bytes(data, pos)
        try:
            op, length = head.u8(), head.u64()
            if length > head.left():
                raise _Cut("runs past the end of the file")
            record = _Bytes(data, head.pos, head.pos + length)
            if op == OP_FOOTER:
                summary.footer = (pos, record.u64(), record.u64(), record.u32())
                summary.end = head.pos + length
                return summary
            _summary_record(op, record, summary)
        except (_Cut, UnicodeDecodeError, struct.error) as error:
            check.damage(f"summary record at byte {pos}", f"malformed ({error})")
            return None
        pos = head.pos + length
    summary.end = pos
    return summary


def _summary_record(op: int, record: _Bytes, summary: _Summary) -> None:
    if op == OP_SCHEMA:
        schema_id, schema = _parse_schema(record)
        summary.schemas[schema_id] = schema
    elif op == OP_CHANNEL:
        channel_id, channel = _parse_channel(record)
        summary.channels[channel_id] = channel
    elif op == OP_CHUNK_INDEX:
        offset, entry = _parse_chunk_index(record)
        summary.chunks[offset] = entry
    elif op == OP_STATISTICS:
        summary.statistics = _parse_statistics(record)
    elif op not in KNOWN_OPCODES:
        raise _Cut(f"unknown opcode {op:#04x}")
    else:
        _parse_other(op, record)


def _parse_chunk_index(record: _Bytes) -> tuple[int, tuple]:
    """(chunk offset, (record length, start, end, compression, compressed size, uncompressed size))."""
    start, end, offset, chunk_length = record.u64(), record.u64(), record.u64(), record.u64()
    size = record.u32()
    if size % 10 or size > record.left():
        raise _Cut(f"a chunk index's message index offsets of {size} bytes")
    record.take(size)
    record.u64()  # message index length
    compression, compressed, uncompressed = record.string(), record.u64(), record.u64()
    if record.left():
        raise _Cut(f"{record.left()} bytes left over at the end of a chunk index")
    return offset, (chunk_length, start, end, compression, compressed, uncompressed)


def _parse_statistics(record: _Bytes) -> tuple[int, dict[int, int]]:
    """(message count, {channel id: message count})."""
    message_count = record.u64()
    record.u16(), record.u32(), record.u32(), record.u32(), record.u32(), record.u64(), record.u64()
    size = record.u32()
    per_channel = _Bytes(record.data, record.pos, record.pos + size)
    if size > record.left():
        raise _Cut("its channel counts run past the record")
    channel_counts = {}
    while per_channel.left():
        channel_id = per_channel.u16()  # before the count: an assignment evaluates its value first
        channel_counts[channel_id] = per_channel.u64()
    return message_count, channel_counts


def _compare_summary(summary: _Summary, check: FileCheck, schemas, channels, chunk_records, counts) -> None:
    """The summary's definitions, chunk indexes and statistics against the data section's."""
    for kind, seen, actual in (("schema", summary.schemas, schemas), ("channel", summary.channels, channels)):
        for key, value in seen.items():
            if actual.get(key, value) != value:
                check.damage("summary", f"{kind} {key} differs from the one in the data section")
            elif key not in actual:
                check.damage("summary", f"{kind} {key} is not in the data section")
    if summary.chunks != chunk_records:
        wrong = sorted(set(summary.chunks.items()) ^ set(chunk_records.items()))
        check.damage("summary", f"its chunk index does not match the chunks in the file (first difference at byte "
                                f"{wrong[0][0]})", wrong[0][1][1])
    if summary.statistics is not None:
        message_count, channel_counts = summary.statistics
        if message_count != check.messages or {k: v for k, v in channel_counts.items() if v} != counts:
            check.damage("summary", f"its statistics count {message_count} messages, the file holds "
                                    f"{check.messages}")


def sqlite_cut_short(path: Path) -> bool:
    """The database is shorter than its header says (pages missing at the end: a copy stopped early)."""
    with Path(path).open("rb") as stream:
        header = stream.read(100)
    if len(header) < 100 or not header.startswith(SQLITE_MAGIC):
        return False
    page_size = struct.unpack(">H", header[16:18])[0]
    page_size = 65536 if page_size == 1 else page_size
    pages = struct.unpack(">I", header[28:32])[0]
    return Path(path).stat().st_size < page_size * pages


def check_sqlite3(path: Path, typestore=None, cdr: _CdrChecker | None = None) -> FileCheck:
    """SQLite's own integrity check, then every message as CDR of its topic's type."""
    path = Path(path)
    check = FileCheck(path.name)
    head = path.read_bytes()[:len(SQLITE_MAGIC)] if path.stat().st_size else b""
    if not head:
        check.damage("the file", "is empty (0 bytes)")
        return check
    if head != SQLITE_MAGIC:
        check.damage("the file", "does not start with the SQLite header: not an SQLite database")
        return check
    if sqlite_cut_short(path):
        check.complete = False
        check.damage("the database", "is cut short (shorter than its header says)")
        return check
    cdr = cdr or _CdrChecker(typestore)
    try:
        connection = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            verdict = [row[0] for row in connection.execute("PRAGMA integrity_check(5)")]
            if verdict != ["ok"]:
                check.damage("the database", f"SQLite's integrity check fails: {'; '.join(verdict)}")
                return check
            topics = {row[0]: (row[1], row[2]) for row in connection.execute("SELECT id, name, type FROM topics")}
            try:
                definitions = dict(connection.execute("SELECT topic_type, encoded_message_definition "
                                                      "FROM message_definitions"))
            except sqlite3.DatabaseError:
                definitions = {}
            for _name, msgtype in topics.values():
                cdr.learn(msgtype, definitions.get(msgtype) or "")
            for row_id, topic_id, timestamp, payload in connection.execute(
                    "SELECT id, topic_id, timestamp, data FROM messages ORDER BY id"):
                check.messages += 1
                check.start_ns = timestamp if check.start_ns is None else min(check.start_ns, timestamp)
                if topic_id not in topics:
                    check.damage(f"message row {row_id}", f"names topic id {topic_id}, which is not in the topics "
                                                          f"table", timestamp)
                    continue
                why = cdr.problem(payload, topics[topic_id][1])
                if why:
                    check.damage(f"message row {row_id}", f"on {topics[topic_id][0]}: {why}", timestamp)
                if len(check.damages) > MAX_REPORTED:
                    break
        finally:
            connection.close()
    except sqlite3.DatabaseError as error:
        check.damage("the database", f"SQLite cannot read it ({error})")
    return check


def check_file(path: Path, typestore=None, compression_mode: str | None = "") -> FileCheck:
    """Every problem of one bag file; `compression_mode` is metadata.yaml's (FILE: the file is zstd-compressed
    and checked decompressed, MESSAGE: each message is a zstd frame)."""
    import tempfile

    from poulbot.bag.storage import ZSTD_SUFFIX, decompressed_copy

    path = Path(path)
    mode = str(compression_mode or "").lower()
    if mode == "file" and path.name.endswith(ZSTD_SUFFIX):
        with tempfile.TemporaryDirectory(prefix="poulbot_check_") as folder:
            try:
                inner = decompressed_copy(path, Path(folder))
            except Exception as error:  # noqa: BLE001 - any failure: the compressed file is damaged
                check = FileCheck(path.name)
                check.complete = False
                check.damage("the file", f"cannot be decompressed ({type(error).__name__}: {error})")
                return check
            check = check_file(inner, typestore)
            check.file = path.name
            check.damages = [replace(d, file=f"{path.name} (decompressed)") for d in check.damages]
            return check
    cdr = _CdrChecker(typestore, zstd_messages=mode == "message")
    return check_sqlite3(path, typestore, cdr) if path.suffix == ".db3" else check_mcap(path, typestore, cdr)
