"""The robot's ASEBA events and variables, read from a YAML table because the firmware's layout is not public
(poulbot_behavior/config/aseba_table.yaml is the reference; its comments document the format).

Each event has an id (a user event type, 0..0x7FFF), a direction (`to_robot` or `from_robot`) and arguments
in order; an argument is `count` int16 words holding `round(value * scale)` of a value in SI units (e.g. m/s
with scale 1000 puts mm/s on the wire). An argument may name a raw `none` value that stands for "no reading"
(decoded as +inf, encoded from any non-finite value), and a `range: [low, high]` (SI units) of the values it
can plausibly carry: the stream decoder drops a frame whose words fall outside (`frame_rules`), since with no
checksum on the line that is how a truncated or corrupted frame shows. An argument may `pack` 2 or 3 values
in each word (15 // pack bits each, the first value in the high bits): the LED colours, so that one ring fits the
32-word event buffer of small Aseba nodes. Variables are slices of the node's memory (address, size, scale) read
and written with GET/SET_VARIABLES.

The ids are the events' positions in the robot program's `<event>` list (Aseba numbers user events in the order
they are declared), so they run 0, 1, 2... in the table's order: poulbot.robot.aesl writes the program's list
from this table and checks a program against it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from poulbot.robot.aseba_codec import FIRST_SYSTEM_TYPE, HOST_SOURCE, MAX_PAYLOAD_BYTES, Message, user_event
from poulbot.robot.aseba_stream import HOST_TO_NODE, NODE_TO_HOST, FrameRules, WordRange
from poulbot.robot.body import IR_SENSOR_COUNT, LEDS_PER_RING
from poulbot.yaml_files import read_yaml

INT16_MIN, INT16_MAX = -0x8000, 0x7FFF
DIRECTIONS = ("to_robot", "from_robot")
# What the bridge needs from the table: event -> argument names, in order.
BRIDGE_EVENTS = {
    "set_speed": ("left", "right"),
    "set_leds": ("ring", "blink_period", "rotation", "rgb"),
    "set_speed_limit": ("limit",),
    "play_call": ("sound", "frequency", "duration", "repetition_rate", "repetitions", "volume"),
    "stop_call": (),
    "battery": ("voltage", "percentage"),
    "proximity": ("ranges",),
    "robot_state": ("behavior", "motors_enabled", "left", "right"),
    "heartbeat": ("count", "speed_limit", "watchdog_stops"),
}
FROM_ROBOT = ("battery", "proximity", "robot_state", "heartbeat")


class TableError(ValueError):
    """A table file or a value that does not fit it; the message names the file, event or argument."""


@dataclass(frozen=True)
class ArgumentSpec:
    name: str
    count: int = 1
    scale: float = 1.0
    unit: str = ""
    none: int | None = None  # raw word meaning "no reading"
    range: tuple[float, float] | None = None  # plausible values (SI units), checked on what the robot sends
    pack: int = 1  # values per word

    @property
    def words(self) -> int:
        return self.count // self.pack

    @property
    def bits(self) -> int:
        """Bits of one packed value (15 // pack: the word stays positive)."""
        return 15 // self.pack

    def word_range(self) -> WordRange:
        """(low, high, extra) of one raw word: int16 bounds from `range`, and the `none` value."""
        if self.pack > 1:
            return 0, (1 << (self.bits * self.pack)) - 1, None
        if self.range is None:
            return INT16_MIN, INT16_MAX, self.none
        low, high = (round(v * self.scale) for v in self.range)
        return max(low, INT16_MIN), min(high, INT16_MAX), self.none

    def encode(self, value: Any, event: str) -> list[int]:
        if self.count > 1 and not hasattr(value, "__len__"):
            raise TableError(f"{event}.{self.name} takes {self.count} values, got the single value {value!r}")
        values = list(value) if self.count > 1 else [value]
        if len(values) != self.count:
            raise TableError(f"{event}.{self.name} takes {self.count} value(s), got {len(values)}")
        words = []
        for v in values:
            v = float(v)
            if not math.isfinite(v):
                if self.none is None:
                    raise TableError(f"{event}.{self.name}: {v} cannot be sent (no 'none' value in the table)")
                words.append(self.none)
                continue
            raw = round(v * self.scale)
            if not INT16_MIN <= raw <= INT16_MAX:
                raise TableError(f"{event}.{self.name} = {v:g} gives raw {raw}, outside int16 "
                                 f"[{INT16_MIN}, {INT16_MAX}] (scale {self.scale:g}): "
                                 f"values must lie in [{INT16_MIN / self.scale:g}, {INT16_MAX / self.scale:g}]")
            words.append(raw)
        return words if self.pack == 1 else self._packed(words, event)

    def _packed(self, raws: list[int], event: str) -> list[int]:
        top = (1 << self.bits) - 1
        if not all(0 <= raw <= top for raw in raws):
            raise TableError(f"{event}.{self.name}: packed values must lie in [0, {top / self.scale:g}] "
                             f"({self.bits} bits, scale {self.scale:g})")
        words = []
        for index in range(0, len(raws), self.pack):
            word = 0
            for raw in raws[index:index + self.pack]:
                word = (word << self.bits) | raw
            words.append(word)
        return words

    def decode(self, words: Sequence[int]) -> float | tuple[float, ...]:
        if self.pack > 1:
            top = (1 << self.bits) - 1
            words = [(w >> (self.bits * (self.pack - 1 - k))) & top for w in words for k in range(self.pack)]
        values = tuple(math.inf if self.none is not None and w == self.none else w / self.scale for w in words)
        return values[0] if self.count == 1 else values


@dataclass(frozen=True)
class EventSpec:
    name: str
    id: int
    direction: str
    arguments: tuple[ArgumentSpec, ...]

    @property
    def word_count(self) -> int:
        return sum(a.words for a in self.arguments)


@dataclass(frozen=True)
class Event:
    """A decoded user event: values by argument name, in SI units."""

    name: str
    source: int
    values: dict[str, float | tuple[float, ...]]


@dataclass(frozen=True)
class VariableSpec:
    name: str
    address: int
    size: int = 1
    scale: float = 1.0
    unit: str = ""


@dataclass(frozen=True)
class AsebaTable:
    node_id: int
    events: Mapping[str, EventSpec]
    variables: Mapping[str, VariableSpec]
    sounds: tuple[str, ...]  # SoundCall.sound_name -> its index, the `sound` argument of play_call
    behaviors: tuple[str, ...]  # robot_state's behavior code -> name
    source: str = "<table>"
    constants: Mapping[str, int] = field(default_factory=dict)  # the robot program's named constants
    _by_id: dict[int, EventSpec] = field(init=False, repr=False, compare=False)  # event id -> its spec

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_id", {e.id: e for e in self.events.values()})

    def event(self, name: str) -> EventSpec:
        try:
            return self.events[name]
        except KeyError:
            raise TableError(f"{self.source}: no event '{name}' (events: {', '.join(self.events)})") from None

    def encode(self, name: str, **values) -> Message:
        spec = self.event(name)
        expected = [a.name for a in spec.arguments]
        if sorted(values) != sorted(expected):
            raise TableError(f"{name} takes arguments {expected}, got {sorted(values)}")
        words = [w for a in spec.arguments for w in a.encode(values[a.name], name)]
        return user_event(spec.id, words)

    def decode(self, message: Message) -> Event | None:
        """The event of a user-event message; None if its id is not in the table. A known id with the wrong
        payload size raises TableError."""
        spec = self._by_id.get(message.type)
        if spec is None or not message.is_user_event:
            return None
        words = message.signed_words
        if len(message.payload) != 2 * spec.word_count:
            raise TableError(f"{spec.name} (id {spec.id}) carries {spec.word_count} words, received "
                             f"{len(message.payload)} bytes")
        values, index = {}, 0
        for argument in spec.arguments:
            values[argument.name] = argument.decode(words[index:index + argument.words])
            index += argument.words
        return Event(spec.name, message.source, values)

    def frame_rules(self, direction: str = "from_robot") -> FrameRules:
        """What a reader of `direction` accepts on the line: that direction's events (with their arguments'
        ranges) and system messages, from the robot's node id or from a host (id 0: asebacmd and the other
        hosts of an asebaswitch speak as 0), or, to the robot, from a host only. From the robot, VARIABLES
        answers only for the table's variables (the slices the bridge reads)."""
        if direction not in DIRECTIONS:
            raise TableError(f"direction must be one of {', '.join(DIRECTIONS)}, got {direction!r}")
        events = [e for e in self.events.values() if e.direction == direction]
        return FrameRules({e.id: 2 * e.word_count for e in events},
                          system_direction=NODE_TO_HOST if direction == "from_robot" else HOST_TO_NODE,
                          sources=frozenset({self.node_id, HOST_SOURCE} if direction == "from_robot"
                                            else {HOST_SOURCE}),
                          word_ranges={e.id: tuple(a.word_range() for a in e.arguments for _ in range(a.words))
                                       for e in events},
                          variable_slices=frozenset((v.address, v.size) for v in self.variables.values())
                          if direction == "from_robot" else None)

    def sound_index(self, sound_name: str) -> int:
        try:
            return self.sounds.index(sound_name)
        except ValueError:
            raise TableError(f"sound '{sound_name}' is not in {self.source} (sounds: {', '.join(self.sounds)})") \
                from None

    def behavior_name(self, code: float) -> str:
        code = int(code)
        return self.behaviors[code] if 0 <= code < len(self.behaviors) else f"unknown({code})"


# --- reading the YAML ---------------------------------------------------------------------------------------------

def _int(value: Any, where: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise TableError(f"{where} must be an integer in [{low}, {high}], got {value!r}")
    return value


def _scale(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 or not math.isfinite(value):
        raise TableError(f"{where} must be a positive number, got {value!r}")
    return float(value)


def _argument(doc: Any, where: str) -> ArgumentSpec:
    if not isinstance(doc, Mapping) or not isinstance(doc.get("name"), str):
        raise TableError(f"{where} must be a mapping with a 'name', got {doc!r}")
    unknown = set(doc) - {"name", "count", "scale", "unit", "none", "range", "pack"}
    if unknown:
        raise TableError(f"{where}: unknown keys {sorted(unknown)} (allowed: name, count, scale, unit, none, range, "
                         "pack)")
    none, pack = doc.get("none"), _int(doc.get("pack", 1), f"{where}.pack", 1, 3)
    count = _int(doc.get("count", 1), f"{where}.count", 1, pack * MAX_PAYLOAD_BYTES // 2)
    if count % pack or (pack > 1 and none is not None):
        raise TableError(f"{where}: a packed argument needs a count that is a multiple of pack ({pack}) and no "
                         f"'none', got count {count}")
    return ArgumentSpec(name=doc["name"], count=count, scale=_scale(doc.get("scale", 1.0), f"{where}.scale"),
                        unit=str(doc.get("unit", "")),
                        none=None if none is None else _int(none, f"{where}.none", INT16_MIN, INT16_MAX),
                        range=_range(doc.get("range"), f"{where}.range"), pack=pack)


def _range(value: Any, where: str) -> tuple[float, float] | None:
    if value is None:
        return None
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
            or not value[0] <= value[1]):
        raise TableError(f"{where} must be [low, high] with low <= high (SI units), got {value!r}")
    return float(value[0]), float(value[1])


def _event(name: str, doc: Any, where: str) -> EventSpec:
    if not isinstance(doc, Mapping):
        raise TableError(f"{where} must be a mapping (id, direction, args), got {doc!r}")
    unknown = set(doc) - {"id", "direction", "args", "description"}
    if unknown:
        raise TableError(f"{where}: unknown keys {sorted(unknown)} (allowed: id, direction, args, description)")
    if doc.get("direction") not in DIRECTIONS:
        raise TableError(f"{where}.direction must be one of {', '.join(DIRECTIONS)}, got {doc.get('direction')!r}")
    arguments = tuple(_argument(a, f"{where}.args[{i}]") for i, a in enumerate(doc.get("args") or []))
    spec = EventSpec(name, _int(doc.get("id"), f"{where}.id", 0, FIRST_SYSTEM_TYPE - 1), doc["direction"], arguments)
    if 2 * spec.word_count > MAX_PAYLOAD_BYTES:
        raise TableError(f"{where}: {spec.word_count} words exceed ASEBA's {MAX_PAYLOAD_BYTES // 2}")
    return spec


def _names(doc: Any, where: str) -> tuple[str, ...]:
    if not isinstance(doc, list) or not all(isinstance(n, str) for n in doc):
        raise TableError(f"{where} must be a list of names, got {doc!r}")
    return tuple(doc)


def table_from_dict(doc: Any, source: str = "<table>") -> AsebaTable:
    if not isinstance(doc, Mapping):
        raise TableError(f"{source}: expected a mapping with node_id, events, variables, sounds, behaviors")
    unknown = set(doc) - {"node_id", "events", "variables", "sounds", "behaviors", "constants"}
    if unknown:
        raise TableError(f"{source}: unknown keys {sorted(unknown)}")
    events_doc = doc.get("events")
    if not isinstance(events_doc, Mapping):
        raise TableError(f"{source}: 'events' must be a mapping of event name -> id, direction, args")
    events = {name: _event(name, e, f"{source}: events.{name}") for name, e in events_doc.items()}
    ids = [e.id for e in events.values()]
    if ids != list(range(len(ids))):
        raise TableError(f"{source}: event ids must be 0, 1, 2... in the order the events are listed (Aseba numbers "
                         f"a program's events by their position), got {ids}")
    variables = {}
    for name, v in (doc.get("variables") or {}).items():
        where = f"{source}: variables.{name}"
        if not isinstance(v, Mapping):
            raise TableError(f"{where} must be a mapping (address, size, scale), got {v!r}")
        variables[name] = VariableSpec(name, _int(v.get("address"), f"{where}.address", 0, 0xFFFF),
                                       _int(v.get("size", 1), f"{where}.size", 1, MAX_PAYLOAD_BYTES // 2 - 1),
                                       _scale(v.get("scale", 1.0), f"{where}.scale"), str(v.get("unit", "")))
    return AsebaTable(node_id=_int(doc.get("node_id"), f"{source}: node_id", 1, 0xFFFE), events=events,
                      variables=variables, sounds=_names(doc.get("sounds", []), f"{source}: sounds"),
                      behaviors=_names(doc.get("behaviors", []), f"{source}: behaviors"), source=source,
                      constants=_constants(doc.get("constants") or {}, f"{source}: constants"))


def _constants(doc: Any, where: str) -> dict[str, int]:
    if not isinstance(doc, Mapping) or not all(isinstance(n, str) and n.isidentifier() for n in doc):
        raise TableError(f"{where} must map names (letters, digits, _) to integers, got {doc!r}")
    return {name: _int(value, f"{where}.{name}", INT16_MIN, INT16_MAX) for name, value in doc.items()}


def load_table(path: str | Path) -> AsebaTable:
    return table_from_dict(read_yaml(path, TableError, "ASEBA table"), str(path))


def check_bridge_events(table: AsebaTable) -> None:
    """The events the robot bridge sends and reads, with the arguments it fills in, in the right direction."""
    for name, arguments in BRIDGE_EVENTS.items():
        spec = table.event(name)
        got = tuple(a.name for a in spec.arguments)
        if got != arguments:
            raise TableError(f"{table.source}: event {name} must have arguments {list(arguments)} in this order, "
                             f"has {list(got)}")
        expected_direction = "from_robot" if name in FROM_ROBOT else "to_robot"
        if spec.direction != expected_direction:
            raise TableError(f"{table.source}: event {name} must be {expected_direction}, is {spec.direction}")
    if table.event("proximity").word_count != IR_SENSOR_COUNT:
        raise TableError(f"{table.source}: proximity must carry {IR_SENSOR_COUNT} values (one per IR sensor)")
    if table.event("set_leds").arguments[3].count != 3 * LEDS_PER_RING:
        raise TableError(f"{table.source}: set_leds.rgb must carry {3 * LEDS_PER_RING} values ({LEDS_PER_RING} LEDs x "
                         "r, g, b of one ring)")
