"""The serial link to one robot: a pyserial port (`serial.serial_for_url`: a Bluetooth serial device such as
/dev/rfcomm0, or `socket://host:port` for a TCP peer) read by a background thread that decodes ASEBA messages,
and reopened with exponential back-off whenever it fails or falls silent.

The owner writes with `send` from its own thread and collects what happened with `poll()`: decoded messages
and link state changes, in order. Nothing here blocks the owner for longer than one write.

The link thread is not an rclpy callback (node_runner's guard does not cover it): an unexpected exception in it
(a bug: the decoder is fuzzed not to raise) is caught, counted in `thread_errors` by kind with its traceback
kept in `last_thread_error`, and reported as a lost link, so the thread reconnects instead of dying silently.
"""
from __future__ import annotations

import enum
import queue
import re
import threading
import time
import traceback
from dataclasses import dataclass, field
from typing import Callable

import serial

from poulbot.robot.aseba_codec import Message
from poulbot.robot.aseba_stream import FrameRules, StreamDecoder, StreamStats
from poulbot.tooling.refusals import RefusalCounter


class LinkState(enum.Enum):
    CONNECTING = "connecting"  # before the first attempt has finished
    CONNECTED = "connected"
    LOST = "lost"  # not connected; the next attempt is `retry_in_s` away


@dataclass(frozen=True)
class LinkStatus:
    state: LinkState
    attempt: int = 0  # failed attempts since the last connection
    retry_in_s: float = 0.0
    reason: str = ""


@dataclass
class Backoff:
    """Exponential back-off: initial_s, then doubling up to max_s; reset after a successful connection."""

    initial_s: float = 0.2
    max_s: float = 5.0
    _next_s: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        if not 0 < self.initial_s <= self.max_s:
            raise ValueError(f"back-off needs 0 < initial ({self.initial_s}) <= max ({self.max_s})")
        self.reset()

    def reset(self) -> None:
        self._next_s = self.initial_s

    def next_delay(self) -> float:
        delay = min(self._next_s, self.max_s)  # (max_s may have been lowered since)
        self._next_s = min(delay * 2.0, self.max_s)
        return delay


_SOCKET_URL = re.compile(r"^socket://[^:/?]+:(\d+)(\?.*)?$")


def check_port_url(url: str) -> None:
    """Refuse, before any connection attempt, a URL pyserial cannot handle (ValueError saying what works)."""
    if url.startswith("socket://"):
        match = _SOCKET_URL.match(url)
        if not match or not 0 < int(match.group(1)) < 65536:
            raise ValueError(f"port URL '{url}' must look like socket://HOST:PORT with PORT in 1..65535")
        return
    if not url:
        raise ValueError("port URL is empty: give a serial device (e.g. /dev/rfcomm0) or socket://HOST:PORT")
    try:
        serial.serial_for_url(url, do_not_open=True)
    except (ValueError, serial.SerialException) as error:
        raise ValueError(f"port URL '{url}' is not usable by pyserial: {error}") from None


@dataclass
class LinkEvent:
    message: Message | None = None
    status: LinkStatus | None = None


