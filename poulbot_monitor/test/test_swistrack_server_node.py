"""swistrack_server as a real process over DDS, read by real TCP clients: SwisTrack's framing and classic field
order with the published tracks' values, read the way SwisTrack's example clients read; 20 clients of which two
never read; malformed input and control without the token refused; authenticated $RUN,false pauses the real
behaviour node; $ESTOP from a client with no token stops the real behaviour node's robot (zero cmd_vel), releasing
needs the token, and what the server refused reaches /diagnostics by kind."""
from __future__ import annotations

import functools
import itertools
import json
import operator
import re
import socket
import sys
import threading
import time
from pathlib import Path

import pytest

from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph
CLIENTS = Path(__file__).resolve().parent / "swistrack_clients.py"
LINE = re.compile(rb"\$([A-Z_]+)((?:,[^,*\r\n]*)*)\*([0-9A-F]{2})\r\n")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def server_command(port: int, *extra: str) -> list[str]:
    return ["poulbot", "run", "poulbot_monitor", "swistrack_server", "--ros-args", "-p", f"port:={port}", *extra]


def frame_messages(n: int, chicks: int):
    """Frame n's tracks and robot detection, values that change with n and with the chick."""
    from poulbot_msgs.msg import RobotDetection, RobotDetectionArray, TrackedChick, TrackedChickArray

    from poulbot.geometry import yaw_to_quaternion

    tracks = TrackedChickArray(frame_number=n)
    tracks.header.stamp.sec, tracks.header.stamp.nanosec = 1000 + n // 10, (n % 10) * 100_000_000
    tracks.header.frame_id = "arena"
    for i in range(chicks):
        c = TrackedChick(id=i + 1, status=TrackedChick.STATUS_CONFIRMED, u_px=100.0 + 10 * i + 0.125 * n,
                         v_px=200.0 + 5 * i, area_m2=0.0015)
        c.pose.pose.position.x, c.pose.pose.position.y = 0.1 + 0.09 * i, 2.9 - 0.001 * n
        q = yaw_to_quaternion(0.01 * n - 1.0 + 0.05 * i)
        o = c.pose.pose.orientation
        o.x, o.y, o.z, o.w = q
        tracks.chicks.append(c)
    tracks.chicks.append(TrackedChick(id=999, status=TrackedChick.STATUS_LOST))  # not streamed
    robots = RobotDetectionArray(header=tracks.header, frame_number=n)
    robot = RobotDetection(robot_id="poulbot1", status=RobotDetection.STATUS_OK, u_px=500.0, v_px=400.0 + n)
    robot.pose.pose.position.x, robot.pose.pose.position.y = 1.5, 1.0 + 0.002 * n
    q = yaw_to_quaternion(0.5)
    robot.pose.pose.orientation.x, robot.pose.pose.orientation.y = q[0], q[1]
    robot.pose.pose.orientation.z, robot.pose.pose.orientation.w = q[2], q[3]
    robots.robots.append(robot)
    return tracks, robots


class Feeder:
    """The test's stand-in for the tracker and the detector: publishes frames at a fixed rate."""

    def __init__(self, ros, chicks: int):
        from poulbot_msgs.msg import RobotDetectionArray, TrackedChickArray

        from poulbot.tooling.qos import sensor_qos, state_qos

        self.ros, self.chicks, self.sent = ros, chicks, {}
        self.tracks_pub = ros.node.create_publisher(TrackedChickArray, "tracking/chicks", state_qos(depth=20))
        self.robots_pub = ros.node.create_publisher(RobotDetectionArray, "vision/robots", sensor_qos())
        self.times = []

    def wait_for_server(self, timeout_s: float = 30.0) -> None:
        self.ros.spin_until(lambda: self.tracks_pub.get_subscription_count() >= 1
                            and self.robots_pub.get_subscription_count() >= 1, timeout_s, "the server's subscriptions")

    def run(self, rate_hz: float, until, timeout_s: float, what: str) -> None:
        period = 1.0 / rate_hz
        next_time = time.monotonic()
        deadline = next_time + timeout_s
        n = len(self.sent)
        while not until():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout_s} s waiting for {what}")
            now = time.monotonic()
            if now >= next_time:
                n += 1
                tracks, robots = frame_messages(n, self.chicks)
                self.robots_pub.publish(robots)  # the detector's output comes before the tracker's
                self.tracks_pub.publish(tracks)
                self.sent[n] = tracks, robots
                self.times.append(now)
                next_time += period
            self.ros.executor.spin_once(timeout_sec=max(0.0, min(0.01, next_time - time.monotonic())))


