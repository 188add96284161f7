"""The web_monitor node's defences, each single message of issue 21 sent to the real node process over real
sockets (the `websockets` client): a 2 KB deeply nested array and a lone surrogate in the token are refused
with the reason, counted on the page and on /diagnostics, and the monitor goes on serving; a page of another
name (DNS rebinding) gets 403 over HTTP and WebSocket; token guesses on one socket are slowed down while the
emergency stop stays open to anyone; a flood of idle sockets does not lock a new page out."""
from __future__ import annotations

import http.client
import json
import socket
import time

import pytest

from test.helpers.ros_testing import process, ros_node
from test_web_monitor import _free_port, _wait_http

pytestmark = pytest.mark.graph
TOKEN = "arena-control-7f3a"


def _monitor(tmp_path, port: int, *params: str):
    token_file = tmp_path / "monitor.token"
    token_file.write_text(TOKEN + "\n")
    command = ["poulbot", "run", "poulbot_monitor", "web_monitor", "--ros-args", "-p", f"port:={port}",
               "-p", f"token_file:={token_file}", "-p", "idle_rate_hz:=5.0"]
    for param in params:
        command += ["-p", param]
    return process(command, tmp_path / "monitor.log")


def _replies(page, count: int, timeout_s: float = 15.0) -> list[dict]:
    replies, deadline = [], time.monotonic() + timeout_s
    while len(replies) < count:
        message = json.loads(page.recv(timeout=max(0.1, deadline - time.monotonic())))
        if message["type"] == "reply":
            replies.append(message)
    return replies


