"""Cutting a byte stream (serial or TCP, chunks of any size) into ASEBA messages, dropping and counting what is
not one.

ASEBA frames carry no sync byte and no checksum, so after line noise, a reconnect in the middle of a frame, or a
truncated frame, nothing marks where the next frame starts. The decoder's resync heuristic uses what is known of
the traffic instead (`FrameRules`): the 16-bit type must be one the bridge knows for the direction it reads (an
event of the YAML table or a system message: node -> host 0x90xx from a robot, host -> node 0xA0xx from a
host), the 16-bit length must be the one that type has (exact for table events and fixed-size system messages,
a range for the variable ones such as VARIABLES), the 16-bit source one of the ids that speak on the line (the
robot's node id, and 0, the id of hosts such as asebacmd), and the payload plausible: each word of a table
event within its argument's range (`word_ranges`, from the table's `range`), a NODE_PRESENT's protocol version
a small number, a VARIABLES answer one of the slices the reader asks for (`variable_slices`, the table's
variables). A random 6-byte window passes the header test with odds of about one in 10^7 without the
source check (mostly VARIABLES and SET_VARIABLES, whose lengths vary), about one in 10^11 with it, so:

- In sync (the previous frame ended here), a header may be accepted under lenient rules
  (`accept_unknown_events`): also any other user event with an even length up to 516 bytes, provided the frame
  is confirmed (below). Off by default: garbage right after a frame passes those rules once in 500, and the
  bridge has no use for events its table does not list (they are counted as garbage).
- After a rejected header the decoder is hunting: it slides one byte at a time to the next offset whose header
  passes the strict rules, and drops what it skipped as one garbage run.
- A frame whose header passes but whose payload does not is no frame: its header is garbage (most often a
  truncated frame whose announced length swallowed the start of the next frames), and the decoder hunts on
  from the next byte, which finds the frames inside it.
- A frame is confirmed by what follows it: a strictly plausible next header, or the line going idle right
  after it (`idle()`, called by the reader on a read timeout; chunk boundaries are arbitrary, so the end of the
  received bytes alone proves nothing). A frame is thus delivered when the next one starts or after one read
  timeout of silence. A frame followed by anything else is either valid-then-garbage or a truncated
  frame whose announced length swallowed the start of the next frames; if a strictly plausible header starts
  inside its extent, it was truncated: the bytes before that header are dropped and counted as one truncated
  frame. If it is followed by fewer than 6 bytes that can start a header, then a strictly plausible header, it
  is kept (the next frame's header was cut). Otherwise it is dropped whole and counted as unconfirmed: a
  truncated frame looks just like it, and a lost reading (the robot sends them again) costs less than a false
  one (a phantom "nothing in range", a battery level). Before issue 21 such frames were kept, and an inner header
  had to be confirmed by the one after it, so a run of truncated frames let each through whole: 50 truncated
  frames gave 14 phantom messages.

Every byte dropped is counted (`StreamStats`): as a garbage run, a truncated or an unconfirmed frame. Every message
delivered has a header that passes the rules and a plausible payload.

Limits (inherent to a framing without checksum): a truncated frame whose announced end happens to fall on a
later frame boundary (or on a pause of the line), and whose swallowed bytes make a plausible payload, is taken
as valid, and the frames inside it are lost; a valid frame followed by line noise is lost with the noise; a
frame cut at the end of the stream stays pending until more bytes come or `flush` drops it.
"""
from __future__ import annotations

import enum
import struct
from dataclasses import dataclass, field
from typing import Mapping

from poulbot.robot.aseba_codec import FIRST_SYSTEM_TYPE, HEADER, HEADER_SIZE, MAX_PAYLOAD_BYTES, Message, MessageType

