"""`poulbot bag record` on rclpy: finds topics and their types in the live graph, subscribes to each with a QoS
that connects to all its publishers, takes serialized messages (raw=True: no deserialization) with their
receive time (with use_sim_time: the node's /clock time at reception), and writes them with SplitBagWriter.
SIGINT and SIGTERM close the bag; see writer.py for SIGKILL. The status line is rewritten in place on a terminal
and printed every NON_TERMINAL_STATUS_S otherwise (with the counts per topic)."""
from __future__ import annotations

import importlib
import shutil
import signal
import sys
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from poulbot.bag.qos_profiles import matching_qos, offered_qos
from poulbot.bag.recorder import TopicSelection, status_line
from poulbot.bag.typestore import UnknownTypeError
from poulbot.bag.writer import BagError, Compression, SplitBagWriter
from poulbot.tooling.qos import bag_profile
from poulbot.tooling.ros_context import private_node

if TYPE_CHECKING:
    from rclpy.subscription import Subscription

DISCOVERY_PERIOD_S = 0.25
FLUSH_CHECK_PERIOD_S = 0.1
DRAIN_QUIET_S = 0.2  # on stop, keep taking messages until none arrived for this long (at most DRAIN_MAX_S)
DRAIN_MAX_S = 2.0
TERMINAL_STATUS_S = 1.0
NON_TERMINAL_STATUS_S = 10.0


@dataclass
class RecordOptions:
    output: str
    selection: TopicSelection
    storage: str = "mcap"
    max_bag_duration_s: float = 0.0
    flush_interval_s: float = 1.0
    status_interval_s: float | None = None  # None: TERMINAL_STATUS_S on a terminal, else NON_TERMINAL_STATUS_S
    max_bag_size_bytes: int = 0
    compression: Compression | None = None
    use_sim_time: bool = False


def message_class(msgtype: str):
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def type_hash_string(type_hash) -> str:
    """RIHS01_<hex> of an rclpy TypeHash (what TopicEndpointInfo.topic_type_hash reports)."""
    return f"RIHS{type_hash.version:02d}_{bytes(type_hash.value).hex()}"


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


class Recorder:
    def __init__(self, options: RecordOptions, node, writer: SplitBagWriter):
        self.options = options
        self.node = node
        self.writer = writer
        self.subscriptions: dict[str, Subscription] = {}  # topic -> its subscription
        self.refused: set[str] = set()  # topics that cannot be recorded (reported once)
        self.received = 0  # callbacks so far, to know when a drain is over
        self.before_clock = 0  # messages dropped under use_sim_time before /clock ran (no time to stamp them)
        self.started = time.monotonic()
        self.on_terminal = sys.stderr.isatty()

    def discover(self) -> None:
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subscriptions or topic in self.refused or not self.options.selection.wants(topic):
                continue
            publishers = self.node.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: nothing to record, and no QoS to match yet
            msgtype = types[0]
            if len(types) > 1:
                _log(f"[record] {topic} has several types ({', '.join(types)}): recording {msgtype} only")
            try:
                cls = message_class(msgtype)
                offered = [offered_qos(p.qos_profile) for p in publishers if p.topic_type == msgtype]
                record = self.writer.add_topic(topic, msgtype, offered)
            except (ImportError, AttributeError, ValueError, UnknownTypeError) as error:
                self.refused.add(topic)
                _log(f"[record] cannot record {topic} ({msgtype}): {error}")
                continue
            for publisher in publishers:
                if publisher.topic_type != msgtype or publisher.topic_type_hash.version <= 0:
                    continue  # another type, or an rmw that does not report type hashes
                if type_hash_string(publisher.topic_type_hash) != record.type_hash:
                    _log(f"[record] warning: {topic}: publisher {publisher.node_name} has type hash "
                         f"{type_hash_string(publisher.topic_type_hash)}, the bag's definition {record.type_hash} "
                         f"(the publisher's {msgtype} differs from the installed one)")
            qos = matching_qos(offered)
            self.subscriptions[topic] = self.node.create_subscription(
                cls, topic, self._callback(record), bag_profile(qos), raw=True)
            _log(f"[record] subscribed to {topic} ({msgtype}, {qos.reliability.name.lower()}, "
                 f"{qos.durability.name.lower()})")

    def _callback(self, record):
        write = self.writer.write
        clock = self.node.get_clock() if self.options.use_sim_time else None

        def on_message(data: bytes, info) -> None:
            self.received += 1
            if clock is not None:
                stamp = clock.now().nanoseconds
                if stamp <= 0:
                    self.before_clock += 1
                    return
            else:
                stamp = info.get("received_timestamp", 0) or time.time_ns()
            write(record, stamp, data)

        return on_message

    def status(self, final: bool = False) -> None:
        records = list(self.writer.topics.values())
        elapsed = time.monotonic() - self.started
        files = len(self.writer.closed_files) + (0 if final else 1)
        if self.on_terminal and not final:
            width = shutil.get_terminal_size((120, 24)).columns
            line = status_line(elapsed, records, per_topic=False, files=files)
            print(f"\r\x1b[K{line[:width - 1]}", end="", file=sys.stderr, flush=True)
            return
        if self.on_terminal:
            print(file=sys.stderr)
        _log(status_line(elapsed, records, files=files))


