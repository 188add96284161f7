"""`poulbot bag play` on rclpy: publishes the recorded serialized messages on their topics (or --remap'ed names)
with the original timing (relative to the receive times, scaled by --rate) and the recorded publishers' QoS.

One clock: with --clock, /clock carries the recording's time. A bag that holds /clock (a simulator's) has its
recorded /clock played, and the player publishes none of its own; a bag without one gets the player's, at the
given rate, from the recorded receive times. Never both, so a node on sim time never sees time jump back.

On a terminal, keys pause, step and change the rate (bag.player.KEYS) and a progress line is rewritten in place;
elsewhere the progress is printed every PROGRESS_PERIOD_S."""
from __future__ import annotations

import itertools
import os
import select
import signal
import sys
import threading
import time
from dataclasses import dataclass, field

from poulbot.bag import player as schedule
from poulbot.bag.player import CLOCK_TOPIC, PlaybackClock
from poulbot.bag.qos_profiles import playback_qos
from poulbot.bag.reading import open_bag
from poulbot.bag.writer import BagError
from poulbot.tooling.bag_recorder import message_class
from poulbot.tooling.qos import bag_profile
from poulbot.tooling.ros_context import PrivateNode, private_node, wait_for_all_acked
from poulbot.tooling.stamps import stamp_from_ns

PROGRESS_PERIOD_S = 10.0  # when stderr is not a terminal
TERMINAL_PROGRESS_PERIOD_S = 0.25
MAX_SLEEP_S = 0.05  # the longest the player sleeps without looking at keys and signals


@dataclass
class PlayOptions:
    path: str
    rate: float = 1.0
    loop: bool = False
    topics: list[str] | None = None
    clock_hz: float = 0.0  # 0: no /clock
    delay_s: float = 0.0
    wait_for_subscribers_s: float = 0.0
    exclude: str | None = None
    remaps: list[str] = field(default_factory=list)
    start_offset_s: float = 0.0
    start_paused: bool = False
    keyboard: bool | None = None  # None: when stdin is a terminal
    progress: bool = True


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


def _played_topics(options: PlayOptions, recorded: list[str]) -> tuple[list[str], bool]:
    """The topics to play and whether the player publishes its own /clock (the recording's /clock wins)."""
    topics = schedule.select_topics(recorded, options.topics, options.exclude)
    if options.clock_hz and CLOCK_TOPIC in recorded:
        if CLOCK_TOPIC not in topics:
            topics.append(CLOCK_TOPIC)
        _log(f"[play] --clock: the bag holds {CLOCK_TOPIC}; playing the recorded one (the player publishes none)")
        return topics, False
    if options.clock_hz:
        return [t for t in topics if t != CLOCK_TOPIC], True
    return topics, False


def play(options: PlayOptions) -> int:
    if not options.rate > 0:
        raise BagError(f"--rate {options.rate:g}: must be > 0")
    if options.clock_hz < 0:
        raise BagError(f"--clock {options.clock_hz:g}: the /clock rate must be > 0 Hz")
    if options.start_offset_s < 0:
        raise BagError(f"--start-offset {options.start_offset_s:g}: must be >= 0 s")
    remaps = schedule.parse_remaps(options.remaps)
    node = _NodeStarter()
    node.start()
    try:
        bag = open_bag(options.path, installed_types=False)  # checked with its own definitions: a faster start
        path = bag.path
        with bag as reader:
            topics, own_clock = _played_topics(options, sorted(reader.topics))
            if not topics:
                raise BagError(f"{path}: no topic left to play (--topics / --exclude leave none)")
            connections = [c for c in reader.connections if c.topic in topics]
            classes = _message_classes(path, topics, connections)
            return Player(options, reader, path, topics, connections, classes, remaps, own_clock).run(node.result())
    finally:
        node.close()