def yaw(pose) -> float:
    from poulbot.geometry import quaternion_to_yaw

    q = pose.orientation
    return quaternion_to_yaw(q.x, q.y, q.z, q.w)


def test_the_stream_is_swistracks_classic_form_with_the_published_values(tmp_path):
    from poulbot.monitor.nmea_client import NmeaClient

    port = free_port()
    recorded = tmp_path / "stream.bin"
    with process(server_command(port), tmp_path / "server.log"), ros_node("nmea_feeder") as ros:
        feeder = Feeder(ros, chicks=5)
        feeder.wait_for_server()
        with process([sys.executable, str(CLIENTS), str(port), "--record", "20", "--out", str(recorded)],
                     tmp_path / "client.log") as client:
            feeder.run(10.0, lambda: client.poll() is not None, 60.0, f"20 recorded steps (logs in {tmp_path})")
        assert client.returncode == 0, (tmp_path / "client.log").read_text()
        # Our own parser, for users' scripts, reads the live stream too.
        got = []
        with NmeaClient(port=port) as ours:
            reading = threading.Thread(target=lambda: got.extend(itertools.islice(ours.steps(), 3)), daemon=True)
            reading.start()
            feeder.run(10.0, lambda: not reading.is_alive(), 30.0, "three steps read by poulbot's parser")
        assert len(got) == 3 and ours.parser.counts.dropped == 0
    data = recorded.read_bytes()

    # Framing and checksums, recomputed here.
    lines = data.split(b"\n")[:-1]
    assert len(lines) > 20 * 9
    names = []
    for raw in lines:
        match = LINE.fullmatch(raw + b"\n")
        assert match, raw
        body = raw[1:raw.rindex(b"*")]
        assert int(match.group(3), 16) == functools.reduce(operator.xor, body, 0), raw
        names.append(match.group(1).decode())
    # Steps: STEP_START, FRAMENUMBER, a PARTICLE per chick (the lost track left out) and one for the robot,
    # named by $ROBOTID, STEP_STOP.
    # (vision/robots is best effort: a step whose detection was lost carries the robot of an earlier frame, or
    # none before the first one arrived.)
    steps_names = " ".join(names).replace("STEP_STOP", "STEP_STOP|").split("|")[:-1]
    with_robot = " STEP_START FRAMENUMBER" + " PARTICLE" * 6 + " ROBOTID STEP_STOP"
    without_robot = " STEP_START FRAMENUMBER" + " PARTICLE" * 5 + " STEP_STOP"
    assert {(" " + n.strip()) for n in steps_names} <= {with_robot, without_robot}, steps_names[:3]
    # Before the server's first vision/robots message (its subscription may match late on a loaded machine) the
    # steps carry no robot; from it on, they do.
    has_robot = [(" " + n.strip()) == with_robot for n in steps_names]
    assert any(has_robot), steps_names[:3]
    since_first = has_robot[has_robot.index(True):]
    assert len(since_first) >= 5 and sum(since_first) >= 0.9 * len(since_first), has_robot

    # The pattern of SwisTrack's example clients: split on commas, id, x, y, orientation at fixed positions.
    frame = None
    checked = same_frame = 0
    for raw in lines:
        fields = raw.decode().strip().split("*")[0].split(",")
        if fields[0] == "$FRAMENUMBER":
            frame = int(fields[1])
            tracks, robots = feeder.sent[frame]
            by_id = {c.id: c for c in tracks.chicks}
        elif fields[0] == "$PARTICLE":
            assert len(fields) == 7  # classic: id, x_img, y_img, orientation, x_world, y_world
            particle_id, x, y, orientation = int(fields[1]), float(fields[2]), float(fields[3]), float(fields[4])
            x_world, y_world = float(fields[5]), float(fields[6])
            if particle_id in by_id:
                c = by_id[particle_id]
                expected = (c.u_px, c.v_px, yaw(c.pose.pose), c.pose.pose.position.x, c.pose.pose.position.y)
            else:
                assert particle_id == 1_000_000
                r = robots.robots[0]
                expected = (r.u_px, r.v_px, yaw(r.pose.pose), r.pose.pose.position.x, r.pose.pose.position.y)
                same_frame += (x, y, orientation, x_world, y_world) == pytest.approx(expected, abs=1e-6)
                earlier = [feeder.sent[k][1].robots[0] for k in range(max(1, frame - 10), frame + 1)]
                expected = min(((r.u_px, r.v_px, yaw(r.pose.pose), r.pose.pose.position.x, r.pose.pose.position.y)
                                for r in earlier), key=lambda e: abs(e[1] - y))
            assert (x, y, orientation, x_world, y_world) == pytest.approx(expected, abs=1e-6)
            checked += 1
        elif fields[0] == "$ROBOTID":
            assert fields[1:] == ["1000000", "poulbot1"]
    assert checked >= 20 * 6 and same_frame >= 15, (checked, same_frame)
    for step in got:
        tracks, _ = feeder.sent[step.frame_number]
        assert [(p.id, round(p.x_m, 6)) for p in step.particles[:5]] == [
            (c.id, round(c.pose.pose.position.x, 6)) for c in tracks.chicks[:5]]
        assert step.robot_ids == {1_000_000: "poulbot1"}


