"""The TCP server of the NMEA stream (sentences: poulbot.monitor.nmea), in a thread of its own so that no
client can slow its caller: `broadcast()` only hands the sentences to the server's event loop and returns.

Each client has a bounded queue (in sentences): when it is full the oldest blocks are dropped and counted, and
the client is told with `$DROPPED,<total>`; a client whose socket has not taken the pending bytes within
`write_timeout_s` is disconnected. A block (one step) is queued and dropped whole, so a client never gets half a
step. Client lines are parsed with the same checked parser as users' scripts; every refused line gets an
`$ERROR,<code>,<command>,<message>` reply. Control commands ($RUN, $START, $STOP) go to `on_control` only from a
client that sent `$AUTH,<token>` with the server's token; with no token the server refuses all control.
"""
from __future__ import annotations

import asyncio
import collections
import hmac
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

from poulbot.monitor.nmea import (AUTH_ATTEMPTS, CONTROL_COMMANDS, MAX_LINE_BYTES, Rejected, SentenceParser,
                                  record_sentence)

Reply = Callable[[bool, str], None]
ControlHandler = Callable[[str, Sequence[str], Reply], None]  # (command, fields, reply); must not block


@dataclass
class ClientStats:
    address: str
    connected_at_s: float
    sent_sentences: int = 0
    dropped_sentences: int = 0
    queued_sentences: int = 0
    authenticated: bool = False
    subscription: tuple[str, ...] | None = None
    closed: str = ""  # why it was closed, empty while connected


@dataclass
class ServerStats:
    connected: int = 0
    accepted: int = 0
    refused_full: int = 0
    closed_slow: int = 0
    dropped_sentences: int = 0
    broadcasts: int = 0
    clients: list[ClientStats] = field(default_factory=list)


class _Client:
    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, address: str,
                 max_line_bytes: int):
        self.reader, self.writer = reader, writer
        self.stats = ClientStats(address, time.monotonic())
        self.parser = SentenceParser(max_line_bytes)
        self.queue: collections.deque[tuple[bytes, int]] = collections.deque()
        self.ready = asyncio.Event()
        self.names: frozenset[str] | None = None
        self.reported_dropped = 0
        self.auth_failures = 0

    def enqueue(self, data: bytes, count: int, limit: int) -> int:
        """Queue one block; drop the oldest blocks beyond `limit` sentences. Returns the sentences dropped."""
        dropped = 0
        self.queue.append((data, count))
        self.stats.queued_sentences += count
        while self.stats.queued_sentences > limit and len(self.queue) > 1:
            _, old = self.queue.popleft()
            self.stats.queued_sentences -= old
            dropped += old
        self.stats.dropped_sentences += dropped
        self.ready.set()
        return dropped


