"""The review page's HTTP server (the standard library's threading server): the page, the frames as JPEG, the
tracks and moments as JSON, and the corrections by POST. Bound to 127.0.0.1 unless told otherwise; every /api/
request needs the session's token (`?token=` or the X-Review-Token header), which the URL printed at start
carries. Bad input is answered 400 with {"error": what was wrong and what to do}.

    GET  /                        the page (web/index.html, review.js, review.css)
    GET  /api/info                the recording: frames, rate, size, unit, body length, files
    GET  /api/frame/N.jpg         frame N
    GET  /api/tracks              per frame, the corrected tracks [id, x_px, y_px, status]
    GET  /api/moments             the moments to check, highest score first
    GET  /api/corrections         the corrections made, with who, when, why
    GET  /api/export.csv          the corrected tracks table (what /api/apply writes)
    GET  /api/export.parquet      the same as Parquet (needs pyarrow, the `analysis` extra)
    POST /api/corrections         {action, frame|from_s, track_id[, other_track_id][, x_px, y_px], who, why}
    POST /api/undo, /api/redo     take back the last correction, or make it again
    POST /api/apply               write tracks_corrected.csv in the run folder
    POST /api/retrack             a bag's review: re-track the bag with the corrections (tracks_retracked.csv)
    POST /api/report              run `poulbot analyze` on the corrected tracks (RUN_FOLDER/report/)
    GET  /report/TOKEN/FILE       a file of that report (index.html, its figures)
"""
from __future__ import annotations

import hmac
import json
import re
import secrets
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, urlparse

from poulbot.review.corrections import CorrectionError
from poulbot.review.session import REPORT_FOLDER, ReviewSession
from poulbot.review.tracks import TracksTableError, tracks_csv_text, tracks_parquet_bytes

WEB = Path(__file__).resolve().parent / "web"
STATIC = {"/": ("index.html", "text/html; charset=utf-8"), "/review.js": ("review.js", "text/javascript"),
          "/review.css": ("review.css", "text/css")}
FRAME = re.compile(r"^/api/frame/(\d+)\.jpg$")
MAX_BODY_BYTES = 64 * 1024


class ReviewServer(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, session: ReviewSession, host: str = "127.0.0.1", port: int = 0, token: str | None = None):
        self.session = session
        self.token = token or secrets.token_urlsafe(16)
        super().__init__((host, port), ReviewHandler)

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        host = host.decode() if isinstance(host, bytes) else host
        return f"http://{host}:{port}/?token={self.token}"

    def start(self) -> threading.Thread:
        thread = threading.Thread(target=self.serve_forever, name="review-server", daemon=True)
        thread.start()
        return thread