def record(options: RecordOptions) -> int:
    writer = SplitBagWriter(options.output, options.storage, options.max_bag_duration_s, options.flush_interval_s,
                            max_size_bytes=options.max_bag_size_bytes, compression=options.compression)
    stop = {"requested": False}

    def request_stop(signum, _frame):
        stop["requested"] = True

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    ros = private_node("poulbot_bag_recorder")
    if options.use_sim_time:
        from rclpy.parameter import Parameter

        ros.node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])
    recorder = Recorder(options, ros.node, writer)
    failure = None
    try:
        try:
            _spin(options, ros.executor, ros.node, writer, recorder, stop)
        except BagError as error:  # a full disk: the recording stops, what is on disk is kept
            failure = error
    finally:
        writer.close()
        ros.close()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    recorder.status(final=True)
    if recorder.before_clock:
        _log(f"[record] --use-sim-time: {recorder.before_clock} messages arrived before /clock ran and are not "
             f"in the bag (nothing to stamp them with)")
    files = ", ".join(p.name for p in writer.file_paths)
    total = sum(r.messages for r in writer.topics.values())
    if failure is not None:
        raise failure
    _log(f"[record] closed {writer.path}: {total} messages on {len(writer.topics)} topics in {files}")
    missing = options.selection.never_seen(set(writer.topics))
    if missing:
        _log(f"poulbot bag record: error: never saw a publisher of {', '.join(missing)} (check the names with "
             f"`poulbot topic list`); the bag holds the other topics")
        return 1
    return 0


def _spin(options: RecordOptions, executor, node, writer: SplitBagWriter, recorder: Recorder, stop: dict) -> None:
    from rclpy.clock import Clock, ClockType

    recorder.discover()
    # The recorder's timers run on the steady clock, also under use_sim_time: a paused simulator still gets
    # its discovery, flushes and status.
    steady = Clock(clock_type=ClockType.STEADY_TIME)
    node.create_timer(DISCOVERY_PERIOD_S, recorder.discover, clock=steady)
    node.create_timer(FLUSH_CHECK_PERIOD_S, writer.flush_due, clock=steady)
    interval = options.status_interval_s
    if interval is None:
        interval = TERMINAL_STATUS_S if recorder.on_terminal else NON_TERMINAL_STATUS_S
    if interval > 0:
        node.create_timer(interval, recorder.status, clock=steady)
    compression = options.compression.mode if options.compression else "none"
    _log(f"[record] recording to {writer.path} ({options.storage}"
         f"{', ' + compression + ' compression' if compression != 'none' else ''}"
         f"{', on /clock time' if options.use_sim_time else ''}); Ctrl-C to stop")
    while not stop["requested"]:
        executor.spin_once(timeout_sec=0.1)
    # Messages already delivered to our readers are part of the recording: take them before closing.
    deadline = time.monotonic() + DRAIN_MAX_S
    quiet_since, last = time.monotonic(), recorder.received
    while time.monotonic() < deadline and time.monotonic() - quiet_since < DRAIN_QUIET_S:
        executor.spin_once(timeout_sec=0.02)
        if recorder.received != last:
            quiet_since, last = time.monotonic(), recorder.received
