"""The serial link over a real TCP socket (pyserial's socket:// URL): messages both ways, the greeting sent first
on every connection, loss on a closed peer or on silence, reconnection with exponential back-off."""
from __future__ import annotations

import socket
import time

import pytest

from poulbot.robot import aseba_codec as codec
from poulbot.robot.aseba_link import AsebaLink, Backoff, LinkState, check_port_url
from poulbot.robot.aseba_stream import FrameRules
from test.helpers.ros_testing import wait_for


def _server(port=0):
    server = socket.socket()
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind(("127.0.0.1", port))
    server.listen(1)
    server.settimeout(10)
    return server


def _read_exactly(connection, size):
    data = b""
    while len(data) < size:
        chunk = connection.recv(size - len(data))
        assert chunk, "peer closed early"
        data += chunk
    return data


def test_backoff_doubles_up_to_its_cap_and_restarts_after_a_connection():
    backoff = Backoff(0.1, 0.5)
    assert [backoff.next_delay() for _ in range(5)] == pytest.approx([0.1, 0.2, 0.4, 0.5, 0.5])
    backoff.reset()
    assert backoff.next_delay() == pytest.approx(0.1)
    backoff.max_s = 0.15  # lowered live: the next delay respects it at once
    assert backoff.next_delay() == pytest.approx(0.15)
    with pytest.raises(ValueError, match=r"0 < initial \(2\) <= max \(1\)"):
        Backoff(2, 1)


@pytest.mark.parametrize("url, problem", [
    ("socket://host", "socket://HOST:PORT"), ("socket://host:0", "PORT in 1..65535"),
    ("nonsense://x", "not usable by pyserial"), ("", "empty")])
def test_unusable_urls_are_refused_before_any_attempt(url, problem):
    with pytest.raises(ValueError, match=problem):
        check_port_url(url)


def test_link_greets_first_exchanges_messages_and_reconnects_after_the_peer_returns():
    server = _server()
    port = server.getsockname()[1]
    greeting = codec.user_event(0, [0, 0])
    link = AsebaLink(f"socket://127.0.0.1:{port}", rules=FrameRules({16: 4}), backoff=Backoff(0.05, 0.2),
                     on_connected=lambda l: l.send(greeting)).start()
    try:
        connection, _ = server.accept()
        connection.settimeout(10)
        assert _read_exactly(connection, 10) == greeting.encode()
        assert link.send(codec.user_event(5, [7, -7]))
        assert _read_exactly(connection, 10) == codec.user_event(5, [7, -7]).encode()
        battery = codec.user_event(16, [3900, 800], source=1)
        connection.sendall(battery.encode())
        wait_for(lambda: any(e.message == battery for e in link.poll()), 10.0, "the battery event")

        # The peer goes away: the link reports the loss, refuses to send, and retries with back-off.
        connection.close()
        server.close()
        wait_for(lambda: link.status.state is LinkState.LOST, 10.0, "the loss")
        assert not link.send(greeting)
        wait_for(lambda: link.status.attempt >= 3, 10.0, "three failed attempts")
        assert link.status.retry_in_s == pytest.approx(0.2)  # 0.05 (after the loss), 0.1, 0.2, capped

        server = _server(port)
        connection, _ = server.accept()
        connection.settimeout(10)
        assert _read_exactly(connection, 10) == greeting.encode()  # the first thing on the new connection
        wait_for(lambda: link.connected, 10.0, "connected again")
        assert link.connections == 2
    finally:
        link.close()
        server.close()


def test_silence_counts_as_a_lost_link():
    server = _server()
    link = AsebaLink(f"socket://127.0.0.1:{server.getsockname()[1]}", backoff=Backoff(5.0, 5.0),
                     silence_timeout_s=0.3).start()
    try:
        connection, _ = server.accept()
        started = time.monotonic()
        wait_for(lambda: link.status.state is LinkState.LOST, 10.0, "the silence timeout")
        assert time.monotonic() - started >= 0.25 and "nothing received for 0.3 s" in link.status.reason
        connection.close()
    finally:
        link.close()
        server.close()


def test_an_error_in_the_link_thread_is_counted_reported_as_a_loss_and_the_link_reconnects():
    """The link thread is no rclpy callback: an exception there (here the greeting callback's, once) must not
    end it silently."""
    server = _server()
    calls = []

    def greet(link):
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError("greeting failed")
        link.send(codec.user_event(0, [0, 0]))

    link = AsebaLink(f"socket://127.0.0.1:{server.getsockname()[1]}", backoff=Backoff(0.05, 0.2),
                     on_connected=greet).start()
    try:
        first, _ = server.accept()
        second, _ = server.accept()
        second.settimeout(10)
        assert _read_exactly(second, 10) == codec.user_event(0, [0, 0]).encode()
        assert link.thread_errors.counts == {"RuntimeError in the link thread": 1}
        assert "greeting failed" in link.last_thread_error
        reasons = [e.status.reason for e in link.poll() if e.status is not None]
        assert "internal error in the link thread: RuntimeError: greeting failed" in reasons
        wait_for(lambda: link.connected, 10.0, "connected again")
        first.close()
        second.close()
    finally:
        link.close()
        server.close()
