"""The web monitor's core without ROS: the frame the page draws, the parameter panel's checks, the control
token, the page's requests, and the HTTP + WebSocket server with a real client."""
import base64
import json
import math
import os
import socket
import time
import urllib.error
import urllib.request

import pytest

from poulbot.arena import Arena
from poulbot.monitor.web_control import (MAX_REQUEST_BYTES, ControlToken, ParameterInfo, ParameterPanel,
                                         RequestError, parse_request)
from poulbot.monitor.web_server import MonitorServer, resolve_static
from poulbot.monitor.web_state import ArenaMonitor, BehaviorView, ChickView, EventView, GroupView, rgb_hex


def test_a_frame_carries_walls_robots_chicks_with_trails_group_and_events_as_strict_json():
    monitor = ArenaMonitor(Arena(size_m=3.0), trail_length=3, event_count=2)
    for frame in range(5):
        monitor.update_chicks(frame, 10.0 + frame * 0.1, [ChickView(7, 0.1 * frame, 1.0), ChickView(9, 2.0, 2.0)])
    monitor.update_robot_pose("poulbot1", (1.2, 0.8, math.pi / 2))
    monitor.update_robot("poulbot1", link="simulated", battery_voltage_v=4.1, led_colors=["#ff0000"] * 72)
    monitor.update_group(GroupView(2, 1.1, 1.5, 0.6, 0.9))
    monitor.update_behavior(BehaviorView("poulbot1", "group_test", "leading", "goal_following", 2, 4, True))
    for index in range(3):
        monitor.add_event(EventView(float(index), "info", f"event {index}"))
    frame = json.loads(monitor.encode_frame())
    assert frame["frame_number"] == 4 and frame["stamp_s"] == 10.4
    assert frame["arena"]["walls"][0] == [[0.0, 0.0], [3.0, 0.0]] and len(frame["arena"]["walls"]) == 4
    chick = next(c for c in frame["chicks"] if c["id"] == 7)
    assert chick["trail"] == [[0.2, 1.0], [0.3, 1.0], [0.4, 1.0]]  # the last 3 positions, oldest first
    robot = frame["robots"][0]
    assert robot["heading_rad"] == round(math.pi / 2, 4) and robot["pose_ok"] and robot["link"] == "simulated"
    assert robot["battery_fraction"] is None  # unknown: null, never NaN (which JSON cannot carry)
    assert frame["group"]["centre_m"] == [1.1, 1.5] and frame["group"]["dispersion_m"] == 0.6
    assert frame["behavior"]["trial"] == 2 and frame["behavior"]["trials_total"] == 4
    assert [e["description"] for e in frame["events"]] == ["event 2", "event 1"]  # newest first, bounded
    assert frame["events_total"] == 3


def test_trails_of_chicks_gone_for_long_are_forgotten_and_invalid_positions_dropped():
    monitor = ArenaMonitor(trail_length=10, forget_after_frames=3)
    monitor.update_chicks(0, 0.0, [ChickView(1, 1.0, 1.0), ChickView(2, math.nan, 1.0)])
    assert [c.id for c in monitor.chicks] == [1]
    for frame in range(1, 3):
        monitor.update_chicks(frame, 0.0, [])
    assert 1 in monitor.trails
    monitor.update_chicks(3, 0.0, [])
    assert 1 not in monitor.trails
    with pytest.raises(AttributeError, match="no field 'speed'"):
        monitor.update_robot("poulbot1", speed=1.0)


def test_group_without_chicks_has_no_centre_and_led_colours_are_clipped_hex():
    assert ArenaMonitor().snapshot()["group"]["centre_m"] is None
    assert rgb_hex(1.0, 0.5, 0.0) == "#ff8000" and rgb_hex(2.0, -1.0, math.nan) == "#ff0000"


PANEL = ParameterPanel.of("/behavior", [
    ParameterInfo("speed_mps", "double", 0.08, "cruising speed", range=(0.0, 0.3)),
    ParameterInfo("trials", "integer", 4, "trials", range=(0, 10000), step=1),
    ParameterInfo("robot_id", "string", "poulbot1", read_only=True),
    ParameterInfo("tick_on_pose", "bool", True),
    ParameterInfo("robot_ids", "string_array", ["a"]),
])


