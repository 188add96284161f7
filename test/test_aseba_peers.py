"""The robot bridge against Debian's reference ASEBA tools, run as real processes over TCP (dashel targets):
`asebadump` decodes what the bridge sends (speed, LEDs, call, with the right values), `asebacmd` (through
`asebaswitch`, the ASEBA hub) sends the events the bridge must turn into topics, and `asebadummynode` (a VM
node) answers node listing and serves variables that the bridge writes and reads back."""
from __future__ import annotations

import dataclasses
import os
import re
import shutil
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from poulbot.robot import aseba_codec as codec
from poulbot.robot.aseba_link import AsebaLink, Backoff
from poulbot.robot.aseba_table import VariableSpec, load_table
from poulbot.robot.wheels import MARXBOT_WHEEL_BASE_M, twist_to_wheels
from test.helpers.ros_testing import ROOT, process, ros_node

pytestmark = pytest.mark.graph

# The shipped table, plus the variable slice the capture below writes and reads on asebadummynode (the robot's
# program has no variables the bridge reads: its speed limit is an event, said back in its heartbeat).
TABLE = dataclasses.replace(load_table(ROOT / "poulbot_behavior" / "config" / "aseba_table.yaml"),
                            variables={"speed_limit": VariableSpec("speed_limit", address=2, scale=1000)})
IDS = {name: spec.id for name, spec in TABLE.events.items()}


def _tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        pytest.skip(f"{name} is not installed (Debian package 'aseba', see apt-packages.txt)")
    return path


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _wait_for(predicate, timeout_s: float, what: str, ros=None):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        result = predicate()
        if result:
            return result
        if ros is not None:
            ros.executor.spin_once(timeout_sec=0.05)
        else:
            time.sleep(0.02)
    raise TimeoutError(f"timed out after {timeout_s:g} s waiting for {what}")


def _bridge(port: int, log: Path, *extra: str):
    return process(["poulbot", "run", "poulbot_behavior", "robot_bridge", "--ros-args",
                    "-p", f"port_url:=socket://127.0.0.1:{port}", "-p", "reconnect_initial_s:=0.05",
                    "-p", "reconnect_max_s:=0.5", "-p", "link_timeout_s:=0.0", "-p", "cmd_timeout_s:=2.0", *extra],
                   log)


USER_MESSAGE = re.compile(r"([0-9a-f]{4}) user message from (\d+) : user message of size (\d+) :([-\d ]*)$")


def _dumped_events(text: str) -> list[tuple[int, tuple[int, ...]]]:
    """(type, words) of every user message asebadump printed."""
    events = []
    for line in text.splitlines():
        match = USER_MESSAGE.search(line)
        if match:
            words = tuple(int(w) for w in match.group(4).split())
            assert len(words) == int(match.group(3)), line
            events.append((int(match.group(1), 16), words))
    return events