class AsebaLink:
    def __init__(self, url: str, rules: FrameRules | None = None, backoff: Backoff | None = None,
                 baudrate: int = 115200, silence_timeout_s: float = 0.0, read_timeout_s: float = 0.02,
                 on_connected: Callable[["AsebaLink"], None] | None = None):
        """`silence_timeout_s` > 0: no byte for that long counts as a lost link (a Bluetooth link that dies
        gives no error). `on_connected` runs in the link thread right after each connection, before any read:
        the place for a stop command that must reach the robot first."""
        check_port_url(url)
        self.url = url
        self.rules = rules
        self.backoff = backoff or Backoff()
        self.baudrate = baudrate
        self.silence_timeout_s = silence_timeout_s
        self.read_timeout_s = read_timeout_s
        self.on_connected = on_connected
        self.decoder = StreamDecoder(rules)
        self.connections = 0
        self.bytes_sent = 0
        self._events: queue.Queue[LinkEvent] = queue.Queue()
        self._port = None
        self._write_lock = threading.Lock()
        self._stop = threading.Event()
        self._status = LinkStatus(LinkState.CONNECTING)
        self._thread = threading.Thread(target=self._guarded_run, name=f"aseba-link {url}", daemon=True)
        self.thread_errors = RefusalCounter()
        self.last_thread_error = ""

    @property
    def status(self) -> LinkStatus:
        return self._status

    @property
    def connected(self) -> bool:
        return self._status.state is LinkState.CONNECTED

    @property
    def stream_stats(self) -> StreamStats:
        return self.decoder.stats

    def start(self) -> "AsebaLink":
        self._thread.start()
        return self

    def poll(self) -> list[LinkEvent]:
        events = []
        while True:
            try:
                events.append(self._events.get_nowait())
            except queue.Empty:
                return events

    def send(self, *messages: Message) -> bool:
        """Write the messages as one chunk; False (and the link is marked lost) if it is not up or fails."""
        data = b"".join(m.encode() for m in messages)
        with self._write_lock:
            port = self._port
            if port is None:
                return False
            try:
                port.write(data)
                port.flush()
            except (serial.SerialException, OSError) as error:
                self._lose(f"write failed: {error}")
                return False
            self.bytes_sent += len(data)
            return True

    def close(self, final_messages: tuple[Message, ...] = ()) -> None:
        """Send `final_messages` if connected (e.g. a stop), then stop the thread and close the port."""
        if final_messages:
            self.send(*final_messages)
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        with self._write_lock:
            if self._port is not None:
                self._port.close()
                self._port = None

    # --- link thread ---------------------------------------------------------------------------------------------

    def _set_status(self, status: LinkStatus) -> None:
        self._status = status
        self._events.put(LinkEvent(status=status))

    def _lose(self, reason: str) -> None:
        """Close the port (under the write lock, or from the thread holding it)."""
        port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except (serial.SerialException, OSError):
                pass
            self._set_status(LinkStatus(LinkState.LOST, 0, self.backoff.initial_s, reason))

    def _connect(self) -> bool:
        try:
            port = serial.serial_for_url(self.url, baudrate=self.baudrate, timeout=self.read_timeout_s,
                                         write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as error:
            delay = self.backoff.next_delay()
            self._set_status(LinkStatus(LinkState.LOST, self._status.attempt + 1, delay, str(error)))
            self._stop.wait(delay)
            return False
        with self._write_lock:
            self._port = port
        self.backoff.reset()
        self.connections += 1
        self._set_status(LinkStatus(LinkState.CONNECTED))
        if self.on_connected is not None:
            self.on_connected(self)
        return True

    def _guarded_run(self) -> None:
        while not self._stop.is_set():
            try:
                self._run()
                return
            except Exception as error:  # noqa: BLE001 - a bug must not end the link for good
                self.thread_errors.count(f"{type(error).__name__} in the link thread")
                self.last_thread_error = traceback.format_exc()
                with self._write_lock:
                    self._lose(f"internal error in the link thread: {type(error).__name__}: {error}")
                self._stop.wait(self.backoff.next_delay())

    def _run(self) -> None:
        last_rx = time.monotonic()
        while not self._stop.is_set():
            if self._port is None:
                if self._status.state is LinkState.LOST and self._status.attempt == 0:
                    self.decoder.flush()  # here, in the only thread that feeds the decoder
                    self._stop.wait(self.backoff.next_delay())  # just lost: the peer needs a moment
                    if self._stop.is_set():
                        return
                if self._connect():
                    last_rx = time.monotonic()
                continue
            port = self._port
            try:
                data = port.read(4096)
            except (serial.SerialException, OSError, TypeError, AttributeError) as error:
                # TypeError/AttributeError: the port was closed under us by a failed write.
                with self._write_lock:
                    if self._port is port:
                        self._lose(f"read failed: {error}")
                continue
            now = time.monotonic()
            # A read that times out empty means the line paused: the decoder may then deliver a last frame.
            for message in self.decoder.feed(data) if data else self.decoder.idle():
                self._events.put(LinkEvent(message=message))
            if data:
                last_rx = now
            elif self.silence_timeout_s > 0 and now - last_rx > self.silence_timeout_s:
                with self._write_lock:
                    if self._port is port:
                        self._lose(f"nothing received for {self.silence_timeout_s:g} s")
