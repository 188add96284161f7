"""The web monitor's defences without ROS: the request gate (a deep or non-text request refused and counted, the
emergency stop open to anyone and its release behind the token, wrong tokens slowed down per address) and the
server on real sockets (Host names checked against DNS rebinding, oversized messages, connections that send
nothing, a flood of idle sockets that must not lock a new page out)."""
from __future__ import annotations

import http.client
import json
import socket
import time

import pytest

from poulbot.monitor.web_control import (MAX_NESTING, ControlToken, RequestError, RequestGate, TokenBackoff,
                                         nesting_depth, parse_request)
from poulbot.monitor.web_server import MonitorServer, host_name, served_names
from test.helpers.ros_testing import wait_for

SECRET = "correct-horse-battery"
DEEP = "[" * 1000 + "]" * 1000  # issue 21: 2 KB that raised RecursionError in the parser


def _gate(secret: str | None = SECRET) -> RequestGate:
    return RequestGate(ControlToken(secret, "test"), TokenBackoff(first_delay_s=0.5, max_delay_s=30.0))


def _refused(gate: RequestGate, text, address="127.0.0.1", now_s=0.0) -> RequestError:
    before = gate.refusals.total
    with pytest.raises(RequestError) as refused:
        gate.admit(text, address, now_s)
    assert gate.refusals.total == before + 1 and gate.refusals.counts[refused.value.kind] >= 1
    return refused.value


# --- the gate ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("text", [DEEP, '{"op": "pause", "value": ' + DEEP + "}", "{" * 5000,
                                  '{"op":"pause","a":' * 300])
def test_a_deeply_nested_request_is_refused_as_too_deep_without_a_token(text):
    for gate in (_gate(), _gate(None)):  # with a token and view only alike
        refused = _refused(gate, text)
        assert refused.kind == "too deep" and "at most 8" in str(refused)


def test_nesting_is_measured_outside_strings_and_a_shallow_request_passes():
    assert nesting_depth('{"a": "[[[[[[[[[[[[[[[[[[[[", "b": [1, [2]]}') == 3
    assert nesting_depth(r'{"a": "\"[[[[[[[[[[[[[[[[["}') == 1
    value = "[" * (MAX_NESTING - 1) + "]" * (MAX_NESTING - 1)
    assert parse_request('{"op": "get_parameters", "value": ' + value + "}").op == "get_parameters"


@pytest.mark.parametrize("field", ["token", "name", "text", "request_id", "op", "unknown"])
def test_a_lone_surrogate_anywhere_is_refused_as_bad_text(field):
    message = {"op": "pause", "token": SECRET, "name": "x", field: "\ud800"}
    refused = _refused(_gate(), json.dumps(message))  # json.dumps writes it as the escape \ud800
    assert refused.kind == "bad text" and "surrogate" in str(refused)
    assert _refused(_gate(), json.dumps({"op": "pause", "\udfff": 1})).kind == "bad text"  # in a key too


@pytest.mark.parametrize("text, kind, reason", [
    (b"\xff\xfe{}", "bad text", "not UTF-8"),
    ('{"op": "set_parameter", "name": "speed_mps", "value": ' + "9" * 5000 + "}", "bad number", "at most 32"),
    ('{"op": "set_parameter", "name": "speed_mps", "value": 1e999}', "bad number", "finite"),
    ('{"op": "set_parameter", "name": "speed_mps", "value": NaN}', "bad number", "NaN"),
    ('{"op": "pause", "request_id": true}', "bad field", "request_id"),
    ('{"op": "pause", "token": "' + "x" * 300 + '"}', "bad field", "at most 256"),
    ('{"op": "emergency_stop", "engaged": "no"}', "bad field", "'engaged'"),
    ("x" * 9000, "too large", "at most 8192"),
    ('{"op": "reboot"}', "unknown op", "emergency_stop"),
])
def test_other_malformed_requests_are_refused_with_their_kind_and_reason(text, kind, reason):
    refused = _refused(_gate(), text)
    assert refused.kind == kind and reason in str(refused), str(refused)


def test_the_emergency_stop_needs_no_token_and_its_release_does():
    for gate in (_gate(), _gate(None)):
        assert gate.admit('{"op": "emergency_stop"}', "127.0.0.1", 0.0).op == "emergency_stop"
        assert gate.admit('{"op": "emergency_stop", "token": "wrong"}', "127.0.0.1", 0.0).op == "emergency_stop"
    gate = _gate()
    assert _refused(gate, '{"op": "release_emergency_stop"}').kind == "no token"
    assert _refused(gate, '{"op": "emergency_stop", "engaged": false}').kind == "no token"
    assert _refused(_gate(None), f'{{"op": "release_emergency_stop", "token": "{SECRET}"}}').kind == "view only"
    release = gate.admit(f'{{"op": "emergency_stop", "engaged": false, "token": "{SECRET}"}}', "127.0.0.1", 0.0)
    assert release.op == "release_emergency_stop"