def test_twenty_clients_two_of_which_never_read(tmp_path):
    from poulbot_msgs.msg import TrackedChickArray

    from poulbot.tooling.qos import state_qos

    port = free_port()
    result_path = tmp_path / "clients.json"
    rate_hz, duration_s = 20.0, 8.0
    with process(server_command(port, "-p", "write_timeout_s:=2.0", "-p", "send_buffer_bytes:=8192"),
                 tmp_path / "server.log"), ros_node("nmea_fleet_feeder") as ros:
        observed = []  # the tracker's rate as another subscriber sees it
        ros.node.create_subscription(TrackedChickArray, "tracking/chicks", lambda m: observed.append(time.monotonic()),
                                     state_qos(depth=50))
        feeder = Feeder(ros, chicks=30)
        feeder.wait_for_server()
        with process([sys.executable, str(CLIENTS), str(port), "--readers", "18", "--stuck", "2", "--duration",
                      str(duration_s), "--out", str(result_path)], tmp_path / "clients.log") as fleet:
            feeder.run(rate_hz, lambda: fleet.poll() is not None, 90.0, f"the clients (logs in {tmp_path})")
        assert fleet.returncode == 0, (tmp_path / "clients.log").read_text()
    results = json.loads(result_path.read_text())
    published_hz = (len(feeder.times) - 1) / (feeder.times[-1] - feeder.times[0])
    observed_hz = (len(observed) - 1) / (observed[-1] - observed[0])
    rates = sorted(r["rate_hz"] for r in results["readers"])
    print(f"\ntracker published {published_hz:.1f} Hz (seen by a DDS peer at {observed_hz:.1f} Hz); 18 readers: "
          f"{rates[0]:.1f}-{rates[-1]:.1f} Hz (median {rates[9]:.1f}), steps {[r['steps'] for r in results['readers']]}"
          f", gaps {sum(r['gaps'] for r in results['readers'])}; stuck clients: {results['stuck']}")
    assert published_hz > 0.8 * rate_hz and observed_hz > 0.7 * rate_hz
    for r in results["readers"]:
        assert "error" not in r, r
        assert r["bad_checksums"] == 0 and r["gaps"] == 0 and r["particles"] >= 30 * r["steps"]
        assert r["rate_hz"] > 0.7 * published_hz, r
    for s in results["stuck"]:
        assert s["closed_by_server"], s