class NmeaServer:
    def __init__(self, host: str = "127.0.0.1", port: int = 3000, token: str | None = None,
                 on_control: ControlHandler | None = None, queue_sentences: int = 1000,
                 write_timeout_s: float = 5.0, max_clients: int = 32, max_line_bytes: int = MAX_LINE_BYTES,
                 send_buffer_bytes: int = 262144, log: Callable[[str], None] = lambda message: None):
        if not token:
            token = None
        self.host, self.requested_port, self.token = host, port, token
        self.on_control = on_control
        self.queue_sentences, self.write_timeout_s = queue_sentences, write_timeout_s
        self.max_clients, self.max_line_bytes, self.log = max_clients, max_line_bytes, log
        # The kernel's own send buffer grows to megabytes on loopback: capped, so that a stuck client is found
        # (and what it holds stays small) within write_timeout_s.
        self.send_buffer_bytes = send_buffer_bytes
        self._tasks: set[asyncio.Task] = set()
        self._stats = ServerStats()
        self._clients: list[_Client] = []
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._startup_error: BaseException | None = None
        self._stop: asyncio.Future | None = None
        self.port = port

    # --- lifetime (caller's thread) ------------------------------------------------------------------------
    def start(self, timeout_s: float = 10.0) -> "NmeaServer":
        self._thread = threading.Thread(target=self._run, name="nmea-server", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise TimeoutError(f"the NMEA server did not start within {timeout_s} s")
        if self._startup_error is not None:
            error = self._startup_error
            raise OSError(f"cannot listen on {self.host}:{self.requested_port}: {error} (is another server "
                          f"running there? choose another port or bind address)") from error
        return self

    def close(self) -> None:
        if self._loop is not None and self._stop is not None and self._thread is not None:
            self._loop.call_soon_threadsafe(lambda: self._stop.done() or self._stop.set_result(None))
            self._thread.join(timeout=5.0)

    def __enter__(self) -> "NmeaServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # --- from any thread -----------------------------------------------------------------------------------
    def broadcast(self, items: Iterable[tuple[str, bytes]]) -> None:
        """Send one block of (name, sentence bytes) to every client (filtered by its $SUBSCRIBE). Never blocks."""
        items = list(items)
        if self._loop is not None and not self._loop.is_closed():
            try:
                self._loop.call_soon_threadsafe(self._broadcast, items)
            except RuntimeError:  # the loop closed meanwhile
                pass

    def stats(self) -> ServerStats:
        """A snapshot (the counters are written by the server thread only)."""
        s = self._stats
        return ServerStats(len(self._clients), s.accepted, s.refused_full, s.closed_slow, s.dropped_sentences,
                           s.broadcasts, [ClientStats(**vars(c.stats)) for c in list(self._clients)])

    # --- server thread -------------------------------------------------------------------------------------
    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._serve())
        finally:
            loop.close()

    async def _serve(self) -> None:
        self._stop = asyncio.get_running_loop().create_future()
        try:
            server = await asyncio.start_server(self._on_connect, self.host, self.requested_port,
                                                reuse_address=True, limit=self.max_line_bytes * 4)
        except OSError as error:
            self._startup_error = error
            self._ready.set()
            return
        self.port = server.sockets[0].getsockname()[1]
        self._ready.set()
        async with server:
            await self._stop
            server.close()
            for client in list(self._clients):
                self._close(client, "server stopped")
            if self._tasks:
                await asyncio.wait(list(self._tasks), timeout=2.0)
        self._clients.clear()

    def _broadcast(self, items: list[tuple[str, bytes]]) -> None:
        self._stats.broadcasts += 1
        everything = None
        for client in self._clients:
            if client.names is None:
                if everything is None:
                    everything = b"".join(data for _, data in items)
                data, count = everything, len(items)
            else:
                chosen = [data for name, data in items if name in client.names]
                if not chosen:
                    continue
                data, count = b"".join(chosen), len(chosen)
            self._stats.dropped_sentences += client.enqueue(data, count, self.queue_sentences)

    def _reply(self, client: _Client, ok: bool, command: str, message: str, code: str = "failed") -> None:
        data = (record_sentence("OK", command=command, message=message) if ok
                else record_sentence("ERROR", code=code, command=command, message=message))
        client.enqueue(data, 1, self.queue_sentences)

    async def _on_connect(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        peer = writer.get_extra_info("peername")
        address = f"{peer[0]}:{peer[1]}" if isinstance(peer, tuple) else str(peer)
        sock = writer.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self.send_buffer_bytes)
        writer.transport.set_write_buffer_limits(high=65536)
        self._tasks.add(asyncio.current_task())
        client = _Client(reader, writer, address, self.max_line_bytes)
        if len(self._clients) >= self.max_clients:
            self._stats.refused_full += 1
            writer.write(record_sentence("ERROR", code="failed", command="",
                                         message=f"server full with {self.max_clients} clients: try again later"))
            writer.close()
            return
        self._clients.append(client)
        self._stats.accepted += 1
        self.log(f"client {address} connected ({len(self._clients)} now)")
        writing = asyncio.ensure_future(self._write_loop(client))
        try:
            while not client.stats.closed:
                data = await reader.read(4096)
                if not data:
                    break
                for item in client.parser.feed_items(data):
                    self._on_line(client, item)
        except (ConnectionError, OSError):
            pass
        finally:
            self._close(client, client.stats.closed or "client closed the connection")
            writing.cancel()
            self._tasks.discard(asyncio.current_task())

    async def _write_loop(self, client: _Client) -> None:
        writer = client.writer
        try:
            while True:
                await client.ready.wait()
                client.ready.clear()
                while client.queue:
                    chunks = []
                    if client.stats.dropped_sentences > client.reported_dropped:
                        client.reported_dropped = client.stats.dropped_sentences
                        chunks.append(record_sentence("DROPPED", count=client.reported_dropped))
                    count = 0
                    while client.queue:
                        data, n = client.queue.popleft()
                        chunks.append(data)
                        count += n
                    client.stats.queued_sentences -= count
                    writer.write(b"".join(chunks))
                    client.stats.sent_sentences += count
                    try:
                        await asyncio.wait_for(writer.drain(), self.write_timeout_s)
                    except asyncio.TimeoutError:
                        self._stats.closed_slow += 1
                        self._close(client, f"write timeout: the client took nothing for {self.write_timeout_s} s")
                        return
                if client.stats.closed:
                    return
        except (ConnectionError, OSError):
            self._close(client, "connection lost")

    def _close(self, client: _Client, reason: str) -> None:
        if client.stats.closed:
            return
        client.stats.closed = reason
        self.log(f"client {client.stats.address} closed: {reason} (sent {client.stats.sent_sentences}, "
                 f"dropped {client.stats.dropped_sentences} sentences)")
        if client in self._clients:
            self._clients.remove(client)
        transport = client.writer.transport
        if reason.startswith("write timeout"):
            transport.abort()  # a graceful close would wait for the stuck bytes
        else:
            client.writer.close()
        client.ready.set()

    # --- commands ------------------------------------------------------------------------------------------
    def _on_line(self, client: _Client, item) -> None:
        if isinstance(item, Rejected):
            self._reply(client, False, "", item.detail, item.code)
            return
        name, fields = item.name.upper(), item.fields
        if name == "SUBSCRIBE":
            names = frozenset(f.strip().upper() for f in fields if f.strip())
            client.names = names or None
            client.stats.subscription = tuple(sorted(names)) if names else None
            self._reply(client, True, name, ",".join(sorted(names)) or "everything")
        elif name == "AUTH":
            self._authenticate(client, fields)
        elif name == "STEP":
            self._reply(client, False, name, "STEP is for SwisTrack's paused replays; a live arena has no single "
                        "step: pause with RUN false and resume with RUN true", "unsupported")
        elif name in CONTROL_COMMANDS:
            self._control(client, name, fields)
        else:
            self._reply(client, False, name, f"unknown command {name}: use SUBSCRIBE or AUTH or RUN or START or STOP",
                        "unknown_command")

    def _authenticate(self, client: _Client, fields: Sequence[str]) -> None:
        if self.token is None:
            self._reply(client, False, "AUTH", "control is disabled: the server has no token file",
                        "control_disabled")
            return
        given = fields[0] if fields else ""
        if hmac.compare_digest(given.encode(), self.token.encode()):
            client.stats.authenticated = True
            self._reply(client, True, "AUTH", "authenticated: control commands accepted")
            return
        client.auth_failures += 1
        self._reply(client, False, "AUTH", f"wrong token: attempt {client.auth_failures} of {AUTH_ATTEMPTS}",
                    "bad_token")
        if client.auth_failures >= AUTH_ATTEMPTS:
            # Let the reply go out first, then close.
            asyncio.get_running_loop().call_later(0.2, self._close, client, "too many wrong tokens")

    def _control(self, client: _Client, name: str, fields: Sequence[str]) -> None:
        if self.token is None or self.on_control is None:
            self._reply(client, False, name, "control is disabled on this server (no token file)",
                        "control_disabled")
            return
        if not client.stats.authenticated:
            self._reply(client, False, name,
                        f"{name} needs authentication: send the AUTH sentence with the token first", "unauthenticated")
            return
        if name == "RUN" and (not fields or fields[0].strip().lower() not in ("true", "false")):
            self._reply(client, False, name, "RUN takes true (resume) or false (pause)", "bad_argument")
            return
        loop = asyncio.get_running_loop()

        def reply(ok: bool, message: str) -> None:  # called from any thread, once
            def send() -> None:
                if not client.stats.closed:
                    self._reply(client, ok, name, message)
            try:
                loop.call_soon_threadsafe(send)
            except RuntimeError:
                pass

        try:
            self.on_control(name, tuple(f.strip() for f in fields), reply)
        except Exception as error:  # noqa: BLE001 - the client is told, the server goes on
            self._reply(client, False, name, f"{type(error).__name__}: {error}".replace(",", ";"))