def test_wrong_tokens_slow_their_address_down_with_growing_delays_and_the_estop_stays_open():
    gate, now_s = _gate(), 100.0
    delays = []
    for _ in range(8):
        now_s += 60.0  # each guess after its delay
        refused = _refused(gate, '{"op": "pause", "token": "guess-guess"}', "10.0.0.7", now_s)
        assert refused.kind == "wrong token"
        delays.append(gate.backoff.wait_s("10.0.0.7", now_s))
    assert delays == [0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 30.0, 30.0]
    # Within the delay even the right token is not checked; other addresses are not slowed; e-stop always works.
    refused = _refused(gate, f'{{"op": "pause", "token": "{SECRET}"}}', "10.0.0.7", now_s + 29.0)
    assert refused.kind == "token rate limited" and "try again in 1.0 s" in str(refused)
    assert gate.admit(f'{{"op": "pause", "token": "{SECRET}"}}', "10.0.0.8", now_s).op == "pause"
    assert gate.admit('{"op": "emergency_stop"}', "10.0.0.7", now_s).op == "emergency_stop"
    # After the delay the right token passes and clears the address.
    assert gate.admit(f'{{"op": "pause", "token": "{SECRET}"}}', "10.0.0.7", now_s + 30.0).op == "pause"
    assert gate.backoff.failures("10.0.0.7") == 0


def test_two_thousand_guesses_take_hours_not_seconds():
    """Issue 21: 2,000 tokens were tried on one socket without delay. A burst of 2,000 within 2 s has 3 of them
    checked (at 0, 0.5 and 1.5 s); a guesser who waits out every delay needs over 16 hours for 2,000."""
    gate = _gate()
    kinds = []
    for index in range(2000):
        try:
            gate.admit(json.dumps({"op": "pause", "token": f"guess-{index:05d}"}), "127.0.0.1", index * 1e-3)
        except RequestError as error:
            kinds.append(error.kind)
    assert kinds.count("wrong token") == 3 and kinds.count("token rate limited") == 1997
    assert gate.refusals.counts == {"wrong token": 3, "token rate limited": 1997}
    patient, now_s = _gate(), 0.0
    for index in range(2000):
        now_s += patient.backoff.wait_s("127.0.0.1", now_s)
        assert _refused(patient, json.dumps({"op": "pause", "token": f"guess-{index:05d}"}), now_s=now_s).kind \
            == "wrong token"
    assert now_s > 16 * 3600


# --- the server on real sockets ---------------------------------------------------------------------------------
def _web_root(tmp_path):
    (tmp_path / "index.html").write_text("<!doctype html><title>monitor</title>")
    return tmp_path


def _http_status(port: int, host_header: str, path: str = "/") -> int:
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    try:
        connection.putrequest("GET", path, skip_host=True)
        connection.putheader("Host", host_header)
        connection.endheaders()
        return connection.getresponse().status
    finally:
        connection.close()


def test_host_names_are_parsed_and_the_served_names_are_loopback_the_bound_address_and_the_configured_ones():
    assert [host_name(h) for h in ("localhost:8080", "[::1]:8080", "Arena-PC.lab.", "127.0.0.1", "", None,
                                   "a:b:c")] == ["localhost", "::1", "arena-pc.lab", "127.0.0.1", None, None, "a:b:c"]
    names = served_names("0.0.0.0", ["arena-pc.lab:8080", "192.168.1.20"])
    assert {"localhost", "127.0.0.1", "::1", "arena-pc.lab", "192.168.1.20"} <= names and "0.0.0.0" not in names
    assert "10.1.2.3" in served_names("10.1.2.3")