def test_asebadump_decodes_the_speed_led_and_call_events_the_bridge_sends(tmp_path):
    from geometry_msgs.msg import Twist
    from poulbot_msgs.msg import LedPattern, RobotState, SoundCall
    from std_msgs.msg import ColorRGBA

    from poulbot.tooling.qos import command_qos, state_qos

    port = _free_port()
    dump_log = tmp_path / "asebadump.log"
    with process([_tool("asebadump"), f"tcpin:port={port}"], dump_log), \
            _bridge(port, tmp_path / "bridge.log") as bridge, ros_node("dump_observer") as ros:
        states = []
        ros.node.create_subscription(RobotState, "poulbot1/state", states.append, state_qos(50))
        cmd = ros.node.create_publisher(Twist, "poulbot1/cmd_vel", command_qos())
        leds = ros.node.create_publisher(LedPattern, "poulbot1/leds", state_qos())
        call = ros.node.create_publisher(SoundCall, "poulbot1/call", state_qos())
        _wait_for(lambda: states and states[-1].link == RobotState.LINK_CONNECTED, 30.0, "the link up", ros)
        dumped = lambda: dump_log.read_text()  # noqa: E731

        # The greeting, as asebadump reads it: the stop, node listing, the program's speed limit (mm/s).
        _wait_for(lambda: len(_dumped_events(dumped())) >= 2, 10.0, "the greeting in asebadump", ros)
        assert _dumped_events(dumped())[:2] == [(IDS["set_speed"], (0, 0)), (IDS["set_speed_limit"], (300,))]
        assert "list nodes from 0 : protocol version 5" in dumped()

        twist = Twist()
        twist.linear.x, twist.angular.z = 0.12, -0.8
        cmd.publish(twist)
        led = LedPattern(pattern_name="p", intensity=1.0, blink_period_s=0.0,
                         colors=[ColorRGBA(r=0.0, g=0.0, b=1.0, a=1.0)] * 24
                         + [ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)] * 48)
        leds.publish(led)
        call.publish(SoundCall(action=SoundCall.ACTION_PLAY, sound_name="maternal", frequency_hz=0.0, duration_s=0.15,
                               repetition_rate_hz=1.0, repetitions=0, volume=0.5))
        call.publish(SoundCall(action=SoundCall.ACTION_STOP))
        _wait_for(lambda: any(t == IDS["stop_call"] for t, _ in _dumped_events(dumped())), 10.0,
                  "every event in asebadump", ros)
        events = _dumped_events(dumped())
        left, right = twist_to_wheels(0.12, -0.8, MARXBOT_WHEEL_BASE_M)
        assert (IDS["set_speed"], (round(left * 1000), round(right * 1000))) in events
        rings = [words for kind, words in events if kind == IDS["set_leds"]]
        assert [r[:2] for r in rings] == [(0, 0), (1, 0), (2, 0)]
        assert rings[0][2:] == (0,) + (31,) * 24 and rings[1][2:] == (0,) + (0x7FFF,) * 24  # still; packed 5 bits
        assert (IDS["play_call"], (TABLE.sounds.index("maternal"), 0, 150, 100, 0, 50)) in events
        assert events[-1] == (IDS["stop_call"], ())

        # SIGINT: the last thing asebadump sees from the bridge is a stop.
        before = len(events)
        os.killpg(bridge.pid, signal.SIGINT)
        assert bridge.wait(timeout=20) == 0
        _wait_for(lambda: "connection closed" in dumped(), 10.0, "the bridge's disconnection")
        assert _dumped_events(dumped())[before:] == [(IDS["set_speed"], (0, 0))]


def test_events_sent_by_asebacmd_through_asebaswitch_become_the_bridge_topics(tmp_path):
    from poulbot_msgs.msg import Proximity, RobotState
    from sensor_msgs.msg import BatteryState

    from poulbot.tooling.qos import state_qos

    asebacmd = _tool("asebacmd")
    port = _free_port()
    target = f"tcp:127.0.0.1;{port}"
    with process([_tool("asebaswitch"), "-p", str(port)], tmp_path / "asebaswitch.log"), \
            _bridge(port, tmp_path / "bridge.log") as _bridge_process, ros_node("cmd_observer") as ros:
        battery, proximity, states = [], [], []
        ros.node.create_subscription(BatteryState, "poulbot1/battery", battery.append, state_qos(50))
        ros.node.create_subscription(Proximity, "poulbot1/proximity", proximity.append, state_qos(50))
        ros.node.create_subscription(RobotState, "poulbot1/state", states.append, state_qos(50))
        _wait_for(lambda: states and states[-1].link == RobotState.LINK_CONNECTED, 30.0, "the link up", ros)

        def send(*words: int) -> None:
            result = subprocess.run([asebacmd, "-t", target, "usermsg", *map(str, words)], capture_output=True,
                                    text=True, timeout=20)
            assert result.returncode == 0, result.stdout + result.stderr

        send(IDS["battery"], 3712, 410)
        ranges_mm = [-1] * 24
        ranges_mm[12], ranges_mm[23] = 35, 180
        send(IDS["proximity"], *ranges_mm)
        send(IDS["robot_state"], 3, 0, -50, 50)
        _wait_for(lambda: battery and proximity and states[-1].behavior == "low_battery", 20.0,
                  "battery, proximity and state from asebacmd's events", ros)
        assert battery[-1].voltage == pytest.approx(3.712) and battery[-1].percentage == pytest.approx(0.41)
        ranges = list(proximity[-1].ranges_m)
        assert ranges[12] == pytest.approx(0.035) and ranges[23] == pytest.approx(0.18)
        assert all(r == float("inf") for i, r in enumerate(ranges) if i not in (12, 23))
        state = states[-1]
        assert not state.motors_enabled and state.linear_velocity_mps == pytest.approx(0.0)
        assert state.angular_velocity_radps == pytest.approx(0.1 / MARXBOT_WHEEL_BASE_M)
        assert state.battery_voltage_v == pytest.approx(3.712)


