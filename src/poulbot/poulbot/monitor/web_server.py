"""The web monitor's server, without ROS: one port serves the page's static files over HTTP and the live data
over a WebSocket (`/ws`), from an asyncio loop in a thread of its own, so that the ROS executor never waits
for a browser.

Each client gets the newest frame only: a slow browser skips frames (counted) instead of queueing them, and
the graph never slows down for it. Replies and retained messages (the parameter list) are queued, bounded."""
from __future__ import annotations

import asyncio
import collections
import itertools
import mimetypes
import threading
from dataclasses import dataclass, field
from http import HTTPStatus
from pathlib import Path
from typing import Callable
from urllib.parse import urlsplit

WEBSOCKET_PATH = "/ws"
# Only these parts of the web folder are served (the page, its modules, three.js from the npm install).
SERVED_PREFIXES = ("js/", "css/", "node_modules/three/build/", "node_modules/three/examples/jsm/")
SERVED_TOP_LEVEL = (".html", ".css", ".js", ".png", ".ico")
MAX_MESSAGE_BYTES = 8192
MAX_QUEUED_MESSAGES = 64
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


@dataclass
class _Client:
    connection: object
    stats: ClientStats
    frame: str | None = None
    queue: collections.deque = field(default_factory=lambda: collections.deque(maxlen=MAX_QUEUED_MESSAGES))
    wake: asyncio.Event = field(default_factory=asyncio.Event)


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
    """HTTP + WebSocket server in its own thread. `on_message(client_id, text)` is called in the server's
    thread for every message a page sends; `publish_frame`, `send_to` and `retain` may be called from any
    thread."""

    def __init__(self, web_root: Path, host: str = "127.0.0.1", port: int = 8080,
                 on_message: Callable[[int, str], None] | None = None):
        self.web_root = Path(web_root)
        self.host, self.port = host, port
        self.on_message = on_message or (lambda client_id, text: None)
        self.frames_published = 0
        self.http_requests = 0
        self.http_refused = 0
        self.websocket_refused = 0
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
        if self._loop is not None and self._stop is not None and not self._loop.is_closed():
            try:
                self._loop.call_soon_threadsafe(lambda: self._stop.done() or self._stop.set_result(None))
            except RuntimeError:
                pass  # the loop already ended
        if self._thread is not None:
            self._thread.join(timeout=5.0)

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
        async with serve(self._handle, self.host, self.port, process_request=self._process_request,
                         max_size=MAX_MESSAGE_BYTES, ping_interval=20, ping_timeout=20,
                         server_header=None) as server:
            self.port = server.sockets[0].getsockname()[1]
            self._ready.set()
            await self._stop

    # --- HTTP: the static page ---------------------------------------------------------------------------------
    def _process_request(self, connection, request):
        from websockets.datastructures import Headers
        from websockets.http11 import Response

        self.http_requests += 1
        path = request.path.split("?", 1)[0]
        if path == WEBSOCKET_PATH:
            # A page from another site open in the operator's browser must not read the arena (or try tokens):
            # browsers send the page's Origin, which must name this server.
            origin = request.headers.get("Origin")
            if origin is not None and urlsplit(origin).netloc != request.headers.get("Host"):
                self.websocket_refused += 1
                return connection.respond(HTTPStatus.FORBIDDEN, f"WebSocket refused: the page comes from {origin}, "
                                                                f"not from this monitor\n")
            return None  # go on with the WebSocket handshake
        file = resolve_static(self.web_root, path)
        if file is None:
            self.http_refused += 1
            hint = ""
            if path.startswith("/node_modules/"):
                hint = " (three.js is installed by the build: run `make build`, which runs npm ci in web/)"
            return connection.respond(HTTPStatus.NOT_FOUND, f"not found: {path}{hint}\n")
        body = file.read_bytes()
        content_type = (CONTENT_TYPES.get(file.suffix) or mimetypes.guess_type(file.name)[0]
                        or "application/octet-stream")
        headers = Headers([("Content-Type", content_type), ("Content-Length", str(len(body))),
                           ("Cache-Control", "no-cache"), ("Connection", "close"),
                           ("X-Content-Type-Options", "nosniff")])
        return Response(200, "OK", headers, body)

    # --- WebSocket: the live data ------------------------------------------------------------------------------
    async def _handle(self, connection) -> None:
        from websockets.exceptions import ConnectionClosed

        client_id = next(self._ids)
        address = connection.remote_address
        client = _Client(connection, ClientStats(client_id, f"{address[0]}:{address[1]}" if address else "?"))
        for text in self._retained.values():
            client.queue.append(text)
        self._clients[client_id] = client
        sender = asyncio.create_task(self._send_loop(client))
        try:
            async for message in connection:
                self.on_message(client_id, message if isinstance(message, str) else message.decode("utf-8",
                                                                                                    "replace"))
        except ConnectionClosed:
            pass
        finally:
            del self._clients[client_id]
            self._closed.append(client.stats)
            sender.cancel()

    async def _send_loop(self, client: _Client) -> None:
        from websockets.exceptions import ConnectionClosed

        client.wake.set()
        try:
            while True:
                await client.wake.wait()
                client.wake.clear()
                while client.queue:
                    await client.connection.send(client.queue.popleft())
                if client.frame is not None:
                    frame, client.frame = client.frame, None
                    await client.connection.send(frame)  # waits while this browser's buffer is full
                    client.stats.frames_sent += 1
        except ConnectionClosed:
            pass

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