def _send_until_the_behaviour_node_answers(ros, sock, reply, line: bytes, command: str, timeout_s: float = 30.0):
    """Sends `line` and returns `reply(command)`, again every 0.5 s (spinning `ros`) while the server answers
    "no behaviour node" (its client to the behaviour node's service may still be matching), for `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while True:
        sock.sendall(line)
        answer = reply(command)
        if answer.name == "OK" or time.monotonic() > deadline:
            return answer
        assert "no behaviour node" in answer.fields[2], answer
        pause_until = time.monotonic() + 0.5
        while time.monotonic() < pause_until:
            ros.executor.spin_once(timeout_sec=0.05)


def test_malformed_input_and_control_without_the_token_are_refused_and_run_false_pauses(tmp_path):
    from poulbot_msgs.msg import ExperimentEvent

    from poulbot.monitor.nmea import SentenceParser
    from poulbot.tooling.qos import event_qos

    port = free_port()
    token_file = tmp_path / "token"
    token_file.write_text("correct-horse-battery\n")
    token_file.chmod(0o600)
    behavior = ["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", "-p", "autostart:=true"]
    with process(server_command(port, "-p", f"token_file:={token_file}"), tmp_path / "server.log"), \
            process(behavior, tmp_path / "behavior.log"), ros_node("nmea_control") as ros:
        events = []
        ros.node.create_subscription(ExperimentEvent, "experiment/events", events.append, event_qos())
        _wait_port(port)
        sock = socket.create_connection(("127.0.0.1", port), timeout=10.0)
        parser = SentenceParser()
        pending, others = [], []

        def reply(command: str):
            deadline = time.monotonic() + 20.0
            while time.monotonic() < deadline:
                while pending:
                    s = pending.pop(0)
                    if s.name == "OK" and s.fields[0] == command or s.name == "ERROR" and s.fields[1] == command:
                        return s
                    others.append(s)
                ros.executor.spin_once(timeout_sec=0.0)
                try:
                    sock.settimeout(0.1)
                    pending.extend(parser.feed(sock.recv(65536)))
                except socket.timeout:
                    pass
            raise TimeoutError(f"no reply to {command}")

        sock.sendall(b"hello there\r\n")
        assert reply("").fields[0] == "malformed"
        sock.sendall(b"$" + b"A" * 100_000 + b"\r\n")
        assert reply("").fields[0] == "line_too_long"
        sock.sendall(b"$RUN,false*00\r\n")
        assert reply("").fields[0] == "bad_checksum"
        sock.sendall(b"$SELFDESTRUCT\r\n")
        assert reply("SELFDESTRUCT").fields[0] == "unknown_command"
        for command in (b"$RUN,false\r\n", b"$STOP\r\n", b"$START\r\n"):
            sock.sendall(command)
            assert reply(command[1:].split(b",")[0].strip().decode()).fields[0] == "unauthenticated"
        sock.sendall(b"$AUTH,correct-horse-battery\r\n")
        assert reply("AUTH").name == "OK"
        # The behaviour node may still be starting: the server says so until its service answers.
        answer = _send_until_the_behaviour_node_answers(ros, sock, reply, b"$RUN,false\r\n", "RUN")
        assert answer.name == "OK", answer
        ros.spin_until(lambda: any(e.type == ExperimentEvent.TYPE_PAUSE for e in events), 10.0, "the pause event")
        # ... and the stream carries it as an $EVENT.
        deadline = time.monotonic() + 10.0
        seen = others
        while not (any(s.name == "EVENT" and s.fields[1] == "pause" for s in seen)
                   and any(s.name == "BEHAVIOR" and s.as_dict()["running"] == "false" for s in seen)):
            assert time.monotonic() < deadline, [s for s in seen if s.name == "EVENT"]
            seen += pending
            pending.clear()
            try:
                sock.settimeout(0.2)
                seen += parser.feed(sock.recv(65536))
            except socket.timeout:
                pass
        sock.close()
    assert parser.counts.dropped == 0
    # The behaviour node's status reaches the stream as $BEHAVIOR (paused now), its fields by name.
    status = [s.as_dict() for s in seen if s.name == "BEHAVIOR"]
    assert status[0]["robot_id"] == "poulbot1" and status[-1]["running"] == "false", status[-1:]
    pause = next(s.as_dict() for s in seen if s.name == "EVENT" and s.fields[1] == "pause")
    assert pause["robot_id"] == "poulbot1" and pause["description"] == "paused"


class Perception:
    """The robot's pose and the group's state at 20 Hz, stamped now, so that the behaviour node drives."""

    def __init__(self, ros):
        from poulbot_msgs.msg import GroupState, RobotDetection, RobotDetectionArray

        from poulbot.geometry import yaw_to_quaternion
        from poulbot.tooling.qos import sensor_qos, state_qos

        robots_pub = ros.node.create_publisher(RobotDetectionArray, "vision/robots", sensor_qos())
        group_pub = ros.node.create_publisher(GroupState, "tracking/group", state_qos())

        def publish():
            stamp = ros.node.get_clock().now().to_msg()
            detection = RobotDetection(robot_id="poulbot1", status=RobotDetection.STATUS_OK)
            detection.pose.pose.position.x, detection.pose.pose.position.y = 1.0, 1.0
            o = detection.pose.pose.orientation
            o.x, o.y, o.z, o.w = yaw_to_quaternion(0.785)
            robots = RobotDetectionArray(robots=[detection])
            robots.header.stamp = stamp
            robots_pub.publish(robots)
            group = GroupState(count=6, dispersion_m=0.1, robot_ids=["poulbot1"], robot_group_distance_m=[0.14])
            group.centre.x, group.centre.y = 0.9, 0.9
            group.header.stamp = stamp
            group_pub.publish(group)

        ros.node.create_timer(0.05, publish)


def test_estop_from_a_client_without_the_token_stops_the_robot_and_refusals_reach_diagnostics(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist

    from poulbot.monitor.nmea import SentenceParser, sentence
    from poulbot.tooling.qos import state_qos

    port = free_port()
    token_file = tmp_path / "token"
    token_file.write_text("correct-horse-battery\n")
    token_file.chmod(0o600)
    behavior = ["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", "-p", "experiment:=leadership_test",
                "-p", "react_after_s:=1000.0"]
    with process(server_command(port, "-p", f"token_file:={token_file}"), tmp_path / "server.log"), \
            process(behavior, tmp_path / "behavior.log"), ros_node("nmea_estop") as ros:
        commands, diagnostics = [], []
        ros.node.create_subscription(Twist, "poulbot1/cmd_vel", commands.append, state_qos(depth=100))
        ros.node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, state_qos(depth=50))
        Perception(ros)
        ros.spin_until(lambda: commands and commands[-1].linear.x > 0.05, 60.0, f"the robot moving (logs {tmp_path})")
        _wait_port(port)
        sock = socket.create_connection(("127.0.0.1", port), timeout=10.0)
        parser, pending = SentenceParser(), []

        def reply(command: str):
            def answered():
                try:
                    sock.settimeout(0.0)
                    pending.extend(parser.feed(sock.recv(65536)))
                except (BlockingIOError, socket.timeout):
                    pass
                while pending:
                    s = pending.pop(0)
                    if s.name in ("OK", "ERROR") and s.fields[s.name == "ERROR"] == command:
                        return s
            return ros.spin_until(answered, 20.0, f"the reply to ${command} (logs {tmp_path})")

        sock.sendall(sentence("SUBSCRIBE", "EVENT"))  # no stream but events and the replies
        assert reply("SUBSCRIBE").name == "OK"
        # No $AUTH on this connection: the stop needs no token. (The server's client to behavior/emergency_stop
        # may still be matching on a loaded machine: it says so, and the test asks again.)
        answer = _send_until_the_behaviour_node_answers(ros, sock, reply, sentence("ESTOP"), "ESTOP")
        assert answer.name == "OK" and "engaged" in answer.fields[1], answer
        engaged = len(commands)
        ros.spin_until(lambda: len(commands) > engaged + 10, 10.0, "ten commands after the stop")
        assert commands[-1].linear.x == 0.0 and commands[-1].angular.z == 0.0
        assert all(c.linear.x == 0.0 for c in commands[engaged + 1:]), [c.linear.x for c in commands[engaged:]]
        # Releasing needs the token: refused, and the robot stays stopped.
        sock.sendall(sentence("ESTOP", "false"))
        assert reply("ESTOP").fields[0] == "unauthenticated"
        held = len(commands)
        ros.spin_until(lambda: len(commands) > held + 5, 10.0, "five more commands")
        assert all(c.linear.x == 0.0 for c in commands[held:])
        sock.sendall(sentence("AUTH", "correct-horse-battery"))
        assert reply("AUTH").name == "OK"
        sock.sendall(sentence("ESTOP", "false"))
        assert reply("ESTOP").name == "OK"
        ros.spin_until(lambda: commands[-1].linear.x > 0.05, 10.0, "the robot moving again")
        sock.close()

        # What the server refuses is counted by kind in /diagnostics.
        garbage = socket.create_connection(("127.0.0.1", port), timeout=10.0)
        garbage.sendall(b"\xff\xfe garbage\r\n$RUN,false*00\r\n" + sentence("AUTH", "guess") + sentence("FLY"))

        def counted():
            for array in diagnostics:
                for status in array.status:
                    values = {kv.key: kv.value for kv in status.values}
                    if "swistrack_server" in status.name and all(
                            k in values for k in ("nmea malformed", "nmea bad_checksum", "nmea bad_token",
                                                  "nmea unknown_command", "nmea unauthenticated")):
                        return values
        values = ros.spin_until(counted, 15.0, f"the refusals on /diagnostics (logs {tmp_path})")
        garbage.close()
    assert values["nmea malformed"] == "1" and values["nmea bad_token"] == "1", values
    assert values["nmea unauthenticated"] == "1"  # the $ESTOP,false without the token


def _wait_port(port: int, timeout_s: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
            return True
        except OSError:
            time.sleep(0.1)
    raise TimeoutError(f"nothing listens on port {port} after {timeout_s} s")
