"""ASEBA messages as the marXbot/Thymio firmware puts them on the wire (../shared/PLATFORM.md): a 6-byte
little-endian header `uint16 payload_len, uint16 source, uint16 type`, then `payload_len` bytes of 16-bit words.
There is no sync byte and no checksum (see aseba_stream for how a reader regains sync).

Types below 0x8000 are user events (the payload is the event's int16 arguments); 0x90xx are sent by a node to
the host, 0xA0xx by the host to the nodes. Only the system messages the bridge uses are built and parsed here.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum
from typing import Iterable, Sequence

HEADER = struct.Struct("<HHH")
HEADER_SIZE = HEADER.size
MAX_PAYLOAD_BYTES = 516  # 258 words: ASEBA_MAX_EVENT_ARG_COUNT
FIRST_SYSTEM_TYPE = 0x8000
PROTOCOL_VERSION = 5
HOST_SOURCE = 0  # ASEBA_DEST_DEBUG: the id a host (the bridge, asebacmd) sends from


class MessageType(IntEnum):
    # node -> host
    DESCRIPTION = 0x9000
    NAMED_VARIABLE_DESCRIPTION = 0x9001
    LOCAL_EVENT_DESCRIPTION = 0x9002
    NATIVE_FUNCTION_DESCRIPTION = 0x9003
    DISCONNECTED = 0x9004
    VARIABLES = 0x9005
    ARRAY_ACCESS_OUT_OF_BOUNDS = 0x9006
    DIVISION_BY_ZERO = 0x9007
    EVENT_EXECUTION_KILLED = 0x9008
    NODE_SPECIFIC_ERROR = 0x9009
    EXECUTION_STATE_CHANGED = 0x900A
    BREAKPOINT_SET_RESULT = 0x900B
    NODE_PRESENT = 0x900C
    # host -> node(s)
    GET_DESCRIPTION = 0xA000
    RESET = 0xA002
    RUN = 0xA003
    STOP = 0xA006
    GET_EXECUTION_STATE = 0xA007
    GET_VARIABLES = 0xA00B
    SET_VARIABLES = 0xA00C
    GET_NODE_DESCRIPTION = 0xA010
    LIST_NODES = 0xA011


class CodecError(ValueError):
    """Bytes or values that do not make an ASEBA message; the message says what is wrong."""


def to_word(value: int) -> int:
    """An int16 or uint16 value as the uint16 that goes on the wire."""
    try:
        value = int(value)
    except (TypeError, ValueError, OverflowError):  # NaN, inf, not a number
        raise CodecError(f"{value!r} is not a 16-bit word (an integer in -32768..65535)") from None
    if not -0x8000 <= value <= 0xFFFF:
        raise CodecError(f"{value} does not fit a 16-bit word (-32768..65535)")
    return value & 0xFFFF


def signed(word: int) -> int:
    return word - 0x10000 if word >= 0x8000 else word


@dataclass(frozen=True)
class Message:
    """One ASEBA message; `payload` is the raw bytes (an even number for every message the bridge uses)."""

    source: int
    type: int
    payload: bytes = b""

    def __post_init__(self) -> None:
        if not (0 <= self.source <= 0xFFFF and 0 <= self.type <= 0xFFFF):
            raise CodecError(f"source {self.source} and type {self.type} must be 16-bit unsigned")
        if len(self.payload) > MAX_PAYLOAD_BYTES:
            raise CodecError(f"payload of {len(self.payload)} bytes exceeds ASEBA's {MAX_PAYLOAD_BYTES}")

    @property
    def is_user_event(self) -> bool:
        return self.type < FIRST_SYSTEM_TYPE

    @property
    def words(self) -> tuple[int, ...]:
        """The payload as uint16 words (a trailing odd byte is ignored)."""
        count = len(self.payload) // 2
        return struct.unpack_from(f"<{count}H", self.payload)

    @property
    def signed_words(self) -> tuple[int, ...]:
        return tuple(signed(w) for w in self.words)

    def encode(self) -> bytes:
        return HEADER.pack(len(self.payload), self.source, self.type) + self.payload


def pack_words(words: Iterable[int]) -> bytes:
    words = [to_word(w) for w in words]
    return struct.pack(f"<{len(words)}H", *words)


def user_event(event_id: int, arguments: Sequence[int] = (), source: int = HOST_SOURCE) -> Message:
    if not 0 <= event_id < FIRST_SYSTEM_TYPE:
        raise CodecError(f"user event id {event_id} must be in 0..{FIRST_SYSTEM_TYPE - 1}")
    return Message(source, event_id, pack_words(arguments))


def decode_frame(data: bytes) -> Message:
    """Exactly one whole frame -> Message."""
    if len(data) < HEADER_SIZE:
        raise CodecError(f"{len(data)} bytes is shorter than the {HEADER_SIZE}-byte header")
    length, source, kind = HEADER.unpack_from(data)
    if len(data) != HEADER_SIZE + length:
        raise CodecError(f"header announces {length} payload bytes, frame has {len(data) - HEADER_SIZE}")
    return Message(source, kind, bytes(data[HEADER_SIZE:]))


# --- system messages the bridge sends -------------------------------------------------------------------------

def list_nodes(source: int = HOST_SOURCE) -> Message:
    return Message(source, MessageType.LIST_NODES, pack_words([PROTOCOL_VERSION]))


def get_variables(node_id: int, start: int, length: int, source: int = HOST_SOURCE) -> Message:
    return Message(source, MessageType.GET_VARIABLES, pack_words([node_id, start, length]))


def set_variables(node_id: int, start: int, values: Sequence[int], source: int = HOST_SOURCE) -> Message:
    if not values:
        raise CodecError("SET_VARIABLES needs at least one value")
    return Message(source, MessageType.SET_VARIABLES, pack_words([node_id, start, *values]))


# --- system messages the bridge reads ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Variables:
    """A node's answer to GET_VARIABLES: `values` (int16) from address `start`."""

    node_id: int
    start: int
    values: tuple[int, ...]


def parse_variables(message: Message) -> Variables:
    if message.type != MessageType.VARIABLES or len(message.payload) < 2 or len(message.payload) % 2:
        raise CodecError(f"not a VARIABLES message: type 0x{message.type:04x}, {len(message.payload)} bytes")
    start, *values = message.words
    return Variables(message.source, start, tuple(signed(v) for v in values))


def parse_node_present(message: Message) -> tuple[int, int]:
    """(node id, protocol version) of a NODE_PRESENT answer to LIST_NODES."""
    if message.type != MessageType.NODE_PRESENT or len(message.payload) != 2:
        raise CodecError(f"not a NODE_PRESENT message: type 0x{message.type:04x}, {len(message.payload)} bytes")
    return message.source, message.words[0]