def test_a_dns_rebinding_host_is_refused_over_http_and_websocket_and_counted(tmp_path):
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    refused = []
    server = MonitorServer(_web_root(tmp_path), "127.0.0.1", 0, allowed_hosts=["arena-pc.lab"],
                           on_refusal=lambda kind, detail: refused.append(kind))
    server.start()
    try:
        port = server.port
        assert _http_status(port, f"evil.example:{port}") == 403
        assert _http_status(port, f"localhost:{port}") == 200 and _http_status(port, f"arena-pc.lab:{port}") == 200
        assert _http_status(port, f"127.0.0.1:{port}") == 200
        # Issue 21: "Host: evil.example:PORT" with a matching Origin streamed frames.
        with pytest.raises(InvalidStatus) as rebinding:
            connect(f"ws://evil.example:{port}/ws", sock=socket.create_connection(("127.0.0.1", port), timeout=5),
                    origin=f"http://evil.example:{port}", open_timeout=5)
        assert rebinding.value.response.status_code == 403
        assert b"'evil.example'" in rebinding.value.response.body and b"allowed_hosts" in rebinding.value.response.body
        with pytest.raises(InvalidStatus) as two_hosts:  # a second Host header does not smuggle one through
            connect(f"ws://127.0.0.1:{port}/ws", additional_headers={"Host": f"evil.example:{port}"},
                    open_timeout=5)
        assert two_hosts.value.response.status_code == 403
        with connect(f"ws://127.0.0.1:{port}/ws", open_timeout=5, origin=f"http://127.0.0.1:{port}") as page:
            server.publish_frame('{"type": "frame"}')
            assert json.loads(page.recv(timeout=5)) == {"type": "frame"}
        assert server.refusals.counts["host refused"] == 3 and refused.count("host refused") == 3
    finally:
        server.close()


def test_an_oversized_message_closes_only_its_connection_and_is_counted(tmp_path):
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    received = []
    server = MonitorServer(_web_root(tmp_path), "127.0.0.1", 0,
                           on_message=lambda client_id, address, text: received.append((address, text)))
    server.start()
    try:
        with connect(f"ws://127.0.0.1:{server.port}/ws", open_timeout=5) as page:
            page.send("x" * 100_000)
            with pytest.raises(ConnectionClosed):
                page.recv(timeout=5)
        with connect(f"ws://127.0.0.1:{server.port}/ws", open_timeout=5) as page:
            page.send(b"\xff binary")
            wait_for(lambda: received, 5.0, "the binary message relayed")
        assert received == [("127.0.0.1", b"\xff binary")]  # bytes as they came: the gate refuses non-UTF-8
        wait_for(lambda: server.refusals.counts.get("message too large") == 1, 5.0, "the oversized message counted")
    finally:
        server.close()


def test_a_flood_of_idle_sockets_does_not_lock_a_new_page_out_and_they_time_out(tmp_path):
    """Issue 21: 32 idle sockets locked every new NMEA client out. Here 3 x max_connections raw sockets that
    never send a request: a page still connects and gets its frames, the flood is evicted and times out."""
    from websockets.sync.client import connect

    server = MonitorServer(_web_root(tmp_path), "127.0.0.1", 0, max_connections=8, handshake_timeout_s=1.0)
    server.start()
    flood = []
    try:
        for _ in range(24):
            flood.append(socket.create_connection(("127.0.0.1", server.port), timeout=5))
        wait_for(lambda: server.refusals.counts.get("idle connection evicted", 0) >= 16, 5.0, "the flood evicted")
        with connect(f"ws://127.0.0.1:{server.port}/ws", open_timeout=5) as page:
            server.publish_frame('{"type": "frame", "sequence": 1}')
            assert json.loads(page.recv(timeout=5))["sequence"] == 1
            # The rest of the flood times out (no request within handshake_timeout_s); the page stays.
            wait_for(lambda: len(server._open) == 1, 5.0, "the idle ones closed")
            counts = server.refusals.counts
            assert counts["idle connection evicted"] + counts["no request in time"] == 24, counts  # each once
            server.publish_frame('{"type": "frame", "sequence": 2}')
            assert json.loads(page.recv(timeout=5))["sequence"] == 2
        print(f"\nflood of 24 idle sockets at max_connections=8: {server.refusals.summary()}")
    finally:
        for sock in flood:
            sock.close()
        server.close()


def test_a_websocket_that_never_reads_is_closed_when_idle_but_one_that_showed_the_token_is_kept(tmp_path):
    from test_web_state import _stuck_websocket

    server = MonitorServer(_web_root(tmp_path), "127.0.0.1", 0, idle_timeout_s=1.0)
    server.start()
    stuck, kept = _stuck_websocket(server.port), _stuck_websocket(server.port)
    try:
        wait_for(lambda: len(server.client_stats()) == 2, 5.0, "both clients connected")
        server.authenticated(max(s.client_id for s in server.client_stats()))
        # Frames keep coming (the node pushes at least idle_rate_hz); neither client reads them.
        deadline = time.monotonic() + 10.0
        while not server.refusals.counts.get("idle connection closed") and time.monotonic() < deadline:
            server.publish_frame(json.dumps({"type": "frame", "pad": "x" * 50_000}))
            time.sleep(0.05)
        assert server.refusals.counts.get("idle connection closed") == 1, server.refusals.summary()
        wait_for(lambda: len(server.client_stats()) == 1, 5.0, "the idle client gone")
        assert server.client_stats()[0].authenticated
    finally:
        stuck.close()
        kept.close()
        server.close()