def _latest(page, kind: str, predicate, timeout_s: float = 15.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        message = json.loads(page.recv(timeout=max(0.1, deadline - time.monotonic())))
        if message["type"] == kind and predicate(message):
            return message


def test_one_deep_or_surrogate_message_is_refused_counted_and_the_monitor_goes_on(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from websockets.sync.client import connect

    from poulbot.tooling.qos import state_qos

    port = _free_port()
    diagnostics: list[DiagnosticArray] = []
    with _monitor(tmp_path, port) as monitor, ros_node("web_security_observer") as ros:
        ros.node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, state_qos())
        _wait_http(f"http://127.0.0.1:{port}/", monitor, 30.0, tmp_path / "monitor.log")
        with connect(f"ws://127.0.0.1:{port}/ws", open_timeout=5) as page:
            page.send("[" * 1000 + "]" * 1000)  # issue 21: RecursionError, no token needed
            page.send(json.dumps({"op": "pause", "request_id": 2, "token": "\ud800"}))  # issue 21: UnicodeEncodeError
            page.send(b"\xff\xfe binary garbage")
            page.send('{"op": "set_parameter", "request_id": 4, "name": "speed_mps", "token": "%s", "value": %s}'
                      % (TOKEN, "9" * 5000))
            page.send(json.dumps({"op": "get_parameters", "request_id": 5}))
            refused, parameters = [], None
            while len(refused) < 4 or parameters is None:  # get_parameters answered: the monitor still serves
                message = json.loads(page.recv(timeout=15))
                if message["type"] == "reply":
                    refused.append(message)
                elif message["type"] == "parameters" and len(refused) == 4:
                    parameters = message
            status = _latest(page, "monitor_status", lambda m: m["refused_total"] >= 4)
        assert all(not r["ok"] for r in refused), refused
        messages = " | ".join(r["message"] for r in refused)
        for reason in ("nested 1000 levels deep refused: at most 8", "lone surrogate", "not UTF-8 text",
                       "number of 5000 characters refused"):
            assert reason in messages, messages
        assert [r["request_id"] for r in refused] == [None, None, None, None]  # refused before their id was read
        assert status["requests"] == {"too deep": 1, "bad text": 2, "bad number": 1}, status

        def counted():
            values = {kv.key: int(kv.value) for d in diagnostics for s in d.status if "web_monitor" in s.name
                      for kv in s.values}
            return values if values.get("web request: too deep") == 1 and values.get("web request: bad text") == 2 \
                else None

        ros.spin_until(counted, 15.0, "the refusals on /diagnostics")
        assert monitor.poll() is None, "the monitor died"
        with connect(f"ws://127.0.0.1:{port}/ws", open_timeout=5) as page:
            assert _latest(page, "frame", lambda m: True)["type"] == "frame"  # a new page still gets frames


def _http_status(port: int, host_header: str) -> int:
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    try:
        connection.putrequest("GET", "/", skip_host=True)
        connection.putheader("Host", host_header)
        connection.endheaders()
        return connection.getresponse().status
    finally:
        connection.close()


def test_a_dns_rebinding_page_is_refused_and_configured_names_are_served(tmp_path):
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    port = _free_port()
    with _monitor(tmp_path, port, "allowed_hosts:=arena-pc.lab, 192.168.7.7") as monitor:
        _wait_http(f"http://127.0.0.1:{port}/", monitor, 30.0, tmp_path / "monitor.log")
        assert _http_status(port, f"evil.example:{port}") == 403
        assert [_http_status(port, f"{name}:{port}") for name in ("localhost", "arena-pc.lab", "192.168.7.7")] \
            == [200, 200, 200]
        # Issue 21: "Host: evil.example:PORT" with a matching Origin streamed frames.
        with pytest.raises(InvalidStatus) as rebinding:
            connect(f"ws://evil.example:{port}/ws", sock=socket.create_connection(("127.0.0.1", port), timeout=5),
                    origin=f"http://evil.example:{port}", open_timeout=5)
        assert rebinding.value.response.status_code == 403
        with connect(f"ws://arena-pc.lab:{port}/ws", sock=socket.create_connection(("127.0.0.1", port), timeout=5),
                     origin=f"http://arena-pc.lab:{port}", open_timeout=5) as page:
            assert _latest(page, "frame", lambda m: True)
    assert "serves the names" in (tmp_path / "monitor.log").read_text()


def test_token_guesses_on_one_socket_are_slowed_down_and_the_emergency_stop_needs_no_token(tmp_path):
    from websockets.sync.client import connect

    port = _free_port()
    guesses = 200
    with _monitor(tmp_path, port) as monitor:
        _wait_http(f"http://127.0.0.1:{port}/", monitor, 30.0, tmp_path / "monitor.log")
        with connect(f"ws://127.0.0.1:{port}/ws", open_timeout=5) as page:
            started = time.monotonic()
            replies = []
            # One guess after another, each as soon as the last is answered: as fast as a guesser can go (a burst
            # of 200 would overflow the client's queue of 64 messages, whose oldest are then dropped).
            for index in range(guesses):
                page.send(json.dumps({"op": "pause", "request_id": index, "token": f"guess-{index:05d}"}))
                replies += _replies(page, 1, 30.0)
            elapsed_s = time.monotonic() - started
            assert [r["request_id"] for r in replies] == list(range(guesses))
            # No token, and no behaviour node here: the emergency stop passes the gate and goes to the node.
            page.send(json.dumps({"op": "emergency_stop", "request_id": "stop"}))
            page.send(json.dumps({"op": "release_emergency_stop", "request_id": "release"}))
            estop, release = _replies(page, 2)
    checked = [r for r in replies if "wrong control token" in r["message"]]
    slowed = [r for r in replies if "refused unchecked" in r["message"]]
    print(f"\n{guesses} token guesses on one socket in {elapsed_s:.2f} s: {len(checked)} checked, {len(slowed)} "
          f"refused unchecked")
    # Delays of 0.5, 1, 2, 4 ... s after each wrong token: within the burst's time at most a handful are checked.
    allowed = 1 + sum(1 for n in range(20) if sum(0.5 * 2 ** k for k in range(n + 1)) <= elapsed_s)
    assert 1 <= len(checked) <= allowed and len(checked) + len(slowed) == guesses
    assert estop["request_id"] == "stop" and not estop["ok"]
    assert "does not answer on /behavior/emergency_stop" in estop["message"], estop  # passed the gate
    assert "needs the control token" in release["message"], release


def test_a_flood_of_idle_sockets_does_not_lock_a_new_page_out(tmp_path):
    """Issue 21: 32 idle sockets locked every new NMEA client out; here 40 against max_connections 16."""
    from websockets.sync.client import connect

    port = _free_port()
    flood = []
    with _monitor(tmp_path, port, "max_connections:=16", "handshake_timeout_s:=2.0") as monitor:
        _wait_http(f"http://127.0.0.1:{port}/", monitor, 30.0, tmp_path / "monitor.log")
        try:
            for _ in range(40):
                flood.append(socket.create_connection(("127.0.0.1", port), timeout=5))
            started = time.monotonic()
            with connect(f"ws://127.0.0.1:{port}/ws", open_timeout=10) as page:
                assert _latest(page, "hello", lambda m: True)
                assert _latest(page, "frame", lambda m: True)
                print(f"\na page among 40 idle sockets (max_connections 16) got its first frame in "
                      f"{time.monotonic() - started:.2f} s")
                status = _latest(page, "monitor_status", lambda m: m["connections"].get("idle connection evicted",
                                                                                        0) >= 24)
                assert status["connections"]["idle connection evicted"] >= 24, status
        finally:
            for sock in flood:
                sock.close()
        assert monitor.poll() is None
