"""The monitor's servers (NMEA, web page) each run an asyncio loop in a thread of their own, serving until a
future of that loop is resolved: the one way to stop such a server from another thread."""
from __future__ import annotations

import asyncio
import threading


def _resolve(future: asyncio.Future) -> None:
    """Resolve `future` (the server's stop signal) unless it is already."""
    if not future.done():
        future.set_result(None)


def stop_serving(loop: asyncio.AbstractEventLoop | None, stop: asyncio.Future | None,
                 thread: threading.Thread | None, join_timeout_s: float = 5.0) -> None:
    """From any thread but the server's: resolve `stop` in `loop` (nothing if the loop never started or has
    ended), then wait up to join_timeout_s for the server's `thread` to end."""
    if loop is not None and stop is not None:
        try:
            loop.call_soon_threadsafe(_resolve, stop)
        except RuntimeError:  # the loop already ended
            pass
    if thread is not None:
        thread.join(timeout=join_timeout_s)
