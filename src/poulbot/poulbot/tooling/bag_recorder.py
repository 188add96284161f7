"""`poulbot bag record` on rclpy: finds topics and their types in the live graph, subscribes to each with a QoS
that connects to all its publishers, takes serialized messages (raw=True: no deserialization) with their
receive time, and writes them with SplitBagWriter. SIGINT and SIGTERM close the bag; see writer.py for SIGKILL."""
from __future__ import annotations

import importlib
import signal
import sys
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from poulbot.bag.qos_profiles import matching_qos, offered_qos
from poulbot.bag.recorder import TopicSelection, status_line
from poulbot.bag.typestore import UnknownTypeError
from poulbot.bag.writer import BagError, SplitBagWriter
from poulbot.tooling.qos import bag_profile
from poulbot.tooling.ros_context import private_node

if TYPE_CHECKING:
    from rclpy.subscription import Subscription

DISCOVERY_PERIOD_S = 0.25
FLUSH_CHECK_PERIOD_S = 0.1
DRAIN_QUIET_S = 0.2  # on stop, keep taking messages until none arrived for this long (at most DRAIN_MAX_S)
DRAIN_MAX_S = 2.0


@dataclass
class RecordOptions:
    output: str
    selection: TopicSelection
    storage: str = "mcap"
    max_bag_duration_s: float = 0.0
    flush_interval_s: float = 1.0
    status_interval_s: float = 1.0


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
        self.started = time.monotonic()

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

        def on_message(data: bytes, info) -> None:
            self.received += 1
            stamp = info.get("received_timestamp", 0) or time.time_ns()
            write(record, stamp, data)

        return on_message

    def status(self) -> None:
        _log(status_line(time.monotonic() - self.started, list(self.writer.topics.values())))


def record(options: RecordOptions) -> int:
    writer = SplitBagWriter(options.output, options.storage, options.max_bag_duration_s, options.flush_interval_s)
    stop = {"requested": False}

    def request_stop(signum, _frame):
        stop["requested"] = True

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    ros = private_node("poulbot_bag_recorder")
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
    recorder.status()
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
    recorder.discover()
    node.create_timer(DISCOVERY_PERIOD_S, recorder.discover)
    node.create_timer(FLUSH_CHECK_PERIOD_S, writer.flush_due)
    if options.status_interval_s > 0:
        node.create_timer(options.status_interval_s, recorder.status)
    _log(f"[record] recording to {writer.path} ({options.storage}); Ctrl-C to stop")
    while not stop["requested"]:
        executor.spin_once(timeout_sec=0.1)
    # Messages already delivered to our readers are part of the recording: take them before closing.
    deadline = time.monotonic() + DRAIN_MAX_S
    quiet_since, last = time.monotonic(), recorder.received
    while time.monotonic() < deadline and time.monotonic() - quiet_since < DRAIN_QUIET_S:
        executor.spin_once(timeout_sec=0.02)
        if recorder.received != last:
            quiet_since, last = time.monotonic(), recorder.received