def test_asebadummynode_lists_itself_and_serves_the_variables_the_link_writes(tmp_path):
    """The core link alone against the VM node: LIST_NODES, SET_VARIABLES, GET_VARIABLES."""
    port = _free_port()
    with process([_tool("asebadummynode"), "--port", str(port), "0"], tmp_path / "dummynode.log"):
        rules = TABLE.frame_rules()  # plus the slice read below: a VARIABLES answer counts only for a slice asked
        rules = dataclasses.replace(rules, variable_slices=rules.variable_slices | {(0, 6)})
        link = AsebaLink(f"socket://127.0.0.1:{port}", rules=rules, backoff=Backoff(0.05, 0.5)).start()
        try:
            _wait_for(lambda: link.connected, 20.0, "a connection to the node")

            def ask(*messages, kind) -> codec.Message:
                assert link.send(*messages)
                return _wait_for(lambda: next((e.message for e in link.poll() if e.message and e.message.type == kind),
                                              None), 10.0, f"an answer of type 0x{kind:04x}")

            present = ask(codec.list_nodes(), kind=codec.MessageType.NODE_PRESENT)
            assert codec.parse_node_present(present) == (1, codec.PROTOCOL_VERSION)  # dummynode-0 is node 1
            values = [123, -456, 7890]
            answer = ask(codec.set_variables(1, 2, values), codec.get_variables(1, 0, 6),
                         kind=codec.MessageType.VARIABLES)
            variables = codec.parse_variables(answer)
            assert (variables.node_id, variables.start) == (1, 0)
            assert variables.values[2:5] == tuple(values)
            assert link.stream_stats.rejected == 0
        finally:
            link.close()


# --- the decoder on the reference tools' own bytes, whole, truncated and corrupted (issue 21) ---------------

