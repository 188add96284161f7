"""SwisTrack's NMEA sentences, and the PoulBot sentences added beside them: formatting with checksums, and a
parser for the stream (bytes in, checked sentences out) that users' scripts and the server share.

Framing (SwisTrack's, ../shared/PLATFORM.md): `$NAME,field,...*HH\r\n`, HH = XOR of every byte between `$` and
`*` as two upper-case hex digits. Numbers are printed in the C locale, doubles with six decimals; `nan` marks an
unknown value (what C's printf and atof write and read). A received sentence without `*HH` is accepted; one with a
wrong checksum is dropped and counted.

Sentences the server sends, in SwisTrack's own forms (old clients parse them at fixed positions):

    $STEP_START                          one tracked frame begins
    $FRAMENUMBER,n                       its frame number (tracking/chicks frame_number)
    $PARTICLE,...                        one per chick (confirmed or coasting track) and per robot whose markers
                                         gave a pose; field order `classic` (SwisTrack 2007-2021, the default):
                                           id,x_img,y_img,orientation,x_world,y_world
                                         or `4.2` (SwisTrack 4.2, 2022-):
                                           id,x_img,y_img,x_world,y_world,area,orientation,compactness
                                         x_img/y_img in px (nan if unknown), x_world/y_world in metres in the arena
                                         frame, orientation in radians (a chick's direction of motion, a robot's
                                         heading), area in m^2 (the tracker's component; nan for a robot),
                                         compactness is not measured (nan). A robot's id is
                                         ROBOT_PARTICLE_ID_BASE + its index in the order robots were first seen;
                                         chick ids are the tracker's, which stay below it.
    $STEP_STOP                           the frame ends
    $START,<date>  $STOP,<date>          an experiment session started / ended (ISO 8601 UTC, e.g.
                                         2026-12-13T14:30:00.250Z)

New PoulBot sentences (never fields appended to SwisTrack's): SENTENCE_FIELDS below lists every field by name.

    $ROBOTID,particle_id,robot_id        inside a step, after a robot's $PARTICLE: which robot it is
    $ROBOT,...                           a robot's state (<robot>/state): link is unknown|connected|lost|simulated
    $BEHAVIOR,...                        the behaviour node's status (behavior/status)
    $GROUP,...[,robot_id,distance_m]...  the group in one tracked frame (tracking/group); one pair per robot seen
    $EVENT,...[,key=value]...            an experiment event (experiment/events); type is the event's name in
                                         lower case (session_start, pause, threshold_crossed, ...)
    $DROPPED,count                       this client's queue overflowed: `count` sentences were dropped (in total)
                                         since it connected; sent before the next sentence that does reach it
    $OK,command,message                  a client command was carried out
    $ERROR,code,command,message          a client line was refused; code is one of ERROR_CODES, command is empty
                                         when the line was not a sentence

Client commands (client to server):

    $SUBSCRIBE,NAME,...                  send only these sentence names (no name = everything, the default);
                                         $OK and $ERROR replies always go
    $AUTH,<token>                        authenticate with the token the server reads from its token file; needed
                                         before any control command. After AUTH_ATTEMPTS wrong tokens from one
                                         address (over any number of connections) the connection is closed at
                                         once, and that address may try again only after a delay that doubles with
                                         each further failure (1 s, 2 s, 4 s, ... capped); an $AUTH before then is
                                         refused (`rate_limited`, with the seconds left) and closes the connection.
    $ESTOP  or  $ESTOP,true              EMERGENCY STOP: engage the behaviour node's emergency stop (its motors are
                                         held at zero). Needs NO token, and works even when control is disabled:
                                         anyone who can connect may stop the robot, since stopping is always safe.
                                         Answer: $OK,ESTOP,<the behaviour node's answer> once it is engaged, or
                                         $ERROR,failed,ESTOP,<why> (no behaviour node, no answer in time).
    $ESTOP,false                         release the emergency stop (control: needs $AUTH first)
    $RUN,true|false                      resume / pause the experiment (control)
    $START[,experiment]                  start an experiment (control; no name = the behaviour node's own)
    $STOP[,reason]                       stop the running experiment (control)
    $STEP                                SwisTrack's single step: refused (`unsupported`), a live arena has no step

A received line is refused (and answered with $ERROR) when it is longer than MAX_LINE_BYTES, is not UTF-8, has a
bad checksum, a name that is not letters/digits/'_', or a control character (other than tab) in a field.

Text fields are cleaned so that they cannot break the framing: `,` becomes `;`, and `$`, `*`, CR and LF become
spaces; each is cut at TEXT_FIELD_CHARS characters.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Iterable, Iterator, Sequence

FIELD_ORDERS = ("classic", "4.2")
ROBOT_PARTICLE_ID_BASE = 1_000_000
MAX_LINE_BYTES = 4096  # longer lines are dropped whole (the parser never buffers more)
TEXT_FIELD_CHARS = 400
AUTH_ATTEMPTS = 3

SENTENCE_FIELDS = {
    "ROBOTID": ("particle_id", "robot_id"),
    "ROBOT": ("stamp_s", "robot_id", "link", "behavior", "battery_voltage_v", "battery_fraction",
              "linear_velocity_mps", "angular_velocity_radps", "motors_enabled", "led_pattern"),
    "BEHAVIOR": ("stamp_s", "robot_id", "experiment", "phase", "active_primitive", "trial", "trials_total",
                 "running", "safety_stop", "safety_reason", "robot_group_distance_m", "group_dispersion_m"),
    "GROUP": ("stamp_s", "count", "centre_x_m", "centre_y_m", "dispersion_m", "max_distance_to_centre_m"),
    "EVENT": ("stamp_s", "type", "source", "session_id", "experiment", "trial", "robot_id", "description"),
    "DROPPED": ("count",),
    "OK": ("command", "message"),
    "ERROR": ("code", "command", "message"),
}
ERROR_CODES = ("malformed", "bad_checksum", "line_too_long", "unknown_command", "bad_argument", "unauthenticated",
               "bad_token", "rate_limited", "control_disabled", "unsupported", "failed", "server_full",
               "idle_timeout", "too_many_errors")
CONTROL_COMMANDS = ("RUN", "START", "STOP")
CLIENT_COMMANDS = ("SUBSCRIBE", "AUTH", "STEP", "ESTOP") + CONTROL_COMMANDS
_NAME = re.compile(r"[A-Za-z0-9_]+\Z")
_CONTROL_CHARACTER = re.compile(r"[\x00-\x08\x0a-\x1f\x7f]")  # tab is allowed


# --- formatting ------------------------------------------------------------------------------------------------
def checksum(body: bytes) -> int:
    """XOR of the bytes between `$` and `*`."""
    value = 0
    for byte in body:
        value ^= byte
    return value


def format_field(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return f"{value:.6f}"  # Python's format is locale-independent: always the C locale's '.'
    text = str(value)[:TEXT_FIELD_CHARS]
    return text.replace(",", ";").replace("$", " ").replace("*", " ").replace("\r", " ").replace("\n", " ")


def sentence(name: str, *fields) -> bytes:
    """`$NAME,f1,...*HH\\r\\n` as bytes."""
    if not _NAME.match(name):
        raise ValueError(f"sentence name {name!r}: use letters, digits and '_' only")
    body = ",".join([name, *(format_field(f) for f in fields)]).encode("utf-8")
    return b"$" + body + b"*" + f"{checksum(body):02X}".encode() + b"\r\n"


def record_sentence(name: str, extra: Sequence = (), **values) -> bytes:
    """A PoulBot sentence from its named fields (SENTENCE_FIELDS[name], all required), then `extra` fields."""
    names = SENTENCE_FIELDS[name]
    if set(values) != set(names):
        missing, unknown = sorted(set(names) - set(values)), sorted(set(values) - set(names))
        raise ValueError(f"${name}: missing fields {missing}, unknown fields {unknown}")
    return sentence(name, *(values[n] for n in names), *extra)


def iso_date(when: datetime) -> str:
    return when.astimezone(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.") + f"{when.microsecond // 1000:03d}Z"


@dataclass(frozen=True)
class Particle:
    """One object of a step: SwisTrack's particle, in metres (world), pixels (image) and radians."""

    id: int
    x_px: float
    y_px: float
    orientation_rad: float
    x_m: float
    y_m: float
    area_m2: float = math.nan
    compactness: float = math.nan


