"""The web monitor's server, without ROS: one port serves the page's static files over HTTP and the live data
over a WebSocket (`/ws`), from an asyncio loop in a thread of its own, so that the ROS executor never waits
for a browser.

Each client gets the newest frame only: a slow browser skips frames (counted) instead of queueing them, and
the graph never slows down for it. Replies and retained messages (the parameter list) are queued, bounded.

What it refuses, each counted by kind in `refusals` and handed to `on_refusal` (the node puts them on
/diagnostics): a Host header that names none of the served names (DNS rebinding: a page of another site whose
name resolves to 127.0.0.1 would otherwise read the arena), a page of another origin, a message over
MAX_MESSAGE_BYTES, a connection that sends no request within `handshake_timeout_s`, and a WebSocket that has
not shown the token and answers no ping, or takes no frame, for `idle_timeout_s`. At `max_connections` a
connection is closed to make room for the new one (one that sent no request first, then one stuck on a send,
then the oldest without the token; a page reconnects by itself), so that a flood of idle sockets never locks
new clients out; connections that showed the token are never closed for it."""
from __future__ import annotations

import asyncio
import collections
import itertools
import json
import logging
import mimetypes
import threading
import time
from dataclasses import dataclass, field
from http import HTTPStatus
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterable
from urllib.parse import urlsplit

from poulbot.monitor.loop_thread import stop_serving
from poulbot.tooling.refusals import RefusalCounter

if TYPE_CHECKING:
    from websockets.asyncio.server import ServerConnection

WEBSOCKET_PATH = "/ws"
# The robot's dimensions for the page, written from poulbot.robot.body (the one place they are written).
ROBOT_BODY_MODULE_PATH = "/js/robot_body.js"
# Only these parts of the web folder are served (the page, its modules, three.js from the npm install).
SERVED_PREFIXES = ("js/", "css/", "node_modules/three/build/", "node_modules/three/examples/jsm/")
SERVED_TOP_LEVEL = (".html", ".css", ".js", ".png", ".ico")
MAX_MESSAGE_BYTES = 8192
MAX_QUEUED_MESSAGES = 64
# A page that acknowledges frames ({"op": "ack", "frames": n}: how many it has taken) gets at most this many
# ahead of what it took: the socket buffers (megabytes on loopback) then never hold seconds of old frames in
# front of a reply, such as the emergency stop's confirmation.
MAX_FRAMES_IN_FLIGHT = 8
# The names a browser on this machine uses for it; `allowed_hosts` adds the names remote viewers use.
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1", "localhost.localdomain", "ip6-localhost")
UNSPECIFIED_ADDRESSES = ("", "0.0.0.0", "::")
CONTENT_TYPES = {".js": "text/javascript; charset=utf-8", ".html": "text/html; charset=utf-8",
                 ".css": "text/css; charset=utf-8", ".json": "application/json", ".png": "image/png",
                 ".ico": "image/x-icon"}


@dataclass
class ClientStats:
    client_id: int
    address: str
    frames_sent: int = 0
    frames_skipped: int = 0  # replaced by a newer frame before this client could take them
    messages_dropped: int = 0  # replies or retained messages dropped from a full queue
    authenticated: bool = False  # a request with the right token came on this connection


@dataclass
class _Client:
    connection: ServerConnection
    stats: ClientStats
    frame: str | None = None
    queue: collections.deque = field(default_factory=lambda: collections.deque(maxlen=MAX_QUEUED_MESSAGES))
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    sending_since_s: float | None = None  # monotonic time a send began that has not finished (a stuck reader)
    closed_as_idle: bool = False  # counted once, however its close then ends
    frames_acked: int | None = None  # frames the page says it took; None: it does not acknowledge


def robot_body_module() -> str:
    """An ES module with the marXbot's dimensions, for the page's drawings."""
    from poulbot.robot.body import ROBOT_BODY_HEIGHT_M, ROBOT_RADIUS_M

    return (f"// Written by the monitor from poulbot.robot.body.\nexport const ROBOT_RADIUS_M = {ROBOT_RADIUS_M!r};\n"
            f"export const ROBOT_BODY_HEIGHT_M = {ROBOT_BODY_HEIGHT_M!r};\n")