class ReviewHandler(BaseHTTPRequestHandler):
    server: ReviewServer

    def log_message(self, format, *args) -> None:  # noqa: A002 - the base class's name
        pass  # quiet: the terminal shows the URL and the errors

    # -- answers -----------------------------------------------------------------------------------------------
    def _send(self, status: int, body: bytes, content_type: str) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def _json(self, value, status: int = HTTPStatus.OK) -> None:
        self._send(status, json.dumps(value).encode(), "application/json")

    def _error(self, status: int, message: str) -> None:
        self._json({"error": message}, status)

    def _authorised(self, query: dict) -> bool:
        given = self.headers.get("X-Review-Token") or (query.get("token") or [""])[0]
        if hmac.compare_digest(given.encode(), self.server.token.encode()):
            return True
        self._error(HTTPStatus.FORBIDDEN, "no or wrong token: open the URL `poulbot review` printed (it holds "
                                          "?token=...)")
        return False

    # -- GET ---------------------------------------------------------------------------------------------------
    def do_GET(self) -> None:  # noqa: N802 - the base class's name
        url = urlparse(self.path)
        if url.path in STATIC:
            name, content_type = STATIC[url.path]
            if not (WEB / name).is_file():
                return self._error(HTTPStatus.INTERNAL_SERVER_ERROR, f"{WEB / name} is not installed: install "
                                   f"poulbot with its package data (poulbot/review/web/), e.g. `pip install -e`")
            return self._send(HTTPStatus.OK, (WEB / name).read_bytes(), content_type)
        if url.path == "/favicon.ico":
            return self._send(HTTPStatus.NO_CONTENT, b"", "image/x-icon")
        if url.path.startswith(f"/{REPORT_FOLDER}/"):  # the token in the path: the report's own links keep it
            token, _, relative = url.path.removeprefix(f"/{REPORT_FOLDER}/").partition("/")
            if not hmac.compare_digest(token.encode(), self.server.token.encode()):
                return self._error(HTTPStatus.FORBIDDEN, "no or wrong token in the report's address")
            return self._report_file(relative)
        if not url.path.startswith("/api/"):
            return self._error(HTTPStatus.NOT_FOUND, f"{url.path}: no such page")
        if not self._authorised(parse_qs(url.query)):
            return None
        session = self.server.session
        frame = FRAME.match(url.path)
        if frame:
            try:
                return self._send(HTTPStatus.OK, session.source.frames.jpeg(int(frame.group(1))), "image/jpeg")
            except IndexError as error:
                return self._error(HTTPStatus.NOT_FOUND, str(error))
            except (OSError, ValueError) as error:  # a damaged frame: said, the server goes on
                return self._error(HTTPStatus.INTERNAL_SERVER_ERROR, str(error))
        readers = {"/api/info": session.info, "/api/tracks": session.tracks, "/api/moments": session.moments,
                   "/api/corrections": session.corrections}
        with session.lock:
            if url.path in readers:
                return self._json(readers[url.path]())
            if url.path == "/api/export.csv":
                return self._send(HTTPStatus.OK, tracks_csv_text(session.log.corrected).encode(), "text/csv")
            if url.path == "/api/export.parquet":
                try:
                    body = tracks_parquet_bytes(session.log.corrected)
                except TracksTableError as error:
                    return self._error(HTTPStatus.NOT_IMPLEMENTED, str(error))
                return self._send(HTTPStatus.OK, body, "application/vnd.apache.parquet")
        return self._error(HTTPStatus.NOT_FOUND, f"{url.path}: no such endpoint (see /api/info)")

    # -- POST --------------------------------------------------------------------------------------------------
    def do_POST(self) -> None:  # noqa: N802
        url = urlparse(self.path)
        if not self._authorised(parse_qs(url.query)):
            return None
        session = self.server.session
        actions = {"/api/corrections": None, "/api/undo": session.undo, "/api/redo": session.redo,
                   "/api/apply": session.apply, "/api/report": session.report, "/api/retrack": session.retrack}
        if url.path not in actions:
            return self._error(HTTPStatus.NOT_FOUND, f"{url.path}: no such endpoint")
        try:
            action = actions[url.path]
            if action is None:  # /api/corrections: the body is the correction
                body = self._body()
                with session.lock:
                    edit = session.add(body)
                    return self._json({"added": edit.describe(), "corrections": session.corrections()})
            with session.lock:
                result = action()
                if isinstance(result, dict):
                    if url.path == "/api/report":
                        result["url"] = f"/{REPORT_FOLDER}/{self.server.token}/index.html"
                    return self._json(result)
                return self._json({"changed": result.describe(), "corrections": session.corrections()})
        except CorrectionError as error:
            return self._error(HTTPStatus.BAD_REQUEST, str(error))

    def _report_file(self, relative: str) -> None:
        """A file of the analysis report (RUN_FOLDER/report/), never one outside it."""
        folder = (self.server.session.source.run_folder / REPORT_FOLDER).resolve()
        path = (folder / relative).resolve()
        if not path.is_relative_to(folder) or not path.is_file():
            return self._error(HTTPStatus.NOT_FOUND, f"{relative}: not a file of the report (make it first: "
                                                     f"POST /api/report)")
        types = {".html": "text/html; charset=utf-8", ".png": "image/png", ".csv": "text/csv",
                 ".json": "application/json", ".svg": "image/svg+xml"}
        return self._send(HTTPStatus.OK, path.read_bytes(), types.get(path.suffix, "application/octet-stream"))

    def _body(self) -> dict:
        try:
            length = int(self.headers.get("Content-Length", "0"))
        except ValueError:
            length = -1
        if not 0 < length <= MAX_BODY_BYTES:
            raise CorrectionError(f"the request needs a JSON body of 1 to {MAX_BODY_BYTES} bytes")
        try:
            body = json.loads(self.rfile.read(length))
        except (UnicodeDecodeError, json.JSONDecodeError) as error:
            raise CorrectionError(f"the body is not JSON: {error}") from None
        if not isinstance(body, dict):
            raise CorrectionError("the body must be a JSON object: {action, frame, track_id, ...}")
        return body