def particle_sentence(particle: Particle, order: str = "classic") -> bytes:
    p = particle
    if order == "classic":
        return sentence("PARTICLE", int(p.id), float(p.x_px), float(p.y_px), float(p.orientation_rad),
                        float(p.x_m), float(p.y_m))
    if order == "4.2":
        return sentence("PARTICLE", int(p.id), float(p.x_px), float(p.y_px), float(p.x_m), float(p.y_m),
                        float(p.area_m2), float(p.orientation_rad), float(p.compactness))
    raise ValueError(f"field order {order!r}: use one of {', '.join(FIELD_ORDERS)}")


def step_sentences(frame_number: int, particles: Iterable[Particle], order: str = "classic",
                   robot_ids: dict[int, str] | None = None) -> list[tuple[str, bytes]]:
    """One step as (name, bytes) pairs, so that a server can filter them per client. `robot_ids` maps a robot's
    particle id to its name: a $ROBOTID follows that particle."""
    robot_ids = robot_ids or {}
    out = [("STEP_START", sentence("STEP_START")), ("FRAMENUMBER", sentence("FRAMENUMBER", int(frame_number)))]
    for particle in particles:
        out.append(("PARTICLE", particle_sentence(particle, order)))
        if particle.id in robot_ids:
            out.append(("ROBOTID", record_sentence("ROBOTID", particle_id=int(particle.id),
                                                   robot_id=robot_ids[particle.id])))
    out.append(("STEP_STOP", sentence("STEP_STOP")))
    return out