def host_name(host_header: str | None) -> str | None:
    """The name in a Host header, lower case, without port or brackets ("[::1]:8080" -> "::1"); None if
    there is none."""
    if not host_header:
        return None
    host = host_header.strip().lower()
    if host.startswith("["):
        end = host.find("]")
        return host[1:end] if end > 0 else None
    if host.count(":") == 1:
        host = host.split(":", 1)[0]
    return host.rstrip(".") or None


def served_names(bind_host: str, allowed_hosts: Iterable[str] = ()) -> frozenset[str]:
    """The Host names the monitor answers: loopback, the address it is bound to, and the configured names."""
    names = set(LOOPBACK_NAMES)
    if bind_host not in UNSPECIFIED_ADDRESSES:
        names.add(bind_host.lower().strip("[]"))
    for name in allowed_hosts:
        clean = host_name(name)
        if clean:
            names.add(clean)
    return frozenset(names)


def resolve_static(web_root: Path, url_path: str) -> Path | None:
    """The file that `url_path` names under `web_root`, or None if it is not one the monitor serves."""
    path = url_path.split("?", 1)[0].split("#", 1)[0]
    relative = "index.html" if path in ("", "/") else path.lstrip("/")
    if ".." in relative.split("/") or "\\" in relative:
        return None
    if "/" in relative:
        if not relative.startswith(SERVED_PREFIXES):
            return None
    elif not relative.endswith(SERVED_TOP_LEVEL):
        return None
    root = web_root.resolve()
    candidate = (root / relative).resolve()
    if root not in candidate.parents or not candidate.is_file():
        return None
    return candidate


