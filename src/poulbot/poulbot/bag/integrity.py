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
from dataclasses import dataclass, field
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

    def __init__(self, typestore=None):
        from poulbot.bag.typestore import BagTypestore

        self.store = typestore or BagTypestore()
        self.failed_types: dict[str, str] = {}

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
    cdr = cdr or _CdrChecker(typestore)
    schemas: dict[int, tuple[str, str, bytes]] = {}
    channels: dict[int, tuple[int, str, str, bytes]] = {}
    chunk_records: dict[int, tuple] = {}  # offset -> (record length, start, end, compression, sizes)
    counts: dict[int, int] = {}
    pos, number, data_end = len(MCAP_MAGIC), 0, None

    def message(record: _Bytes, where: str, chunk_span: tuple[int, int] | None) -> None:
        channel_id, _sequence, log_time, _publish = record.u16(), record.u32(), record.u64(), record.u64()
        payload = record.take(record.left())
        check.messages += 1
        check.start_ns = log_time if check.start_ns is None else min(check.start_ns, log_time)
        if channel_id not in channels:
            check.damage(where, f"a message on channel {channel_id}, which no channel record defines", log_time)
            return
        counts[channel_id] = counts.get(channel_id, 0) + 1
        if chunk_span is not None and not chunk_span[0] <= log_time <= chunk_span[1]:
            check.damage(where, "a message time outside its chunk's time range", log_time)
        schema = schemas.get(channels[channel_id][0])
        if schema is None:
            check.damage(where, f"channel {channels[channel_id][1]} names schema {channels[channel_id][0]}, "
                                f"which no schema record defines", log_time)
            return
        why = cdr.problem(payload, schema[0])
        if why:
            check.damage(where, f"message on {channels[channel_id][1]}: {why}", log_time)

    def definition(op: int, record: _Bytes, where: str) -> None:
        if op == OP_SCHEMA:
            schema_id, value = _parse_schema(record)
            if schemas.setdefault(schema_id, value) != value:
                check.damage(where, f"schema {schema_id} defined twice, differently")
            cdr.learn(value[0], value[2].decode("utf-8", "replace"))
        else:
            channel_id, value = _parse_channel(record)
            if channels.setdefault(channel_id, value) != value:
                check.damage(where, f"channel {channel_id} defined twice, differently")

    indexed = _indexed_chunks(data)
    while pos < len(data):
        head = _Bytes(data, pos)
        try:
            op, length = head.u8(), head.u64()
            if length > head.left():
                raise _Cut(f"its length field says {length} bytes, {head.left()} are left")
        except _Cut as cut:
            if pos in indexed:  # the summary knows this chunk: its header was damaged, the file goes on
                number_then, start = indexed[pos]
                check.damage(f"chunk {number_then} at byte {pos}", f"malformed ({cut}): its bytes changed after it "
                                                                    f"was written", start)
            else:
                check.damage(f"record at byte {pos}", f"runs past the end of the file ({cut}): the file is cut "
                                                      f"short there, or that length was damaged")
                check.complete = False
            break
        body_start, next_pos = head.pos, head.pos + length
        where = f"record at byte {pos}"
        try:
            if op == OP_CHUNK:
                where = f"chunk {number} at byte {pos}"
                number += 1
                check.chunks += 1
                chunk = _Bytes(data, body_start, next_pos)
                start, end, size, crc = chunk.u64(), chunk.u64(), chunk.u64(), chunk.u32()
                compression = chunk.string()
                compressed = chunk.blob64()
                chunk_records[pos] = (length + 9, start, end, compression, len(compressed), size)
                try:
                    raw = _decompress(compression, compressed, size)
                except Exception as error:  # noqa: BLE001 - zstd/lz4 raise their own kinds
                    check.damage(where, f"cannot be decompressed ({error})", start)
                    raw = None
                if raw is not None and len(raw) != size:
                    check.damage(where, f"holds {len(raw)} bytes, its header says {size}", start)
                elif raw is not None and crc and zlib.crc32(raw) != crc:
                    check.chunks_with_crc += 1
                    check.damage(where, f"fails its CRC (stored {crc:08x}, computed {zlib.crc32(raw):08x}): "
                                        f"its bytes changed after it was written", start)
                elif raw is not None:
                    check.chunks_with_crc += 1 if crc else 0
                    inner = _Bytes(raw)
                    while inner.left():
                        record_op, record = inner.u8(), _Bytes(raw, 0)
                        record_length = inner.u64()
                        record.pos = inner.pos
                        record.end = inner.pos + record_length
                        inner.take(record_length)
                        if record_op == OP_MESSAGE:
                            message(record, where, (start, end))
                        elif record_op in (OP_SCHEMA, OP_CHANNEL):
                            definition(record_op, record, where)
                        elif record_op not in KNOWN_OPCODES:
                            check.damage(where, f"an unknown record (opcode {record_op:#04x}) inside it", start)
            elif op == OP_MESSAGE:
                message(_Bytes(data, body_start, next_pos), where, None)
            elif op in (OP_SCHEMA, OP_CHANNEL):
                definition(op, _Bytes(data, body_start, next_pos), where)
            elif op == OP_DATA_END:
                data_end = pos
                crc = _Bytes(data, body_start, next_pos).u32()
                if crc and zlib.crc32(data[:pos]) != crc:
                    check.damage("data section", "fails its CRC: its bytes changed after it was written")
                pos = next_pos
                break
            elif op == OP_FOOTER or op not in KNOWN_OPCODES:
                check.damage(where, f"an unexpected record (opcode {op:#04x}) in the data section")
                break
            else:
                _parse_other(op, _Bytes(data, body_start, next_pos))
        except (_Cut, UnicodeDecodeError, struct.error) as error:
            check.damage(where, f"malformed ({error}): its bytes changed after it was written",
                         indexed.get(pos, (None, None))[1])
        pos = next_pos
    if data_end is None:
        check.complete = False
        if not check.damages:
            check.damage("the file", "is cut short: no data end, summary or footer (its recorder was killed?)")
        return check
    _check_summary(data, pos, check, schemas, channels, chunk_records, counts)
    return check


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