# --- parsing ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Sentence:
    name: str
    fields: tuple[str, ...]
    checksummed: bool = True

    def as_dict(self) -> dict[str, str | tuple[str, ...]]:
        """The named fields of a PoulBot sentence (SENTENCE_FIELDS); trailing extra fields under 'extra'."""
        names = SENTENCE_FIELDS.get(self.name)
        if names is None:
            raise KeyError(f"${self.name} has no named fields (PoulBot sentences: {', '.join(SENTENCE_FIELDS)})")
        if len(self.fields) < len(names):
            raise ValueError(f"${self.name} has {len(self.fields)} fields, needs {len(names)}")
        values: dict[str, str | tuple[str, ...]] = dict(zip(names, self.fields))
        values["extra"] = self.fields[len(names):]
        return values


@dataclass(frozen=True)
class Rejected:
    """A line the parser refused: `code` is one of ERROR_CODES, `detail` says what was wrong."""

    code: str
    detail: str


@dataclass
class ParserCounts:
    sentences: int = 0
    without_checksum: int = 0
    bad_checksum: int = 0
    malformed: int = 0
    too_long: int = 0

    @property
    def dropped(self) -> int:
        return self.bad_checksum + self.malformed + self.too_long


def parse_line(line: bytes) -> Sentence | Rejected:
    """One line (without its line end)."""
    line = line.strip()
    if not line.startswith(b"$"):
        return Rejected("malformed", "a sentence starts with a dollar sign")
    body, star, tail = line[1:].partition(b"*")
    checksummed = bool(star)
    if checksummed:
        if len(tail) != 2 or not all(c in b"0123456789ABCDEFabcdef" for c in tail):
            return Rejected("malformed", "the checksum star must be followed by exactly two hex digits")
        if int(tail, 16) != checksum(body):
            return Rejected("bad_checksum", f"checksum {tail.decode()} != {checksum(body):02X}")
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError:
        return Rejected("malformed", "not UTF-8 text")
    name, *fields = text.split(",")
    if not _NAME.match(name):
        return Rejected("malformed", "the name must be letters and digits and underscores")
    bad = _CONTROL_CHARACTER.search(text)
    if bad:
        return Rejected("malformed", f"control character {ord(bad.group()):#04x} in a field: send printable text")
    return Sentence(name, tuple(fields), checksummed)