class MonitorServer:
    """HTTP + WebSocket server in its own thread. `on_message(client_id, address, text)` is called in the
    server's thread for every message a page sends (address: the client's IP address; text: str, or bytes for
    a binary frame); `on_refusal(kind, detail)` too, for every refusal (both must return at once).
    `publish_frame`, `send_to`, `retain` and `authenticated` may be called from any thread."""

    def __init__(self, web_root: Path, host: str = "127.0.0.1", port: int = 8080,
                 on_message: Callable[[int, str, str | bytes], None] | None = None,
                 allowed_hosts: Iterable[str] = (), on_refusal: Callable[[str, str], None] | None = None,
                 max_connections: int = 64, handshake_timeout_s: float = 5.0, idle_timeout_s: float = 30.0):
        if max_connections < 2 or handshake_timeout_s <= 0 or idle_timeout_s <= 0:
            raise ValueError("need max_connections >= 2 and positive handshake_timeout_s and idle_timeout_s")
        self.web_root = Path(web_root)
        self.host, self.port = host, port
        self.on_message = on_message or (lambda client_id, address, text: None)
        self.on_refusal = on_refusal or (lambda kind, detail: None)
        self.names = served_names(host, allowed_hosts)
        self.max_connections = max_connections
        self.handshake_timeout_s, self.idle_timeout_s = handshake_timeout_s, idle_timeout_s
        self.refusals = RefusalCounter()
        self.frames_published = 0
        self.http_requests = 0
        self.http_refused = 0
        self.websocket_refused = 0
        self._open: dict[ServerConnection, float] = {}  # every TCP connection -> monotonic time it was accepted
        self._clients: dict[int, _Client] = {}
        self._retained: dict[str, str] = {}
        self._closed: collections.deque[ClientStats] = collections.deque(maxlen=100)
        self._ids = itertools.count(1)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Future | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    # --- life cycle --------------------------------------------------------------------------------------------
    def start(self, timeout_s: float = 10.0) -> None:
        """Bind and serve; raises OSError (e.g. the port is taken) if the server cannot start."""
        self._thread = threading.Thread(target=self._run, name="web-monitor", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise TimeoutError(f"web monitor server did not start within {timeout_s:g} s")
        if self._error is not None:
            raise self._error

    def close(self) -> None:
        stop_serving(self._loop, self._stop, self._thread)

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as error:  # noqa: BLE001 - handed to start(), which raises it in its caller
            self._error = error
            self._ready.set()

    async def _main(self) -> None:
        from websockets.asyncio.server import serve

        self._loop = asyncio.get_running_loop()
        self._stop = self._loop.create_future()
        # The library's own log lines (a malformed handshake, a timeout) would print tracebacks: what it refuses
        # is counted here instead.
        quiet = logging.getLogger("poulbot.monitor.websockets")
        quiet.propagate, quiet.disabled = False, True
        async with serve(self._handle, self.host, self.port, process_request=self._process_request,
                         # A page answers pings by itself; a socket that does not is closed within
                         # idle_timeout_s.
                         max_size=MAX_MESSAGE_BYTES, ping_interval=self.idle_timeout_s / 2,
                         ping_timeout=self.idle_timeout_s / 2,
                         open_timeout=self.handshake_timeout_s, server_header=None, logger=quiet,
                         create_connection=self._connection_class()) as server:
            self.port = server.sockets[0].getsockname()[1]
            self._ready.set()
            sweeper = asyncio.create_task(self._sweep_idle())
            await self._stop
            sweeper.cancel()

    # --- connections: a cap, and the idle ones closed -----------------------------------------------------------
    def refuse(self, kind: str, detail: str = "") -> None:
        self.refusals.count(kind)
        try:
            self.on_refusal(kind, detail)
        except Exception:  # noqa: BLE001 - the node's hook must not take the server down
            pass

    def _connection_class(self):
        from websockets.asyncio.server import ServerConnection

        monitor = self

        class TrackedConnection(ServerConnection):
            def connection_made(self, transport) -> None:
                super().connection_made(transport)
                monitor._accepted(self)

            def connection_lost(self, exc) -> None:
                monitor._lost(self)
                super().connection_lost(exc)

        return TrackedConnection

    def _accepted(self, connection: ServerConnection) -> None:
        self._open[connection] = time.monotonic()
        if len(self._open) <= self.max_connections:
            return
        victim = self._idlest(exclude=connection)
        if victim is None:
            self.refuse("connections full", f"{self.max_connections} connections, none idle: a new one refused")
            del self._open[connection]
            connection.transport.abort()
        else:
            self.refuse("idle connection evicted", f"{self.max_connections} connections: the idlest closed to "
                                                   f"make room for a new one")
            del self._open[victim]  # at once: its connection_lost comes later, and it must not be picked again
            victim.transport.abort()

    def _idlest(self, exclude: ServerConnection) -> ServerConnection | None:
        """The connection to close for a new one: the oldest that has sent no request yet, else the WebSocket
        without the token that has been stuck longest on a send, else the oldest WebSocket without the token
        (a page reconnects by itself within a second); None if every connection has shown the token."""
        waiting = [(opened, c) for c, opened in self._open.items() if c is not exclude and c.request is None]
        if waiting:
            return min(waiting, key=lambda item: item[0])[1]
        anonymous = [client for client in self._clients.values()
                     if not client.stats.authenticated and client.connection in self._open]  # not closing already
        stuck = [(client.sending_since_s, client.connection) for client in anonymous
                 if client.sending_since_s is not None]
        if stuck:
            return min(stuck, key=lambda item: item[0])[1]
        return anonymous[0].connection if anonymous else None  # dicts keep order: the oldest first

    def _lost(self, connection: ServerConnection) -> None:
        opened = self._open.pop(connection, None)
        if opened is not None and connection.request is None \
                and time.monotonic() - opened >= 0.95 * self.handshake_timeout_s:
            self.refuse("no request in time", f"a connection sent no request within {self.handshake_timeout_s:g} s")

    async def _sweep_idle(self) -> None:
        while True:
            await asyncio.sleep(min(1.0, self.idle_timeout_s / 4))
            now = time.monotonic()
            for client in list(self._clients.values()):
                since = client.sending_since_s
                if not client.stats.authenticated and not client.closed_as_idle and since is not None \
                        and now - since > self.idle_timeout_s:
                    client.closed_as_idle = True
                    self.refuse("idle connection closed", f"client {client.stats.client_id} ({client.stats.address})"
                                f" took no frame for {self.idle_timeout_s:g} s")
                    client.connection.transport.abort()

    def authenticated(self, client_id: int) -> None:
        """This client showed the right token: its connection is never closed as idle (thread-safe)."""
        self._call(self._mark_authenticated, client_id)

    def _mark_authenticated(self, client_id: int) -> None:
        client = self._clients.get(client_id)
        if client is not None:
            client.stats.authenticated = True

    # --- HTTP: the static page ---------------------------------------------------------------------------------
    def _process_request(self, connection, request):
        try:
            return self._answer(connection, request)
        except Exception as error:  # noqa: BLE001 - one bad request is refused, the server goes on
            self.refuse(f"server error: {type(error).__name__}", str(error))
            return connection.respond(HTTPStatus.INTERNAL_SERVER_ERROR, f"request refused: {type(error).__name__}\n")

    def _answer(self, connection, request):
        self.http_requests += 1
        path = request.path.split("?", 1)[0]
        # DNS rebinding: a page of evil.example, whose name the attacker then resolves to 127.0.0.1, sends
        # "Host: evil.example:PORT" (and a matching Origin): only the names this monitor serves are answered.
        hosts = request.headers.get_all("Host")
        host = hosts[0] if len(hosts) == 1 else None
        name = host_name(host)
        if name not in self.names:  # none, two, or a name not served
            self.refuse("host refused", f"Host {', '.join(hosts)!r}")
            if path == WEBSOCKET_PATH:
                self.websocket_refused += 1
            else:
                self.http_refused += 1
            return connection.respond(HTTPStatus.FORBIDDEN, f"refused: this monitor does not serve the name "
                                                            f"{name!r} (served: {', '.join(sorted(self.names))}; "
                                                            f"add it to the allowed_hosts parameter)\n")
        if path == WEBSOCKET_PATH:
            # A page from another site open in the operator's browser must not read the arena (or try tokens):
            # browsers send the page's Origin, which must name this server.
            origins = request.headers.get_all("Origin")
            origin = origins[0] if origins else None
            if origins and (len(origins) > 1 or urlsplit(origin).netloc != host):
                self.websocket_refused += 1
                self.refuse("origin refused", f"Origin {origin!r} for Host {host!r}")
                return connection.respond(HTTPStatus.FORBIDDEN, f"WebSocket refused: the page comes from {origin}, "
                                                                f"not from this monitor\n")
            return None  # go on with the WebSocket handshake
        if path == ROBOT_BODY_MODULE_PATH:
            return self._static_response(robot_body_module().encode(), CONTENT_TYPES[".js"])
        file = resolve_static(self.web_root, path)
        if file is None:
            self.http_refused += 1
            self.refuse("not found", path[:200])
            hint = ""
            if path.startswith("/node_modules/"):
                hint = " (three.js is installed by the build: run `make build`, which runs npm ci in web/)"
            return connection.respond(HTTPStatus.NOT_FOUND, f"not found: {path}{hint}\n")
        content_type = (CONTENT_TYPES.get(file.suffix) or mimetypes.guess_type(file.name)[0]
                        or "application/octet-stream")
        return self._static_response(file.read_bytes(), content_type)

    @staticmethod
    def _static_response(body: bytes, content_type: str):
        from websockets.datastructures import Headers
        from websockets.http11 import Response

        headers = Headers([("Content-Type", content_type), ("Content-Length", str(len(body))),
                           ("Cache-Control", "no-cache"), ("Connection", "close"),
                           ("X-Content-Type-Options", "nosniff")])
        return Response(200, "OK", headers, body)

    # --- WebSocket: the live data ------------------------------------------------------------------------------
    async def _handle(self, connection) -> None:
        from websockets.exceptions import ConnectionClosed, ConnectionClosedError

        client_id = next(self._ids)
        address = connection.remote_address
        ip = str(address[0]) if address else "?"
        client = _Client(connection, ClientStats(client_id, f"{ip}:{address[1]}" if address else "?"))
        for text in self._retained.values():
            client.queue.append(text)
        self._clients[client_id] = client
        sender = asyncio.create_task(self._send_loop(client))
        try:
            async for message in connection:
                if self._is_ack(client, message):
                    continue
                try:
                    self.on_message(client_id, ip, message)
                except Exception as error:  # noqa: BLE001 - the node's hook must not end the connection
                    self.refuse(f"server error: {type(error).__name__}", str(error))
        except ConnectionClosedError as closed:
            code = closed.sent.code if closed.sent is not None else None
            if code == 1009:  # the library's "message too big"
                self.refuse("message too large", f"client {client_id}: over {MAX_MESSAGE_BYTES} bytes")
            elif code == 1011 and not client.stats.authenticated and not client.closed_as_idle:
                client.closed_as_idle = True  # the library's "keepalive ping timeout"
                self.refuse("idle connection closed", f"client {client_id} answered no ping within "
                            f"{self.idle_timeout_s / 2:g} s")
        except ConnectionClosed:
            pass
        except Exception as error:  # noqa: BLE001 - counted; the server goes on
            self.refuse(f"server error: {type(error).__name__}", str(error))
        finally:
            del self._clients[client_id]
            self._closed.append(client.stats)
            sender.cancel()

    @staticmethod
    def _is_ack(client: _Client, message) -> bool:
        """A page's frame acknowledgement, taken here (not a request for the node)."""
        if not isinstance(message, str) or len(message) > 64 or '"ack"' not in message:
            return False
        try:
            ack = json.loads(message)
            frames = ack["frames"] if ack.get("op") == "ack" else None
        except (ValueError, TypeError, KeyError, AttributeError):
            return False
        if not isinstance(frames, int) or isinstance(frames, bool):
            return False
        client.frames_acked = max(0, min(frames, client.stats.frames_sent))
        client.wake.set()
        return True

    async def _send_loop(self, client: _Client) -> None:
        from websockets.exceptions import ConnectionClosed

        client.wake.set()
        try:
            while True:
                await client.wake.wait()
                client.wake.clear()
                while client.queue:
                    client.sending_since_s = time.monotonic()
                    await client.connection.send(client.queue.popleft())
                    client.sending_since_s = None
                in_flight = (client.stats.frames_sent - client.frames_acked if client.frames_acked is not None
                             else 0)
                if client.frame is not None and in_flight < MAX_FRAMES_IN_FLIGHT:
                    frame, client.frame = client.frame, None
                    client.sending_since_s = time.monotonic()
                    client.stats.frames_sent += 1  # before: the page's acknowledgement may come back first
                    await client.connection.send(frame)  # waits while this browser's buffer is full
                    client.sending_since_s = None
        except ConnectionClosed:
            pass
        except Exception as error:  # noqa: BLE001 - counted; this client's loop ends, the server goes on
            self.refuse(f"server error: {type(error).__name__}", str(error))

    def _call(self, function, *args) -> None:
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        try:
            loop.call_soon_threadsafe(function, *args)
        except RuntimeError:
            pass  # closing

    def publish_frame(self, text: str) -> None:
        """The newest frame, to every client (thread-safe)."""
        self.frames_published += 1
        self._call(self._set_frame, text)

    def _set_frame(self, text: str) -> None:
        for client in self._clients.values():
            if client.frame is not None:
                client.stats.frames_skipped += 1
            client.frame = text
            client.wake.set()

    def send_to(self, client_id: int, text: str) -> None:
        """A message for one client, e.g. a reply (thread-safe)."""
        self._call(self._queue_for, client_id, text)

    def retain(self, key: str, text: str) -> None:
        """A message every client gets now and every new client gets on connecting (thread-safe)."""
        self._call(self._retain, key, text)

    def _retain(self, key: str, text: str) -> None:
        self._retained[key] = text
        for client_id in list(self._clients):
            self._queue_for(client_id, text)

    def _queue_for(self, client_id: int, text: str) -> None:
        client = self._clients.get(client_id)
        if client is None:
            return
        if len(client.queue) == client.queue.maxlen:
            client.stats.messages_dropped += 1
        client.queue.append(text)
        client.wake.set()

    def client_stats(self, include_closed: bool = False) -> list[ClientStats]:
        """The connected clients' figures (and the last 100 disconnected ones' with include_closed)."""
        current = [client.stats for client in list(self._clients.values())]
        return (list(self._closed) + current) if include_closed else current