@pytest.mark.parametrize("name, value, reason", [
    ("speed_mps", 0.5, "speed_mps = 0.5 is outside its range 0 .. 0.3"),
    ("speed_mps", "fast", "speed_mps must be a number, got 'fast'"),
    ("speed_mps", True, "must be a number"),
    ("speed_mps", float("nan"), "must be a number"),
    ("trials", 2.5, "trials must be an integer"),
    ("robot_id", "poulbot2", "'robot_id' is read-only"),
    ("tick_on_pose", 1, "must be true or false"),
    ("robot_ids", ["b"], "the panel edits only"),
    ("no_such", 1, "/behavior has no parameter 'no_such'"),
])
def test_the_panel_refuses_bad_values_with_the_reason(name, value, reason):
    with pytest.raises(RequestError, match=reason.replace(".", r"\.").replace("(", r"\(")):
        PANEL.check(name, value)


def test_the_panel_converts_accepted_values_to_the_parameter_type_and_lists_ranges():
    assert PANEL.check("speed_mps", 0) == 0.0 and isinstance(PANEL.check("speed_mps", 0), float)
    assert PANEL.check("trials", 7.0) == 7 and isinstance(PANEL.check("trials", 7.0), int)
    listed = json.loads(PANEL.encode())
    speed = next(p for p in listed["parameters"] if p["name"] == "speed_mps")
    assert speed["range"] == [0.0, 0.3] and speed["type"] == "double" and not speed["read_only"]


def test_the_token_comes_from_a_file_and_a_wrong_or_missing_one_is_refused(tmp_path):
    path = tmp_path / "token"
    path.write_text("correct-horse-battery\n")
    token = ControlToken.from_file(path)
    assert token.refusal("correct-horse-battery") is None
    assert "wrong control token" in token.refusal("correct-horse")
    assert "needs the control token" in token.refusal("")
    assert "view only" in ControlToken.from_file("").refusal("anything")
    with pytest.raises(FileNotFoundError, match="missing.*create it"):
        ControlToken.from_file(tmp_path / "missing")
    path.write_text("short\n")
    with pytest.raises(ValueError, match="at least 8 characters"):
        ControlToken.from_file(path)


@pytest.mark.parametrize("raw, reason", [
    ("not json", "not JSON"), ("[1, 2]", "JSON object"), ('{"op": "reboot"}', "unknown op 'reboot'"),
    ('{"op": "set_parameter", "name": "x"}', "needs 'name' and 'value'"),
    ('{"op": "start", "token": 5}', "'token' must be a string"),
    ("x" * (MAX_REQUEST_BYTES + 1), "at most"),
])
def test_malformed_requests_are_refused_with_a_reason(raw, reason):
    with pytest.raises(RequestError, match=reason):
        parse_request(raw)


def test_a_request_is_parsed():
    request = parse_request('{"op": "set_parameter", "request_id": 3, "token": "t", "name": "speed_mps", '
                            '"value": 0.1}')
    assert (request.op, request.request_id, request.name, request.value) == ("set_parameter", 3, "speed_mps", 0.1)


def _web_root(tmp_path):
    (tmp_path / "js").mkdir()
    (tmp_path / "index.html").write_text("<!doctype html><title>monitor</title>")
    (tmp_path / "js" / "main.js").write_text("export const x = 1;")
    (tmp_path / "secret.txt").write_text("not served")
    return tmp_path


def test_only_the_page_files_are_served(tmp_path):
    root = _web_root(tmp_path)
    assert resolve_static(root, "/") == (root / "index.html").resolve()
    assert resolve_static(root, "/js/main.js?v=2") == (root / "js" / "main.js").resolve()
    for refused in ("/secret.txt", "/../etc/passwd", "/js/../secret.txt", "/node_modules/other/x.js", "/js/none.js"):
        assert resolve_static(root, refused) is None, refused


def test_the_server_serves_the_page_and_pushes_the_newest_frame_and_relays_requests(tmp_path):
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    received = []
    server = MonitorServer(_web_root(tmp_path), "127.0.0.1", 0, on_message=lambda cid, address, text: received.append(text))
    server.start()
    try:
        base = f"http://127.0.0.1:{server.port}"
        with urllib.request.urlopen(f"{base}/js/main.js", timeout=5) as response:
            assert response.headers["Content-Type"].startswith("text/javascript")  # module scripts need it
            assert response.read() == b"export const x = 1;"
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(f"{base}/secret.txt", timeout=5)
        assert refused.value.code == 404
        server.retain("parameters", '{"type": "parameters"}')
        with connect(f"ws://127.0.0.1:{server.port}/ws", open_timeout=5) as socket:
            assert json.loads(socket.recv(timeout=5))["type"] == "parameters"  # retained: sent on connecting
            for index in range(3):
                server.publish_frame(json.dumps({"type": "frame", "sequence": index}))
            frames = []
            while not frames or frames[-1]["sequence"] != 2:
                frames.append(json.loads(socket.recv(timeout=5)))
            assert [f["sequence"] for f in frames] == sorted(f["sequence"] for f in frames)  # never an older one
            socket.send('{"op": "pause"}')
            client_id = server.client_stats()[0].client_id
            server.send_to(client_id, '{"type": "reply"}')
            assert json.loads(socket.recv(timeout=5)) == {"type": "reply"}
        deadline = time.monotonic() + 5.0
        while not received and time.monotonic() < deadline:
            time.sleep(0.01)
        assert received == ['{"op": "pause"}']
        with pytest.raises(InvalidStatus) as other_site:
            connect(f"ws://127.0.0.1:{server.port}/ws", origin="http://example.org", open_timeout=5)
        assert other_site.value.response.status_code == 403 and server.websocket_refused == 1
    finally:
        server.close()