class _NodeStarter(threading.Thread):
    """The player's rclpy context and node, made while the main thread opens the bag (a faster start)."""

    def __init__(self) -> None:
        super().__init__(name="poulbot_bag_player_node", daemon=True)
        self.ros: PrivateNode | None = None
        self.error: BaseException | None = None
        self.argv = sys.argv

    def start(self) -> None:
        sys.argv = sys.argv[:1]  # rclpy.init reads sys.argv: --remap's FROM:=TO are not rcl's remap rules
        super().start()

    def run(self) -> None:
        try:
            self.ros = private_node("poulbot_bag_player", with_executor=False)
        except BaseException as error:  # noqa: BLE001 - handed to the main thread by result()
            self.error = error

    def result(self) -> PrivateNode | None:
        self.join()
        sys.argv = self.argv
        if self.error is not None:
            raise self.error
        return self.ros

    def close(self) -> None:
        """Shut the context down (also when the bag could not be opened and the node was never used)."""
        try:
            ros = self.result()
        except BaseException:  # noqa: BLE001 - a failed start has nothing to close; its error was raised or moot
            return
        if ros is not None:
            ros.close()


def _foreground_terminal() -> bool:
    """stdin is a terminal, and not the controlling terminal of a background job (`... &` from a shell: changing
    its mode would stop the job with SIGTTOU)."""
    if sys.stdin is None or not sys.stdin.isatty():
        return False
    try:
        return os.tcgetpgrp(sys.stdin.fileno()) == os.getpgrp()
    except OSError:  # a terminal that is not this process's controlling terminal: no job control applies
        return True


class _Keys:
    """Keys typed on the terminal (cbreak mode while playing, restored after); nothing when not a terminal."""

    def __init__(self, enabled: bool | None):
        self.fd = sys.stdin.fileno() if enabled is not False and _foreground_terminal() else None
        self._saved: list | None = None  # the terminal's attributes, restored on exit

    def __enter__(self) -> "_Keys":
        if self.fd is not None:
            import termios
            import tty

            self._saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)
        return self

    def __exit__(self, *_exc) -> None:
        if self.fd is not None and self._saved is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)

    def wait(self, seconds: float) -> list[str]:
        """Sleep up to `seconds`, or less when a key is typed; the commands typed."""
        if self.fd is None:
            time.sleep(max(seconds, 0.0))
            return []
        ready, _w, _x = select.select([self.fd], [], [], max(seconds, 0.0))
        return schedule.key_commands(os.read(self.fd, 64)) if ready else []