def _record_connections(count: int, port_holder: list, received: list) -> threading.Thread:
    """A TCP server that records what each of `count` clients sends until it closes."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(count)
    server.settimeout(30)
    port_holder.append(server.getsockname()[1])

    def serve():
        with server:
            for _ in range(count):
                connection, _ = server.accept()
                with connection:
                    data = b""
                    while chunk := connection.recv(4096):
                        data += chunk
                    received.append(data)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    return thread


def _frames(data: bytes) -> list[bytes]:
    """A clean capture cut into its frames by their headers."""
    frames = []
    while data:
        length = int.from_bytes(data[:2], "little")
        frames.append(data[:codec.HEADER_SIZE + length])
        data = data[codec.HEADER_SIZE + length:]
    return frames


@pytest.fixture(scope="module")
def reference_capture(tmp_path_factory):
    """The bytes asebacmd sends for the robot's events (battery, proximity, state; as the bridge receives them
    through asebaswitch) and those asebadummynode answers to node listing and speed_limit reads, as frames."""
    asebacmd = _tool("asebacmd")
    rng = np.random.default_rng(21)
    commands = []
    for _ in range(4):
        commands.append([IDS["battery"], int(rng.integers(3300, 4200)), int(rng.integers(0, 1001))])
        commands.append([IDS["proximity"], *(int(v) for v in rng.choice([-1, *range(10, 250)], 24))])
        commands.append([IDS["robot_state"], int(rng.integers(4)), int(rng.integers(2)),
                         *(int(v) for v in rng.integers(-300, 301, 2))])
    port, received = [], []
    thread = _record_connections(len(commands), port, received)
    for words in commands:
        result = subprocess.run([asebacmd, "-t", f"tcp:127.0.0.1;{port[0]}", "usermsg", *map(str, words)],
                                capture_output=True, text=True, timeout=20)
        assert result.returncode == 0, result.stdout + result.stderr
    thread.join(timeout=30)
    from_cmd = _frames(b"".join(received))
    assert len(from_cmd) == len(commands)

    dummy_port = _free_port()
    log = tmp_path_factory.mktemp("dummynode") / "dummynode.log"
    speed_limit = TABLE.variables["speed_limit"]
    with process([_tool("asebadummynode"), "--port", str(dummy_port), "0"], log):
        connection = _wait_for(lambda: _try_connect(dummy_port), 20.0, "asebadummynode listening")
        with connection:
            connection.settimeout(0.1)
            data, expected = b"", 0
            for value in rng.integers(0, 500, 6):
                connection.sendall(codec.list_nodes().encode()
                                   + codec.set_variables(TABLE.node_id, speed_limit.address, [int(value)]).encode()
                                   + codec.get_variables(TABLE.node_id, speed_limit.address, 1).encode())
                expected += 8 + 10  # the NODE_PRESENT and VARIABLES answers (SET_VARIABLES has none)
                deadline = time.monotonic() + 10
                while len(data) < expected and time.monotonic() < deadline:
                    try:
                        data += connection.recv(4096)
                    except socket.timeout:
                        pass
    from_node = _frames(data)
    kinds = {int.from_bytes(f[4:6], "little") for f in from_node}
    assert kinds == {codec.MessageType.NODE_PRESENT, codec.MessageType.VARIABLES}, [f.hex() for f in from_node]
    # Interleaved as the bridge would hear them on an asebaswitch.
    frames = [f for pair in zip(from_cmd, from_node) for f in pair] + from_cmd[len(from_node):]
    return [codec.decode_frame(f) for f in frames]


def _try_connect(port: int):
    try:
        return socket.create_connection(("127.0.0.1", port), timeout=1.0)
    except OSError:
        return None


def _decode(data: bytes, rng) -> tuple:
    from poulbot.robot.aseba_stream import StreamDecoder

    decoder, out, position = StreamDecoder(TABLE.frame_rules()), [], 0
    while position < len(data):
        size = int(rng.integers(1, 64))
        out += decoder.feed(data[position:position + size])
        position += size
    out += decoder.idle()
    decoder.flush()
    assert decoder.stats.dropped_bytes + sum(len(m.encode()) for m in out) == len(data)  # every byte accounted
    return out, decoder.stats


def test_the_reference_tools_bytes_decode_whole(reference_capture):
    out, stats = _decode(b"".join(m.encode() for m in reference_capture), np.random.default_rng(0))
    assert out == reference_capture and stats.rejected == 0
    events = [TABLE.decode(m) for m in out if m.is_user_event]
    assert [e.name for e in events[:3]] == ["battery", "proximity", "robot_state"]


@pytest.mark.parametrize("seed", range(10))
def test_the_reference_tools_bytes_truncated_give_no_phantom_and_every_cut_is_counted(reference_capture, seed):
    rng = np.random.default_rng(seed)
    data, whole, cuts = b"", [], 0
    for index, message in enumerate(reference_capture):
        encoded = message.encode()
        if index % 2 == seed % 2:
            data += encoded[:int(rng.integers(1, len(encoded)))]
            cuts += 1
        else:
            data += encoded
            whole.append(message)
    out, stats = _decode(data, rng)
    assert [m for m in out if m not in whole] == []
    assert stats.rejected >= cuts // 2 and len(out) >= 0.8 * len(whole)


@pytest.mark.parametrize("seed", range(10))
def test_the_reference_tools_bytes_corrupted_give_only_plausible_frames(reference_capture, seed):
    """One flipped bit in every third frame: with no checksum a flip inside a value that stays in range cannot
    be seen, but nothing implausible comes out, and the frames around are decoded."""
    rng = np.random.default_rng(100 + seed)
    data, flipped = b"", 0
    for index, message in enumerate(reference_capture):
        encoded = bytearray(message.encode())
        if index % 3 == 0:
            encoded[int(rng.integers(len(encoded)))] ^= 1 << int(rng.integers(8))
            flipped += 1
        data += bytes(encoded)
    out, stats = _decode(data, rng)
    rules = TABLE.frame_rules()
    assert all(rules.plausible_frame(m.encode()) for m in out)
    assert len([m for m in out if m not in reference_capture]) <= flipped
    assert len([m for m in out if m in reference_capture]) >= 0.5 * (len(reference_capture) - flipped)
