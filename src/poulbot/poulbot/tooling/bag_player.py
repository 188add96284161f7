"""`poulbot bag play` on rclpy: publishes the recorded serialized messages on their topics with the original
timing (relative to the receive times, scaled by --rate) and the recorded publishers' QoS, and /clock when
asked, so that nodes with use_sim_time run on the recording's time."""
from __future__ import annotations

import signal
import sys
import time
from dataclasses import dataclass

from poulbot.bag.player import PlaybackClock, select_topics
from poulbot.bag.qos_profiles import playback_qos
from poulbot.bag.reading import open_bag
from poulbot.bag.writer import BagError
from poulbot.tooling.bag_recorder import message_class
from poulbot.tooling.qos import bag_profile
from poulbot.tooling.ros_context import private_node, wait_for_all_acked
from poulbot.tooling.stamps import stamp_from_ns


@dataclass
class PlayOptions:
    path: str
    rate: float = 1.0
    loop: bool = False
    topics: list[str] | None = None
    clock_hz: float = 0.0  # 0: no /clock
    delay_s: float = 0.0
    wait_for_subscribers_s: float = 0.0


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _clock_message(nanoseconds: int):
    from rosgraph_msgs.msg import Clock

    return Clock(clock=stamp_from_ns(nanoseconds))


def _message_classes(path, topics: list[str], connections) -> dict[str, type]:
    """Each played topic's installed message class; a type that is not installed is a BagError."""
    classes = {}
    for topic in topics:
        msgtype = next(c.msgtype for c in connections if c.topic == topic)
        try:
            classes[topic] = message_class(msgtype)
        except (ImportError, AttributeError, ValueError) as error:
            raise BagError(f"{path}: topic {topic} has type {msgtype!r:.80}, which is not installed here "
                           f"({type(error).__name__}: {error}): build the package that defines it and source env.sh, "
                           f"or leave the topic out with --topics") from None
    return classes


def play(options: PlayOptions) -> int:
    if not options.rate > 0:
        raise BagError(f"--rate {options.rate:g}: must be > 0")
    if options.clock_hz < 0:
        raise BagError(f"--clock {options.clock_hz:g}: the /clock rate must be > 0 Hz")
    bag = open_bag(options.path)
    path = bag.path
    with bag as reader:
        topics = select_topics(sorted(reader.topics), options.topics)
        connections = [c for c in reader.connections if c.topic in topics]
        classes = _message_classes(path, topics, connections)
        return _play(options, reader, path, topics, connections, classes)


def _play(options: PlayOptions, reader, path, topics, connections, classes) -> int:
    stop = {"requested": False}

    def request_stop(signum, _frame):
        stop["requested"] = True

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    ros = private_node("poulbot_bag_player", with_executor=False)
    node = ros.node
    played = 0
    try:
        publishers = {}
        for topic in topics:
            conns = [c for c in connections if c.topic == topic]
            offered = [q for c in conns for q in getattr(c.ext, "offered_qos_profiles", [])]
            publishers[topic] = node.create_publisher(classes[topic], topic, bag_profile(playback_qos(offered)))
        clock_pub = node.create_publisher(message_class("rosgraph_msgs/msg/Clock"), "/clock", 10) \
            if options.clock_hz else None
        _wait_for_subscribers(publishers, options.wait_for_subscribers_s, stop)
        start_ns = reader.start_time
        clock_period = 1.0 / options.clock_hz if options.clock_hz else 0.0  # used only with clock_pub
        _log(f"[play] {path}: {sum(reader.topics[t].msgcount for t in topics)} messages on {len(topics)} "
             f"topics, {reader.duration / 1e9:.3f} s at rate {options.rate:g}")
        while not stop["requested"]:
            clock = PlaybackClock(start_ns, time.monotonic() + options.delay_s, options.rate)
            next_tick = [clock.wall_start_s]

            # Bound as defaults: called only in this iteration, the binding says so to the reader (and ruff).
            def wait_until(due: float, clock: PlaybackClock = clock, next_tick: list[float] = next_tick) -> None:
                while not stop["requested"]:
                    now = time.monotonic()
                    if clock_pub is not None and next_tick[0] <= min(now, due):
                        clock_pub.publish(_clock_message(clock.bag_time_ns(max(now, clock.wall_start_s))))
                        next_tick[0] += clock_period
                        continue
                    wake = min(due, next_tick[0]) if clock_pub is not None else due
                    if wake <= now:
                        return
                    time.sleep(min(wake - now, 0.1))

            try:
                for connection, timestamp, data in reader.messages(connections=connections):
                    wait_until(clock.due(timestamp))
                    if stop["requested"]:
                        break
                    publishers[connection.topic].publish(bytes(data))
                    played += 1
            except BagError:
                _wait_for_acknowledgements(publishers.values())  # what was played before the damage arrives whole
                _log(f"[play] published {played} messages before the damage")
                raise
            if not options.loop:
                break
        _wait_for_acknowledgements(publishers.values())
    finally:
        ros.close()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    _log(f"[play] published {played} messages")
    return 0


def _wait_for_acknowledgements(publishers, timeout_s: float = 3.0) -> None:
    """Reliable subscribers get the last messages too: they may still be in flight when playback ends."""
    wait_for_all_acked(publishers, timeout_s)


def _wait_for_subscribers(publishers: dict, timeout_s: float, stop: dict) -> None:
    if timeout_s <= 0:
        return
    deadline = time.monotonic() + timeout_s
    while not stop["requested"]:
        waiting = [t for t, p in publishers.items() if p.get_subscription_count() == 0]
        if not waiting:
            return
        if time.monotonic() > deadline:
            _log(f"[play] no subscriber after {timeout_s:g} s on {', '.join(waiting)}: playing anyway")
            return
        time.sleep(0.02)
