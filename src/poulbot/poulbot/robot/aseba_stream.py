"""Cutting a byte stream (serial or TCP, chunks of any size) into ASEBA messages, dropping and counting what is
not one.

ASEBA frames carry no sync byte and no checksum, so after line noise, a reconnect in the middle of a frame, or a
truncated frame, nothing marks where the next frame starts. The decoder's resync heuristic uses what is known of
the traffic instead (`FrameRules`): the 16-bit type must be one the bridge knows (an event of the YAML table or
a system message), and the 16-bit length must be the one that type has (exact for table events and
fixed-size system messages, a range for the variable ones such as VARIABLES). A random 6-byte window passes
that test with odds of about one in 10^7 (mostly VARIABLES and SET_VARIABLES, whose lengths vary), so:

- In sync (the previous frame ended here), a header may be accepted under lenient rules
  (`accept_unknown_events`): also any other user event with an even length up to 516 bytes, provided the frame
  is confirmed (below). Off by default: garbage right after a frame passes those rules once in 500, and the
  bridge has no use for events its table does not list (they are counted as garbage).
- After a rejected header the decoder is hunting: it slides one byte at a time to the next offset whose header
  passes the strict rules, and drops what it skipped as one garbage run.
- A frame is confirmed by what follows it: a strictly plausible next header, or the line going idle right
  after it (`idle()`, called by the reader on a read timeout; chunk boundaries are arbitrary, so the end of the
  received bytes alone proves nothing). A frame is thus delivered when the next one starts or after one read
  timeout of silence. A frame followed by anything else is either valid-then-garbage or a truncated
  frame whose announced length swallowed the start of the next frames; if a strictly plausible frame,
  itself confirmed, starts inside its extent, it was truncated: the bytes before that frame are dropped and
  counted as one truncated frame. Otherwise it is kept, and the next offset is checked as usual.

Limits (inherent to a framing without checksum): a truncated frame whose announced end happens to fall on a
later frame boundary (or on a pause of the line) is taken as valid, and the frames inside it are lost; so is a
truncated frame followed by another truncated one whose successor starts beyond the first one's announced end;
a frame cut at the end of the stream stays pending until more bytes come or `flush` drops it.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Mapping

from poulbot.robot.aseba_codec import (FIRST_SYSTEM_TYPE, HEADER, HEADER_SIZE, MAX_PAYLOAD_BYTES, Message,
                                       MessageType)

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


@dataclass(frozen=True)
class FrameRules:
    """What a plausible header looks like: the known user events' payload sizes (bytes), by event id."""

    event_lengths: Mapping[int, int] = field(default_factory=dict)
    accept_unknown_events: bool = False  # in sync only

    def plausible(self, length: int, kind: int, strict: bool) -> bool:
        if length > MAX_PAYLOAD_BYTES:
            return False
        if kind < FIRST_SYSTEM_TYPE:
            if kind in self.event_lengths:
                return length == self.event_lengths[kind]
            return self.accept_unknown_events and not strict and length % 2 == 0
        rule = SYSTEM_LENGTHS.get(kind)
        if rule is None or (strict and kind in IN_SYNC_ONLY):
            return False
        low, high, even = rule
        return low <= length <= high and not (even and length % 2)


@dataclass
class StreamStats:
    frames: int = 0
    garbage_runs: int = 0  # stretches of bytes that were no frame, dropped
    garbage_bytes: int = 0
    truncated_frames: int = 0  # frames cut short by the next frame (or by the end of the stream), dropped
    truncated_bytes: int = 0

    @property
    def rejected(self) -> int:
        return self.garbage_runs + self.truncated_frames


class _Status(enum.Enum):
    ACCEPT = enum.auto()  # a whole frame, confirmed by what follows it
    ORPHAN = enum.auto()  # a whole frame followed by junk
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
                else:
                    # Valid, followed by junk: the lenient check at the next offset decides whether to hunt.
                    messages.append(self._take(end))
                    self._in_sync = True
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
            length, _source, kind = HEADER.unpack_from(self._buffer, offset)
            return self.rules.plausible(length, kind, strict), offset + HEADER_SIZE + length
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
        """The first offset inside (0, end) where a strictly plausible frame starts that is itself confirmed by
        the header after it, or NEED_MORE if bytes are missing to tell. Confirmation matters: a payload of
        small numbers (IR ranges in mm) holds a header look-alike such as (8, x, 18) about once in a thousand
        frames, and it must not turn into a false event."""
        for offset in range(1, end):
            status, _ = self._status(offset, strict=True)
            if status is _Status.ACCEPT:
                return offset, None
            if status is _Status.NEED_MORE:
                return None, status
        return None, None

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

    def _drop_truncated(self, count: int) -> None:
        self.stats.truncated_frames += 1
        self.stats.truncated_bytes += count
        self._in_garbage = False
        del self._buffer[:count]