class Player:
    def __init__(self, options: PlayOptions, reader, path, topics, connections, classes, remaps, own_clock: bool):
        self.options, self.reader, self.path = options, reader, path
        self.topics, self.connections, self.classes = topics, connections, classes
        self.remaps, self.own_clock = remaps, own_clock
        self.stop = False
        self.played = 0
        self.progress_on_terminal = sys.stderr.isatty()
        self.next_progress = 0.0
        self.bag_start_ns = reader.start_time + int(options.start_offset_s * 1e9)
        self.duration_ns = max(reader.end_time - self.bag_start_ns, 0)

    def _request_stop(self, _signum, _frame) -> None:
        self.stop = True

    def run(self, ros) -> int:
        """Play with the open rclpy node `ros` (closed by the caller)."""
        previous = {s: signal.signal(s, self._request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self._publishers(ros.node)
            self._wait_for_subscribers()
            with _Keys(self.options.keyboard) as keys:
                self.keys = keys
                self._announce()
                while not self.stop:
                    self._one_pass()
                    if not self.options.loop:
                        break
            self._end_progress()
            wait_for_all_acked(self.publishers.values(), 3.0)  # reliable subscribers get the last messages too
        except BagError:
            self._end_progress()
            wait_for_all_acked(self.publishers.values(), 3.0)  # what was played before the damage arrives whole
            _log(f"[play] published {self.played} messages before the damage")
            raise
        finally:
            for signum, handler in previous.items():
                signal.signal(signum, handler)
        _log(f"[play] published {self.played} messages")
        return 0

    def _publishers(self, node) -> None:
        self.publishers = {}
        for topic in self.topics:
            offered = [q for c in self.connections if c.topic == topic
                       for q in getattr(c.ext, "offered_qos_profiles", [])]
            name = self.remaps.get(topic, topic)
            profile = bag_profile(playback_qos(offered))
            self.publishers[topic] = node.create_publisher(self.classes[topic], name, profile)
        unused = sorted(set(self.remaps) - set(self.topics))
        if unused:
            _log(f"[play] warning: --remap {', '.join(unused)}: not a played topic of the bag")
        self.clock_publisher = node.create_publisher(message_class("rosgraph_msgs/msg/Clock"), CLOCK_TOPIC, 10) \
            if self.own_clock else None

    def _wait_for_subscribers(self) -> None:
        timeout_s = self.options.wait_for_subscribers_s
        if timeout_s <= 0:
            return
        deadline = time.monotonic() + timeout_s
        while not self.stop:
            waiting = [t for t, p in self.publishers.items() if p.get_subscription_count() == 0]
            if not waiting:
                return
            if time.monotonic() > deadline:
                _log(f"[play] no subscriber after {timeout_s:g} s on {', '.join(waiting)}: playing anyway")
                return
            time.sleep(0.02)

    def _announce(self) -> None:
        count = sum(self.reader.topics[t].msgcount for t in self.topics)
        renamed = "".join(f", {a} as {b}" for a, b in self.remaps.items() if a in self.topics)
        offset = f" from {self.options.start_offset_s:g} s" if self.options.start_offset_s else ""
        _log(f"[play] {self.path}: {count} messages on {len(self.topics)} topics, {self.reader.duration / 1e9:.3f} s"
             f"{offset} at rate {self.options.rate:g}{renamed}")
        if self.keys.fd is not None:
            _log(f"[play] keys: {schedule.KEY_HELP}" + (" (paused: space starts)" if self.options.start_paused else ""))

    def _one_pass(self) -> None:
        self.reader.prepare({c.msgtype for c in self.connections})
        messages = self.reader.messages(connections=self.connections, start=self.bag_start_ns)
        first = next(messages, None)  # read (and checked) before the clock starts: it is due at once
        clock = PlaybackClock(self.bag_start_ns, time.monotonic() + self.options.delay_s, self.options.rate,
                              paused=self.options.start_paused)
        self.next_tick = clock.wall_start_s
        pending = [first] if first is not None else []
        for connection, timestamp, data in itertools.chain(pending, messages):
            stepped = self._wait_until(clock, timestamp)
            if self.stop:
                return
            if stepped:
                clock.step_to(timestamp)
            self.publishers[connection.topic].publish(bytes(data))
            self.played += 1
        self._show_progress(clock, force=True)

    def _wait_until(self, clock: PlaybackClock, timestamp: int) -> bool:
        """Publish /clock and the progress and read keys until the message stamped `timestamp` is due; True when
        a step (while paused) asked for it."""
        period = 1.0 / self.options.clock_hz if self.options.clock_hz else 0.0
        while not self.stop:
            now = time.monotonic()
            due = clock.due(timestamp)
            if self.clock_publisher is not None and self.next_tick <= min(now, due) and not clock.paused:
                self.clock_publisher.publish(_clock_message(clock.bag_time_ns(max(now, clock.wall_start_s))))
                self.next_tick = max(self.next_tick + period, now - period)  # no burst after a pause
                continue
            self._show_progress(clock)
            if due <= now:
                return False
            wake = min(due, self.next_tick) if self.clock_publisher is not None and not clock.paused else due
            for command in self.keys.wait(min(wake - now, MAX_SLEEP_S)):
                if schedule.apply_command(clock, command, time.monotonic()):
                    return True
                self.next_tick = time.monotonic()
                self._show_progress(clock, force=True)
        return False

    def _show_progress(self, clock: PlaybackClock, force: bool = False) -> None:
        if not self.options.progress:
            return
        now = time.monotonic()
        if now < self.next_progress and not force:
            return
        line = schedule.progress_line(clock.bag_time_ns(now), self.bag_start_ns, self.duration_ns, clock, self.played)
        if self.progress_on_terminal:
            print(f"\r\x1b[K{line}", end="", file=sys.stderr, flush=True)
            self.next_progress = now + TERMINAL_PROGRESS_PERIOD_S
        elif now >= self.next_progress:
            _log(line)
            self.next_progress = now + PROGRESS_PERIOD_S

    def _end_progress(self) -> None:
        if self.options.progress and self.progress_on_terminal:
            print(file=sys.stderr, flush=True)