# Payload length rule of each system message: (minimum bytes, maximum bytes, must be even).
_ANY = (0, MAX_PAYLOAD_BYTES, False)
SYSTEM_LENGTHS: dict[int, tuple[int, int, bool]] = {
    MessageType.DESCRIPTION: _ANY,  # strings are length-prefixed bytes: any parity
    MessageType.NAMED_VARIABLE_DESCRIPTION: _ANY,
    MessageType.LOCAL_EVENT_DESCRIPTION: _ANY,
    MessageType.NATIVE_FUNCTION_DESCRIPTION: _ANY,
    MessageType.DISCONNECTED: (0, 0, True),
    MessageType.VARIABLES: (2, MAX_PAYLOAD_BYTES, True),  # start, values
    MessageType.ARRAY_ACCESS_OUT_OF_BOUNDS: (6, 6, True),  # pc, size, index
    MessageType.DIVISION_BY_ZERO: (2, 2, True),  # pc
    MessageType.EVENT_EXECUTION_KILLED: (2, 2, True),  # pc
    MessageType.NODE_SPECIFIC_ERROR: (2, MAX_PAYLOAD_BYTES, False),  # pc, message string
    MessageType.EXECUTION_STATE_CHANGED: (4, 4, True),  # pc, flags
    MessageType.BREAKPOINT_SET_RESULT: (4, 4, True),  # pc, success
    MessageType.NODE_PRESENT: (2, 2, True),  # protocol version
    MessageType.GET_DESCRIPTION: (2, 2, True),  # protocol version
    MessageType.RESET: (2, 2, True),  # dest
    MessageType.RUN: (2, 2, True),
    MessageType.STOP: (2, 2, True),
    MessageType.GET_EXECUTION_STATE: (2, 2, True),
    MessageType.GET_VARIABLES: (6, 6, True),  # dest, start, length
    MessageType.SET_VARIABLES: (6, MAX_PAYLOAD_BYTES, True),  # dest, start, values
    MessageType.GET_NODE_DESCRIPTION: (4, 4, True),  # dest, protocol version
    MessageType.LIST_NODES: (2, 2, True),  # protocol version
}
# Too loose to resync on: any length, and a header read one byte late (len_hi, source_lo, ..., payload_lo)
# gives type 0x9000 whenever a payload starts with byte 0x90. Accepted in sync only.
IN_SYNC_ONLY = frozenset({MessageType.DESCRIPTION, MessageType.NAMED_VARIABLE_DESCRIPTION,
                          MessageType.LOCAL_EVENT_DESCRIPTION, MessageType.NATIVE_FUNCTION_DESCRIPTION,
                          MessageType.NODE_SPECIFIC_ERROR})


NODE_TO_HOST, HOST_TO_NODE = 0x9000, 0xA000  # the high byte of a system type says its direction
PROTOCOL_VERSION_MAX = 64  # a NODE_PRESENT announces a small protocol version (5 today)
# A word's plausible values: (low, high) as int16, and one extra raw value (an argument's "no reading") or None.
WordRange = tuple[int, int, "int | None"]