@dataclass
class SentenceParser:
    """Bytes in (any chunking, LF or CRLF line ends), checked sentences out. A line longer than max_line_bytes is
    dropped whole without being buffered."""

    max_line_bytes: int = MAX_LINE_BYTES
    counts: ParserCounts = field(default_factory=ParserCounts)

    def __post_init__(self) -> None:
        self._buffer = bytearray()
        self._skipping = False  # inside an over-long line: drop until its end

    def feed(self, data: bytes) -> list[Sentence]:
        return [item for item in self.feed_items(data) if isinstance(item, Sentence)]

    def feed_items(self, data: bytes) -> list[Sentence | Rejected]:
        items: list[Sentence | Rejected] = []
        self._buffer += data
        while True:
            end = self._buffer.find(b"\n")
            if end < 0:
                if len(self._buffer) > self.max_line_bytes:
                    self._buffer.clear()
                    if not self._skipping:
                        self._skipping = True
                        items.append(self._count(Rejected("line_too_long",
                                                          f"lines are at most {self.max_line_bytes} bytes")))
                return items
            line = bytes(self._buffer[:end])
            del self._buffer[:end + 1]
            if self._skipping:
                self._skipping = False
                continue
            if len(line) > self.max_line_bytes:
                items.append(self._count(Rejected("line_too_long", f"lines are at most {self.max_line_bytes} bytes")))
            elif line.strip():
                items.append(self._count(parse_line(line)))

    def _count(self, item: Sentence | Rejected) -> Sentence | Rejected:
        c = self.counts
        if isinstance(item, Sentence):
            c.sentences += 1
            c.without_checksum += not item.checksummed
        elif item.code == "bad_checksum":
            c.bad_checksum += 1
        elif item.code == "line_too_long":
            c.too_long += 1
        else:
            c.malformed += 1
        return item


def parse_particle(s: Sentence, order: str = "classic") -> Particle:
    """A $PARTICLE sentence; ValueError if it has too few fields or a field is not a number. Extra trailing
    fields are ignored, as SwisTrack's clients do."""
    if s.name != "PARTICLE":
        raise ValueError(f"${s.name} is not a $PARTICLE")
    needed = {"classic": 6, "4.2": 8}.get(order)
    if needed is None:
        raise ValueError(f"field order {order!r}: use one of {', '.join(FIELD_ORDERS)}")
    if len(s.fields) < needed:
        raise ValueError(f"$PARTICLE has {len(s.fields)} fields, the {order} order has {needed}")
    f = s.fields
    if order == "classic":
        return Particle(int(f[0]), float(f[1]), float(f[2]), float(f[3]), float(f[4]), float(f[5]))
    return Particle(int(f[0]), float(f[1]), float(f[2]), orientation_rad=float(f[6]), x_m=float(f[3]),
                    y_m=float(f[4]), area_m2=float(f[5]), compactness=float(f[7]))


@dataclass
class Step:
    frame_number: int | None
    particles: list[Particle]
    robot_ids: dict[int, str]  # particle id -> robot name ($ROBOTID)


@dataclass
class StepReader:
    """Sentences in, complete steps out ($STEP_START ... $STEP_STOP). Sentences outside a step are kept in
    `others`, bad particles and truncated steps are dropped and counted."""

    order: str = "classic"
    bad_particles: int = 0
    incomplete_steps: int = 0
    others: list[Sentence] = field(default_factory=list)
    keep_others: bool = True

    def __post_init__(self) -> None:
        if self.order not in FIELD_ORDERS:
            raise ValueError(f"field order {self.order!r}: use one of {', '.join(FIELD_ORDERS)}")
        self._step: Step | None = None

    def feed(self, sentences: Iterable[Sentence]) -> list[Step]:
        steps = []
        for s in sentences:
            if s.name == "STEP_START":
                if self._step is not None:
                    self.incomplete_steps += 1
                self._step = Step(None, [], {})
            elif self._step is None:
                if self.keep_others:
                    self.others.append(s)
            elif s.name == "FRAMENUMBER":
                try:
                    self._step.frame_number = int(s.fields[0])
                except (IndexError, ValueError):
                    pass  # the step stays without a frame number
            elif s.name == "PARTICLE":
                try:
                    self._step.particles.append(parse_particle(s, self.order))
                except ValueError:
                    self.bad_particles += 1
            elif s.name == "ROBOTID" and len(s.fields) >= 2 and s.fields[0].lstrip("-").isdigit():
                self._step.robot_ids[int(s.fields[0])] = s.fields[1]
            elif s.name == "STEP_STOP":
                steps.append(self._step)
                self._step = None
            elif self.keep_others:
                self.others.append(s)
        return steps


def read_steps(chunks: Iterable[bytes], order: str = "classic",
               parser: SentenceParser | None = None) -> Iterator[Step]:
    """Steps from a stream of byte chunks (a file read in blocks, a socket's recv)."""
    parser = parser or SentenceParser()
    reader = StepReader(order, keep_others=False)
    for chunk in chunks:
        yield from reader.feed(parser.feed(chunk))