def _check_summary(data: bytes, pos: int, check: FileCheck, schemas, channels, chunk_records, counts) -> None:
    """The summary section and footer against what the data section holds."""
    summary_start = pos
    seen_schemas, seen_channels, seen_chunks, statistics, footer = {}, {}, {}, None, None
    while pos < len(data):
        head = _Bytes(data, pos)
        try:
            op, length = head.u8(), head.u64()
            if length > head.left():
                raise _Cut("runs past the end of the file")
            record = _Bytes(data, head.pos, head.pos + length)
            if op == OP_SCHEMA:
                key, value = _parse_schema(record)
                seen_schemas[key] = value
            elif op == OP_CHANNEL:
                key, value = _parse_channel(record)
                seen_channels[key] = value
            elif op == OP_CHUNK_INDEX:
                start, end, offset, chunk_length = record.u64(), record.u64(), record.u64(), record.u64()
                size = record.u32()
                if size % 10 or size > record.left():
                    raise _Cut(f"a chunk index's message index offsets of {size} bytes")
                record.take(size)
                record.u64()  # message index length
                compression, compressed, uncompressed = record.string(), record.u64(), record.u64()
                if record.left():
                    raise _Cut(f"{record.left()} bytes left over at the end of a chunk index")
                seen_chunks[offset] = (chunk_length, start, end, compression, compressed, uncompressed)
            elif op == OP_STATISTICS:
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
                statistics = (message_count, channel_counts)
            elif op == OP_FOOTER:
                footer = (pos, record.u64(), record.u64(), record.u32())
                pos = head.pos + length
                break
            elif op not in KNOWN_OPCODES:
                raise _Cut(f"unknown opcode {op:#04x}")
            else:
                _parse_other(op, record)
        except (_Cut, UnicodeDecodeError, struct.error) as error:
            check.damage(f"summary record at byte {pos}", f"malformed ({error})")
            return
        pos = head.pos + length
    if footer is None:
        check.complete = False
        check.damage("summary", "no footer: the file is cut short")
        return
    if data[pos:] != MCAP_MAGIC:
        check.damage("end of file", "the closing MCAP magic bytes are missing or damaged")
    footer_pos, footer_summary_start, _offsets_start, summary_crc = footer
    if footer_summary_start not in (0, summary_start):
        check.damage("footer", f"says the summary starts at byte {footer_summary_start}, it starts at {summary_start}")
    if summary_crc and zlib.crc32(data[summary_start:footer_pos + 1 + 8 + 8 + 8]) != summary_crc:
        check.damage("summary", "fails its CRC: its bytes changed after it was written")
    for kind, seen, actual in (("schema", seen_schemas, schemas), ("channel", seen_channels, channels)):
        for key, value in seen.items():
            if actual.get(key, value) != value:
                check.damage("summary", f"{kind} {key} differs from the one in the data section")
            elif key not in actual:
                check.damage("summary", f"{kind} {key} is not in the data section")
    if seen_chunks != chunk_records:
        wrong = sorted(set(seen_chunks.items()) ^ set(chunk_records.items()))
        check.damage("summary", f"its chunk index does not match the chunks in the file (first difference at byte "
                                f"{wrong[0][0]})", wrong[0][1][1])
    if statistics is not None:
        message_count, channel_counts = statistics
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


def check_sqlite3(path: Path, typestore=None) -> FileCheck:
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
    cdr = _CdrChecker(typestore)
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
            for name, msgtype in topics.values():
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


def check_file(path: Path, typestore=None) -> FileCheck:
    path = Path(path)
    return check_sqlite3(path, typestore) if path.suffix == ".db3" else check_mcap(path, typestore)