def test_a_taken_port_is_a_clear_error(tmp_path):
    first = MonitorServer(_web_root(tmp_path), "127.0.0.1", 0)
    first.start()
    try:
        with pytest.raises(OSError):
            MonitorServer(tmp_path, "127.0.0.1", first.port).start()
    finally:
        first.close()


def _stuck_websocket(port: int) -> socket.socket:
    """A WebSocket client that completes the handshake request and then never reads anything."""
    stuck = socket.socket()
    stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    stuck.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    stuck.sendall(f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                  f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode())
    return stuck


def test_a_browser_that_never_reads_skips_frames_and_does_not_hold_back_the_others(tmp_path):
    """A stuck page costs one frame slot, not a queue: frames replace each other for it, the others get every
    newest frame, and publishing never waits."""
    from websockets.sync.client import connect

    server = MonitorServer(_web_root(tmp_path), "127.0.0.1", 0)
    server.start()
    frame_bytes = 200_000  # big frames fill the stuck client's socket buffers quickly
    stuck = _stuck_websocket(server.port)
    try:
        with connect(f"ws://127.0.0.1:{server.port}/ws", open_timeout=5, max_size=2**22) as reader:
            deadline = time.monotonic() + 5.0
            while len(server.client_stats()) < 2 and time.monotonic() < deadline:
                time.sleep(0.01)
            stuck_id = min(s.client_id for s in server.client_stats())
            received, publish_s = [], []
            for index in range(200):
                frame = json.dumps({"type": "frame", "sequence": index, "pad": "x" * frame_bytes})
                started = time.perf_counter()
                server.publish_frame(frame)
                publish_s.append(time.perf_counter() - started)
                # The reading page takes what is there, as a browser would between two frames.
                try:
                    while True:
                        received.append(json.loads(reader.recv(timeout=0.002))["sequence"])
                except TimeoutError:
                    pass
            while not received or received[-1] != 199:
                received.append(json.loads(reader.recv(timeout=5))["sequence"])
            stats = {s.client_id: s for s in server.client_stats()}
        stuck_stats = stats[stuck_id]
        reader_stats = next(s for i, s in stats.items() if i != stuck_id)
        print(f"\n200 frames of {frame_bytes / 1e3:.0f} kB: reading client got {len(received)} "
              f"({reader_stats.frames_skipped} skipped), stuck client sent {stuck_stats.frames_sent} and skipped "
              f"{stuck_stats.frames_skipped}; publish_frame took at most {max(publish_s) * 1e3:.2f} ms")
        assert received == sorted(received) and len(received) >= 150
        assert stuck_stats.frames_skipped >= 150 and stuck_stats.frames_sent <= 50
        # Handing a frame over never waits for a client (a blocked send would hang here for good); what it
        # costs is the GIL, shared with the server thread's sends.
        assert max(publish_s) < 0.25 and sorted(publish_s)[len(publish_s) // 2] < 0.005
    finally:
        stuck.close()
        server.close()


def test_each_robot_keeps_its_own_behaviour_status():
    monitor = ArenaMonitor()
    for robot in ("poulbot1", "poulbot2"):
        monitor.robot(robot)
    monitor.update_behavior(BehaviorView("poulbot2", "leadership_test", "resting", "rest", 1, 2, True))
    monitor.update_behavior(BehaviorView("poulbot1", "leadership_test", "leading", "goal_following", 2, 2, True))
    monitor.update_behavior(BehaviorView("poulbot2", "leadership_test", "leading", "goal_following", 2, 2, True))
    frame = json.loads(monitor.encode_frame())
    assert [(b["robot_id"], b["phase"], b["trial"]) for b in frame["behaviors"]] == [
        ("poulbot1", "leading", 2), ("poulbot2", "leading", 2)]
    assert frame["behavior"]["robot_id"] == "poulbot2"  # the latest, for the one-robot panel