@dataclass(frozen=True)
class FrameRules:
    """What a plausible frame looks like: the known user events' payload sizes (bytes) by event id; the system
    messages of one direction (`system_direction` NODE_TO_HOST or HOST_TO_NODE; None = both); the sources that
    speak (None = any); the plausible values of each event's words (by event id; events not listed: any)."""

    event_lengths: Mapping[int, int] = field(default_factory=dict)
    accept_unknown_events: bool = False  # in sync only
    system_direction: int | None = None
    sources: frozenset[int] | None = None
    word_ranges: Mapping[int, tuple[WordRange, ...]] = field(default_factory=dict)
    # The (start address, word count) slices a VARIABLES answer may carry (those the reader asks for); None = any.
    variable_slices: frozenset[tuple[int, int]] | None = None

    def plausible(self, length: int, kind: int, strict: bool, source: int | None = None) -> bool:
        if length > MAX_PAYLOAD_BYTES:
            return False
        if source is not None and self.sources is not None and source not in self.sources:
            return False
        if kind < FIRST_SYSTEM_TYPE:
            if kind in self.event_lengths:
                return length == self.event_lengths[kind]
            return self.accept_unknown_events and not strict and length % 2 == 0
        if self.system_direction is not None and kind & 0xF000 != self.system_direction:
            return False
        rule = SYSTEM_LENGTHS.get(kind)
        if rule is None or (strict and kind in IN_SYNC_ONLY):
            return False
        low, high, even = rule
        if kind == MessageType.VARIABLES and self.variable_slices is not None:
            return any(length == 2 + 2 * count for _start, count in self.variable_slices)
        return low <= length <= high and not (even and length % 2)

    def plausible_payload(self, kind: int, payload: bytes | bytearray | memoryview) -> bool:
        """The payload of a frame whose header is plausible."""
        if kind == MessageType.NODE_PRESENT:
            return 1 <= int.from_bytes(payload[:2], "little") <= PROTOCOL_VERSION_MAX
        if kind == MessageType.VARIABLES and self.variable_slices is not None:
            start = int.from_bytes(payload[:2], "little")
            return (start, len(payload) // 2 - 1) in self.variable_slices
        ranges = self.word_ranges.get(kind)
        if ranges is None:
            return True
        words = struct.unpack_from(f"<{len(ranges)}h", payload)
        return all(low <= word <= high or word == extra for word, (low, high, extra) in zip(words, ranges))

    def plausible_prefix(self, prefix: bytes | bytearray) -> bool:
        """Whether 1 to 5 bytes can be the start of a strictly plausible header (a header cut short)."""
        count = len(prefix)
        if not 1 <= count < HEADER_SIZE:
            return False
        if count >= 2:
            lengths = [int.from_bytes(prefix[:2], "little")]
        else:
            lengths = [length for length in (prefix[0], prefix[0] + 256, prefix[0] + 512)
                       if length <= MAX_PAYLOAD_BYTES]
        if self.sources is not None:
            if count >= 4 and int.from_bytes(prefix[2:4], "little") not in self.sources:
                return False
            if count == 3 and not any(source & 0xFF == prefix[2] for source in self.sources):
                return False
        kinds = [*self.event_lengths, *SYSTEM_LENGTHS]
        if count == 5:
            kinds = [kind for kind in kinds if kind & 0xFF == prefix[4]]
        return any(self.plausible(length, kind, strict=True) for kind in kinds for length in lengths)

    def plausible_frame(self, frame: bytes, strict: bool = False) -> bool:
        """One whole frame, judged by the rules in sync (or, `strict`, as when resynchronising)."""
        if len(frame) < HEADER_SIZE:
            return False
        length, source, kind = HEADER.unpack_from(frame)
        return (len(frame) == HEADER_SIZE + length and self.plausible(length, kind, strict, source)
                and self.plausible_payload(kind, frame[HEADER_SIZE:]))


@dataclass
class StreamStats:
    frames: int = 0
    garbage_runs: int = 0  # stretches of bytes that were no frame, dropped
    garbage_bytes: int = 0
    truncated_frames: int = 0  # frames cut short by the next frame (or by the end of the stream), dropped
    truncated_bytes: int = 0
    unconfirmed_frames: int = 0  # whole-looking frames followed by junk, dropped
    unconfirmed_bytes: int = 0

    @property
    def rejected(self) -> int:
        return self.garbage_runs + self.truncated_frames + self.unconfirmed_frames

    @property
    def dropped_bytes(self) -> int:
        return self.garbage_bytes + self.truncated_bytes + self.unconfirmed_bytes


class _Status(enum.Enum):
    ACCEPT = enum.auto()  # a whole frame, confirmed by what follows it
    ORPHAN = enum.auto()  # a whole frame followed by junk: truncated, or valid and then noise
    NEED_MORE = enum.auto()  # plausible so far, more bytes needed to decide
    REJECT = enum.auto()


class StreamDecoder:
    """`feed(chunk)` returns the messages completed by `chunk`; `stats` counts what was dropped."""

    def __init__(self, rules: FrameRules | None = None):
        self.rules = rules or FrameRules()
        self.stats = StreamStats()
        self._buffer = bytearray()
        self._in_sync = True  # the buffer starts where the previous frame ended
        self._in_garbage = False  # the bytes last dropped were garbage (one run may span several chunks)

    @property
    def pending_bytes(self) -> int:
        return len(self._buffer)

    def feed(self, chunk: bytes) -> list[Message]:
        self._buffer += chunk
        return self._decode(idle=False)

    def idle(self) -> list[Message]:
        """The line has been silent for a while: a whole frame at the end of the bytes received is complete."""
        return self._decode(idle=True)

    def _decode(self, idle: bool) -> list[Message]:
        messages = []
        while self._buffer:
            status, end = self._status(0, strict=not self._in_sync, idle=idle)
            if status is _Status.NEED_MORE:
                break
            if status is _Status.ACCEPT:
                messages.append(self._take(end))
                self._in_sync = True
            elif status is _Status.ORPHAN:
                inner, inner_status = self._header_within(end)
                if inner_status is _Status.NEED_MORE:
                    break
                if inner is not None:
                    self._drop_truncated(inner)
                    self._in_sync = False
                    continue
                cut_header, cut_status = self._header_after_cut(end)
                if cut_status is _Status.NEED_MORE:
                    break
                if cut_header:
                    # Followed by the start of a header, then a frame: the next frame's header was cut (a
                    # truncated frame swallowing pieces would have to end on such bytes by chance).
                    messages.append(self._take(end))
                else:
                    self._drop_unconfirmed(end)
                self._in_sync = False
            else:
                self._drop_garbage(self._next_candidate())
                self._in_sync = False
        return messages

    def flush(self) -> None:
        """The stream ended (link closed): what is pending is a truncated frame."""
        if self._buffer:
            self._drop_truncated(len(self._buffer))
        self._in_sync, self._in_garbage = True, False

    # --- internals -------------------------------------------------------------------------------------------

    def _header(self, offset: int, strict: bool) -> tuple[bool | None, int]:
        """(plausible?, frame end): None when fewer than 6 bytes are there and they do not contradict a header."""
        available = len(self._buffer) - offset
        if available >= HEADER_SIZE:
            length, source, kind = HEADER.unpack_from(self._buffer, offset)
            return self.rules.plausible(length, kind, strict, source), offset + HEADER_SIZE + length
        if available >= 2 and int.from_bytes(self._buffer[offset:offset + 2], "little") > MAX_PAYLOAD_BYTES:
            return False, 0
        return None, 0

    def _status(self, offset: int, strict: bool, idle: bool = False) -> tuple[_Status, int]:
        plausible, end = self._header(offset, strict)
        if plausible is None:
            return _Status.NEED_MORE, 0
        if not plausible:
            return _Status.REJECT, 0
        if end > len(self._buffer):
            return _Status.NEED_MORE, end
        kind = HEADER.unpack_from(self._buffer, offset)[2]
        if not self.rules.plausible_payload(kind, memoryview(self._buffer)[offset + HEADER_SIZE:end]):
            return _Status.REJECT, 0
        if end == len(self._buffer):
            return (_Status.ACCEPT if idle else _Status.NEED_MORE), end
        # Strict: an unknown event after a truncated frame only costs the scan for a frame inside it.
        follower, _ = self._header(end, strict=True)
        if follower is None:  # the first bytes of a header, not contradicting it
            return (_Status.ACCEPT if idle else _Status.NEED_MORE), end
        if follower:
            return _Status.ACCEPT, end
        # A header plausible only under the lenient rules (an unknown event) and followed by junk is most
        # likely junk itself (garbage right after a frame passes the lenient rules once in 500).
        if not strict and not self._header(offset, strict=True)[0]:
            return _Status.REJECT, 0
        return _Status.ORPHAN, end

    def _header_within(self, end: int) -> tuple[int | None, _Status | None]:
        """The first offset inside (0, end) where a strictly plausible header starts, or NEED_MORE if bytes are
        missing to tell. The header alone decides (not the frame it announces, which may be truncated too): a
        look-alike in a valid payload costs that frame, never adds a false one, and with the source checked it
        is rare (three words such as (8, 1, 18) in a row of IR ranges in mm)."""
        for offset in range(1, end):
            plausible, _ = self._header(offset, strict=True)
            if plausible:
                return offset, None
            if plausible is None:
                return None, _Status.NEED_MORE
        return None, None

    def _header_after_cut(self, end: int) -> tuple[bool, _Status | None]:
        """Whether a strictly plausible header starts less than a header's length after `end`, and the bytes
        between can be the start of one (a header cut short)."""
        for offset in range(end + 1, end + HEADER_SIZE):
            plausible, _ = self._header(offset, strict=True)
            if plausible:
                return self.rules.plausible_prefix(self._buffer[end:offset]), None
            if plausible is None:
                return False, _Status.NEED_MORE
        return False, None

    def _next_candidate(self) -> int:
        for offset in range(1, len(self._buffer)):
            status, _ = self._status(offset, strict=True)
            if status is not _Status.REJECT:
                return offset
        return len(self._buffer)

    def _take(self, end: int) -> Message:
        length, source, kind = HEADER.unpack_from(self._buffer)
        message = Message(source, kind, bytes(self._buffer[HEADER_SIZE:end]))
        del self._buffer[:end]
        self.stats.frames += 1
        self._in_garbage = False
        return message

    def _drop_garbage(self, count: int) -> None:
        if not self._in_garbage:
            self.stats.garbage_runs += 1
        self.stats.garbage_bytes += count
        self._in_garbage = True
        del self._buffer[:count]

    def _drop_unconfirmed(self, count: int) -> None:
        self.stats.unconfirmed_frames += 1
        self.stats.unconfirmed_bytes += count
        self._in_garbage = False
        del self._buffer[:count]

    def _drop_truncated(self, count: int) -> None:
        self.stats.truncated_frames += 1
        self.stats.truncated_bytes += count
        self._in_garbage = False
        del self._buffer[:count]
