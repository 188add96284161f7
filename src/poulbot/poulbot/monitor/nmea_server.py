"""The TCP server of the NMEA stream (sentences: poulbot.monitor.nmea), in a thread of its own so that no
client can slow its caller: `broadcast()` only hands the sentences to the server's event loop and returns.

Each client has a bounded queue (in sentences): when it is full the oldest blocks are dropped and counted, and
the client is told with `$DROPPED,<total>`; a client whose socket has not taken the pending bytes within
`write_timeout_s` is disconnected. A block (one step) is queued and dropped whole, so a client never gets half a
step. Client lines are parsed with the same checked parser as users' scripts and answered by `CommandHandler`
(plain Python, no I/O): every refused line gets an `$ERROR,<code>,<command>,<message>` reply and is counted by
kind in `NmeaServer.refusals` (a RefusalCounter; the node forwards the counts to /diagnostics).

Who may do what:
- anyone who can connect: read the stream, $SUBSCRIBE, and `$ESTOP` (engage the emergency stop: it only stops);
- a client that sent `$AUTH,<token>` with the server's token: $RUN, $START, $STOP and `$ESTOP,false` (release);
  with no token the server refuses all of them (the e-stop still engages).

Token guessing: AUTH_ATTEMPTS wrong tokens from one address (the host, over any number of connections) close
the connection at once; from then on that address may try once per delay, which doubles with each failure
(auth_base_delay_s, 2x, 4x, ... up to auth_max_delay_s), and an $AUTH during the delay is refused without being
checked and closes the connection. The failures are forgotten auth_forget_after_s after the last one, or on a
right token.

Slots: a connection is *proven* once it sent one sentence the server accepted (e.g. $SUBSCRIBE) or
authenticated. A connection that is not proven and that the server had nothing to send to for idle_timeout_s is
closed (a SwisTrack client that only reads stays while the stream flows; one that wants to wait through a silent
stream sends $SUBSCRIBE). One address holds at most max_clients_per_address unauthenticated connections: beyond
that its own oldest unproven connection is closed for the new one (or the new one is refused). When every slot is
taken, a new connection takes the slot of the oldest unproven connection of the address that holds the most of
them; only if there is none is it refused. A connection whose last max_refused_lines lines were all refused is
closed. So a flood of idle or garbage sockets, from one address or from many, never locks a new client out.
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

from poulbot.monitor.loop_thread import stop_serving
from poulbot.monitor.nmea import (
    AUTH_ATTEMPTS,
    CONTROL_COMMANDS,
    MAX_LINE_BYTES,
    Rejected,
    Sentence,
    SentenceParser,
    record_sentence,
)
from poulbot.tooling.refusals import RefusalCounter

Reply = Callable[[bool, str], None]
ControlHandler = Callable[[str, Sequence[str], Reply], None]  # (command, fields, reply); must not block
MAX_REFUSED_LINES = 100


@dataclass
class ClientStats:
    address: str
    connected_at_s: float
    sent_sentences: int = 0
    dropped_sentences: int = 0
    queued_sentences: int = 0
    authenticated: bool = False
    proven: bool = False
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
    evicted: int = 0
    closed_idle: int = 0
    clients: list[ClientStats] = field(default_factory=list)
    refusals: dict[str, int] = field(default_factory=dict)


# --- token failures per address (plain Python) ------------------------------------------------------------------
@dataclass
class _Failures:
    count: int = 0
    last_s: float = 0.0
    blocked_until_s: float = 0.0


class AuthLimiter:
    """Wrong tokens per address: `attempts` free tries, then one try per delay, the delay doubling with each
    failure from `base_delay_s` up to `max_delay_s`. Kept across connections; forgotten `forget_after_s` after the
    last failure or on success. At most `max_addresses` are remembered (the stalest forgotten first)."""

    def __init__(self, attempts: int = AUTH_ATTEMPTS, base_delay_s: float = 1.0, max_delay_s: float = 60.0,
                 forget_after_s: float = 3600.0, max_addresses: int = 4096,
                 clock: Callable[[], float] = time.monotonic):
        if attempts < 1 or base_delay_s <= 0 or max_delay_s < base_delay_s:
            raise ValueError(f"AuthLimiter: attempts >= 1 and 0 < base_delay_s <= max_delay_s, got {attempts}, "
                             f"{base_delay_s}, {max_delay_s}")
        self.attempts, self.base_delay_s, self.max_delay_s = attempts, base_delay_s, max_delay_s
        self.forget_after_s, self.max_addresses, self.clock = forget_after_s, max_addresses, clock
        self._by_host: collections.OrderedDict[str, _Failures] = collections.OrderedDict()

    def wait_s(self, host: str) -> float:
        """Seconds before this address may try a token again (0 = now)."""
        entry = self._entry(host, create=False)
        return 0.0 if entry is None else max(0.0, entry.blocked_until_s - self.clock())

    def failed(self, host: str) -> tuple[int, float]:
        """Count one wrong token; returns (failures so far, seconds this address must now wait)."""
        entry = self._entry(host, create=True)
        assert entry is not None  # created if missing
        now = self.clock()
        entry.count += 1
        entry.last_s = now
        delay = 0.0
        if entry.count >= self.attempts:
            delay = min(self.max_delay_s, self.base_delay_s * 2.0 ** min(entry.count - self.attempts, 60))
            entry.blocked_until_s = now + delay
        return entry.count, delay

    def succeeded(self, host: str) -> None:
        self._by_host.pop(host, None)

    def _entry(self, host: str, create: bool) -> _Failures | None:
        now = self.clock()
        entry = self._by_host.get(host)
        if entry is not None and now - entry.last_s > self.forget_after_s and now >= entry.blocked_until_s:
            del self._by_host[host]
            entry = None
        if entry is None and create:
            while len(self._by_host) >= self.max_addresses:
                self._by_host.popitem(last=False)
            entry = self._by_host[host] = _Failures()
        if entry is not None:
            self._by_host.move_to_end(host)
        return entry


# --- the commands (plain Python: no sockets, so that it is fuzzed directly) --------------------------------------
@dataclass
class Session:
    """What the server knows of one connection."""

    host: str
    authenticated: bool = False
    proven: bool = False
    names: frozenset[str] | None = None  # $SUBSCRIBE's names; None = everything
    refused_in_a_row: int = 0


@dataclass
class Outcome:
    replies: list[bytes] = field(default_factory=list)
    close: str = ""  # not empty: send the replies, then close the connection at once, for this reason
    refused: str = ""  # the refusal's kind, counted in CommandHandler.refusals
    detail: str = ""  # what was wrong


class CommandHandler:
    """One client line in, the replies out. `post(data)` sends a later reply (a control command's answer) from
    any thread; `on_control(command, fields, reply)` must not block and calls `reply(ok, message)` once."""

    def __init__(self, token: str | None = None, on_control: ControlHandler | None = None,
                 limiter: AuthLimiter | None = None, refusals: RefusalCounter | None = None,
                 max_refused_lines: int = MAX_REFUSED_LINES):
        self.token = token or None
        self.on_control = on_control
        self.limiter = limiter or AuthLimiter()
        self.refusals = refusals if refusals is not None else RefusalCounter()
        self.max_refused_lines = max_refused_lines
        self.details: dict[str, str] = {}  # the latest detail of each kind of refusal

    def refuse(self, kind: str, detail: str) -> None:
        self.refusals.count(kind)
        self.details[kind] = detail

    def handle(self, session: Session, item: Sentence | Rejected, post: Callable[[bytes], None]) -> Outcome:
        if isinstance(item, Rejected):
            outcome = self._error("", item.detail, item.code)
        else:
            try:
                outcome = self._command(session, item.name.upper(), tuple(item.fields), post)
            except Exception as error:  # noqa: BLE001 - a bug here must not stop the server: counted, answered
                outcome = self._error(item.name.upper(), f"internal error {type(error).__name__}: {error}",
                                      "failed")
                outcome.refused = f"internal error {type(error).__name__}"
        if outcome.refused:
            self.refuse(outcome.refused, f"{session.host}: {outcome.detail}")
            session.refused_in_a_row += 1
            if session.refused_in_a_row >= self.max_refused_lines and not outcome.close:
                self.refuse("too_many_errors", f"{self.max_refused_lines} refused lines in a row")
                outcome.replies.append(record_sentence(
                    "ERROR", code="too_many_errors", command="",
                    message=f"{self.max_refused_lines} refused lines in a row: closing; check the client's sentences"))
                outcome.close = "too many refused lines"
        else:
            session.refused_in_a_row = 0
            session.proven = True
        return outcome

    # -- the commands
    @staticmethod
    def _ok(command: str, message: str) -> Outcome:
        return Outcome([record_sentence("OK", command=command, message=message)])

    @staticmethod
    def _error(command: str, message: str, code: str, close: str = "") -> Outcome:
        return Outcome([record_sentence("ERROR", code=code, command=command, message=message)], close, code,
                       f"${command}: {message}" if command else f"a line: {message}")

    def _command(self, session: Session, name: str, fields: tuple[str, ...], post) -> Outcome:
        if name == "SUBSCRIBE":
            names = frozenset(f.strip().upper() for f in fields if f.strip())
            session.names = names or None
            return self._ok(name, ",".join(sorted(names)) or "everything")
        if name == "AUTH":
            return self._authenticate(session, fields)
        if name == "STEP":
            return self._error(name, "STEP is for SwisTrack's paused replays; a live arena has no single step: pause "
                               "with RUN false and resume with RUN true", "unsupported")
        if name == "ESTOP":
            return self._estop(session, fields, post)
        if name in CONTROL_COMMANDS:
            return self._control(session, name, fields, post)
        return self._error(name, f"unknown command {name}: use SUBSCRIBE or AUTH or ESTOP or RUN or START or STOP",
                           "unknown_command")

    def _authenticate(self, session: Session, fields: tuple[str, ...]) -> Outcome:
        if self.token is None:
            return self._error("AUTH", "control is disabled: the server has no token file", "control_disabled")
        wait_s = self.limiter.wait_s(session.host)
        if wait_s > 0:
            return self._error("AUTH", f"too many wrong tokens from {session.host}: try again in {wait_s:.1f} s "
                               "(the token was not checked)", "rate_limited", close="token tries rate-limited")
        given = fields[0] if fields else ""
        if hmac.compare_digest(given.encode("utf-8", "replace"), self.token.encode()):
            self.limiter.succeeded(session.host)
            session.authenticated = True
            return self._ok("AUTH", "authenticated: control commands accepted")
        failures, delay_s = self.limiter.failed(session.host)
        if delay_s > 0:
            return self._error("AUTH", f"wrong token: {failures} wrong from {session.host}; closing, next try in "
                               f"{delay_s:g} s", "bad_token", close="too many wrong tokens")
        return self._error("AUTH", f"wrong token: attempt {failures} of {self.limiter.attempts}", "bad_token")

    def _estop(self, session: Session, fields: tuple[str, ...], post) -> Outcome:
        value = fields[0].strip().lower() if fields else "true"
        if value not in ("true", "false"):
            return self._error("ESTOP", "ESTOP takes nothing or true (engage the emergency stop) or false "
                               "(release it, with the token)", "bad_argument")
        if value == "false":  # releasing lets the robot move again: control, with the token
            return self._control(session, "ESTOP", ("false",), post)
        if self.on_control is None:
            return self._error("ESTOP", "this server is connected to no behaviour node: the emergency stop was NOT "
                               "engaged", "failed")
        return self._call("ESTOP", ("true",), post)

    def _control(self, session: Session, name: str, fields: tuple[str, ...], post) -> Outcome:
        if self.token is None or self.on_control is None:
            return self._error(name, "control is disabled on this server (no token file)", "control_disabled")
        if not session.authenticated:
            return self._error(name, f"{name}{',false' if name == 'ESTOP' else ''} needs authentication: send the "
                               "AUTH sentence with the token first", "unauthenticated")
        if name == "RUN" and (not fields or fields[0].strip().lower() not in ("true", "false")):
            return self._error(name, "RUN takes true (resume) or false (pause)", "bad_argument")
        return self._call(name, tuple(f.strip() for f in fields), post)

    def _call(self, name: str, fields: tuple[str, ...], post) -> Outcome:
        def reply(ok: bool, message: str) -> None:  # from any thread, once
            post(record_sentence("OK", command=name, message=message) if ok
                 else record_sentence("ERROR", code="failed", command=name, message=message))

        if self.on_control is None:  # the callers check first
            return self._error(name, "this server is connected to no behaviour node", "failed")
        try:
            self.on_control(name, fields, reply)
        except Exception as error:  # noqa: BLE001 - the client is told, the server goes on
            return self._error(name, f"{type(error).__name__}: {error}".replace(",", ";"), "failed")
        return Outcome()


# --- the server -------------------------------------------------------------------------------------------------
class _Client:
    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, address: str, host: str,
                 max_line_bytes: int):
        self.reader, self.writer = reader, writer
        self.stats = ClientStats(address, time.monotonic())
        self.session = Session(host)
        self.parser = SentenceParser(max_line_bytes)
        self.queue: collections.deque[tuple[bytes, int]] = collections.deque()
        self.ready = asyncio.Event()
        self.reported_dropped = 0
        self.last_activity_s = time.monotonic()  # last valid sentence from it, or last data for it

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

    def take_all(self) -> tuple[bytes, int]:
        chunks, count = [], 0
        while self.queue:
            data, n = self.queue.popleft()
            chunks.append(data)
            count += n
        self.stats.queued_sentences -= count
        return b"".join(chunks), count


class NmeaServer:
    def __init__(self, host: str = "127.0.0.1", port: int = 3000, token: str | None = None,
                 on_control: ControlHandler | None = None, queue_sentences: int = 1000,
                 write_timeout_s: float = 5.0, max_clients: int = 32, max_line_bytes: int = MAX_LINE_BYTES,
                 send_buffer_bytes: int = 262144, log: Callable[[str], None] = lambda message: None,
                 max_clients_per_address: int = 24, idle_timeout_s: float = 60.0, auth_base_delay_s: float = 1.0,
                 auth_max_delay_s: float = 60.0, max_refused_lines: int = MAX_REFUSED_LINES):
        if not 1 <= max_clients_per_address <= max_clients:
            raise ValueError(f"max_clients_per_address {max_clients_per_address}: between 1 and max_clients "
                             f"({max_clients})")
        if not token:
            token = None
        self.host, self.requested_port, self.token = host, port, token
        self.refusals = RefusalCounter()
        self.commands = CommandHandler(token, on_control, AuthLimiter(AUTH_ATTEMPTS, auth_base_delay_s,
                                                                      auth_max_delay_s), self.refusals,
                                       max_refused_lines)
        self.queue_sentences, self.write_timeout_s = queue_sentences, write_timeout_s
        self.max_clients, self.max_line_bytes, self.log = max_clients, max_line_bytes, log
        self.max_clients_per_address, self.idle_timeout_s = max_clients_per_address, idle_timeout_s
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
        self._log_budget = _LogBudget()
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
        stop_serving(self._loop, self._stop, self._thread)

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
                           s.broadcasts, s.evicted, s.closed_idle,
                           [ClientStats(**vars(c.stats)) for c in list(self._clients)], self.refusal_counts())

    def refusal_counts(self) -> dict[str, int]:
        """What was refused, by kind (a copy: safe from any thread)."""
        return dict(self.refusals.counts)

    def refusal_detail(self, kind: str) -> str:
        return self.commands.details.get(kind, "")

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
        idle = asyncio.ensure_future(self._close_idle()) if self.idle_timeout_s > 0 else None
        async with server:
            await self._stop
            server.close()
            if idle is not None:
                idle.cancel()
            for client in list(self._clients):
                self._close(client, "server stopped")
            if self._tasks:
                await asyncio.wait(list(self._tasks), timeout=2.0)
        self._clients.clear()

    def _refuse(self, kind: str, detail: str) -> None:
        self.commands.refuse(kind, detail)

    def _broadcast(self, items: list[tuple[str, bytes]]) -> None:
        self._stats.broadcasts += 1
        everything = None
        now = time.monotonic()
        for client in self._clients:
            names = client.session.names
            if names is None:
                if everything is None:
                    everything = b"".join(data for _, data in items)
                data, count = everything, len(items)
            else:
                chosen = [data for name, data in items if name in names]
                if not chosen:
                    continue
                data, count = b"".join(chosen), len(chosen)
            client.last_activity_s = now
            self._stats.dropped_sentences += client.enqueue(data, count, self.queue_sentences)

    async def _close_idle(self) -> None:
        period_s = min(1.0, self.idle_timeout_s / 4)
        while True:
            await asyncio.sleep(period_s)
            try:
                self._close_idle_now()
            except Exception as error:  # noqa: BLE001 - the sweep must go on (counted, logged)
                self._refuse(f"internal error {type(error).__name__}", f"idle sweep: {error}")

    def _close_idle_now(self) -> None:
        now = time.monotonic()
        for client in list(self._clients):
            if not client.session.proven and now - client.last_activity_s > self.idle_timeout_s:
                self._stats.closed_idle += 1
                self._refuse("idle_timeout", f"{client.stats.address}: silent for {self.idle_timeout_s:g} s")
                self._close(client, f"idle for {self.idle_timeout_s:g} s without a sentence",
                            record_sentence("ERROR", code="idle_timeout", command="", message=(
                                f"nothing sent either way for {self.idle_timeout_s:g} s: closing; send "
                                "SUBSCRIBE to stay connected while the stream is silent")))

    def _make_room(self, host: str) -> str:
        """Close an unproven connection if the new one from `host` needs its slot; the refusal if none can go."""
        mine = [c for c in self._clients if c.session.host == host and not c.session.authenticated]
        if len(mine) >= self.max_clients_per_address:
            victims = [c for c in mine if not c.session.proven]
            if not victims:
                return (f"{host} already holds {len(mine)} connections (at most {self.max_clients_per_address} per "
                        "address): close one, or authenticate")
            self._evict(victims[0], f"the oldest unproven connection of {host}, which reached "
                        f"{self.max_clients_per_address} connections")
        if len(self._clients) >= self.max_clients:
            unproven = collections.defaultdict(list)
            for c in self._clients:
                if not c.session.proven:
                    unproven[c.session.host].append(c)
            if not unproven:
                return f"server full with {self.max_clients} clients: try again later"
            crowded = max(unproven.values(), key=len)  # the list of the address holding the most
            self._evict(crowded[0], f"server full: the oldest unproven connection of {crowded[0].session.host}")
        return ""

    def _evict(self, client: _Client, why: str) -> None:
        self._stats.evicted += 1
        self._refuse("evicted_idle", why)
        self._close(client, f"evicted: {why}", record_sentence("ERROR", code="server_full", command="", message=(
            f"closed to make room ({why}); send SUBSCRIBE after connecting to keep the slot")))

    async def _on_connect(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        """One client's connection: admitted if there is room, then its commands read until it closes."""
        peer = writer.get_extra_info("peername")
        address = f"{peer[0]}:{peer[1]}" if isinstance(peer, tuple) else str(peer)
        host = str(peer[0]) if isinstance(peer, tuple) else str(peer)
        if not self._prepare_socket(writer) or self._refused_for_room(host, writer):
            return
        task = asyncio.current_task()
        if task is not None:  # always, in a coroutine
            self._tasks.add(task)
        client = _Client(reader, writer, address, host, self.max_line_bytes)
        self._clients.append(client)
        self._stats.accepted += 1
        self._log(f"client {address} connected ({len(self._clients)} now)")
        writing = asyncio.ensure_future(self._write_loop(client))
        post = self._poster(client, asyncio.get_running_loop())
        try:
            while not client.stats.closed:
                data = await reader.read(4096)
                if not data:
                    break
                if self._handle_items(client, data, post):
                    break  # the rest of what it sent is not read
        except (ConnectionError, OSError):
            pass
        except Exception as error:  # noqa: BLE001 - one connection's bug must not stop the server
            self._refuse(f"internal error {type(error).__name__}", str(error))
            self._log(f"client {address}: internal error {type(error).__name__}: {error}; the server goes on")
        finally:
            self._close(client, client.stats.closed or "client closed the connection")
            writing.cancel()
            self._tasks.discard(asyncio.current_task())

    def _prepare_socket(self, writer: asyncio.StreamWriter) -> bool:
        """No Nagle delay, the send buffer and write limits set; False (the connection dropped) if the client
        reset it before that."""
        sock = writer.get_extra_info("socket")
        try:
            if sock is not None:
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self.send_buffer_bytes)
        except OSError:  # reset before we got to it
            writer.transport.abort()
            return False
        writer.transport.set_write_buffer_limits(high=65536)
        return True

    def _refused_for_room(self, host: str, writer: asyncio.StreamWriter) -> bool:
        """A full server (no unproven connection to evict) answers with an ERROR sentence and closes."""
        refusal = self._make_room(host)
        if not refusal:
            return False
        self._stats.refused_full += 1
        self._refuse("server_full", refusal)
        writer.write(record_sentence("ERROR", code="server_full", command="", message=refusal))
        self._close_transport(writer)
        return True

    def _poster(self, client: _Client, loop: asyncio.AbstractEventLoop):
        """post(data): queue a control command's answer for the client, from any thread."""
        def post(data: bytes) -> None:
            def send() -> None:
                if not client.stats.closed:
                    client.enqueue(data, 1, self.queue_sentences)
            try:
                loop.call_soon_threadsafe(send)
            except RuntimeError:  # the server stopped meanwhile
                pass

        return post

    def _handle_items(self, client: _Client, data: bytes, post) -> bool:
        """Each complete command in `data`, answered; True when one of them closed the connection."""
        for item in client.parser.feed_items(data):
            outcome = self.commands.handle(client.session, item, post)
            for reply in outcome.replies:
                client.enqueue(reply, 1, self.queue_sentences)
            client.stats.authenticated = client.session.authenticated
            client.stats.subscription = (tuple(sorted(client.session.names)) if client.session.names
                                         else None)
            if not outcome.refused:
                client.stats.proven = True
                client.last_activity_s = time.monotonic()
                # who stopped (or released) the robot, for the record
                if isinstance(item, Sentence) and item.name.upper() == "ESTOP":
                    self._log(f"client {client.stats.address}: ${item.name},{','.join(item.fields) or 'true'} "
                              "(emergency stop) passed to the behaviour node")
            if outcome.close:
                self._close(client, outcome.close)
                return True
        return False

    async def _write_loop(self, client: _Client) -> None:
        writer = client.writer
        try:
            while True:
                await client.ready.wait()
                client.ready.clear()
                if client.stats.closed:
                    return
                while client.queue:
                    chunks = []
                    if client.stats.dropped_sentences > client.reported_dropped:
                        client.reported_dropped = client.stats.dropped_sentences
                        chunks.append(record_sentence("DROPPED", count=client.reported_dropped))
                    data, count = client.take_all()
                    chunks.append(data)
                    writer.write(b"".join(chunks))
                    client.stats.sent_sentences += count
                    try:
                        await asyncio.wait_for(writer.drain(), self.write_timeout_s)
                    except asyncio.TimeoutError:
                        self._stats.closed_slow += 1
                        self._refuse("slow_client", f"{client.stats.address} took nothing for "
                                     f"{self.write_timeout_s:g} s")
                        self._close(client, f"write timeout: the client took nothing for {self.write_timeout_s} s")
                        return
                    if client.stats.closed:
                        return
        except (ConnectionError, OSError):
            self._close(client, "connection lost")

    def _close(self, client: _Client, reason: str, last: bytes = b"") -> None:
        """Close at once: what is queued for it (and `last`) is written first, unless it is stuck."""
        if client.stats.closed:
            return
        client.stats.closed = reason
        self._log(f"client {client.stats.address} closed: {reason} (sent {client.stats.sent_sentences}, "
                  f"dropped {client.stats.dropped_sentences} sentences)")
        if client in self._clients:
            self._clients.remove(client)
        transport = client.writer.transport
        if reason.startswith("write timeout"):
            transport.abort()  # a graceful close would wait for the stuck bytes
        else:
            data, _ = client.take_all()
            try:
                client.writer.write(data + last)
            except (ConnectionError, OSError, RuntimeError):
                pass
            self._close_transport(client.writer)
        client.ready.set()

    def _close_transport(self, writer: asyncio.StreamWriter) -> None:
        writer.close()
        # A peer that reads nothing would keep a closing transport (and its socket) for ever: cut it then.
        asyncio.get_running_loop().call_later(self.write_timeout_s, writer.transport.abort)

    def _log(self, text: str) -> None:
        note = self._log_budget.take()
        if note is not None:
            self.log(text + note)


class _LogBudget:
    """Connection log lines: at most `lines` per `window_s`, so that a flood of connections cannot fill the log
    (the refusals are counted regardless)."""

    def __init__(self, lines: int = 50, window_s: float = 10.0):
        self.lines, self.window_s = lines, window_s
        self.window_start_s, self.used, self.skipped = -float("inf"), 0, 0

    def take(self) -> str | None:
        now = time.monotonic()
        if now - self.window_start_s > self.window_s:
            note = f" ({self.skipped} connection lines not logged before this one)" if self.skipped else ""
            self.window_start_s, self.used, self.skipped = now, 0, 0
        else:
            note = ""
        if self.used >= self.lines:
            self.skipped += 1
            return None
        self.used += 1
        return note
