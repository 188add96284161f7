"""The robot bridge node in its own process against a robot peer on a TCP socket (the test plays the robot's
firmware): cmd_vel becomes set_speed bytes with the right wheel speeds and caps, LEDs and calls their events;
the robot's events become the simulator's topics; a stop goes out first on every connection, after a cmd_vel
timeout and at shutdown; a lost peer is reported as link lost and retried with back-off until it returns.
Every malformed parameter is refused with its range."""
from __future__ import annotations

import math
import os
import re
import signal
import socket
import threading
import time
from pathlib import Path

import pytest

from poulbot.robot import aseba_codec as codec
from poulbot.robot.aseba_stream import StreamDecoder
from poulbot.robot.aseba_table import load_table
from poulbot.robot.wheels import MARXBOT_WHEEL_BASE_M, twist_to_wheels
from test.helpers.ros_testing import process, ros_node
from test.helpers.ros_testing import rclpy_context as own_rclpy_context

pytestmark = pytest.mark.graph

TABLE = load_table(Path(__file__).resolve().parents[1] / "config" / "aseba_table.yaml")
IDS = {name: spec.id for name, spec in TABLE.events.items()}


class FakeRobot:
    """A TCP server playing the robot: records the messages the bridge sends, sends events back."""

    def __init__(self, port: int = 0):
        self.server = socket.socket()
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind(("127.0.0.1", port))
        self.server.listen(1)
        self.port = self.server.getsockname()[1]
        self.received: list[codec.Message] = []
        self.connections = 0
        self.connection = None
        self.lock = threading.Lock()
        self.closed = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        while not self.closed.is_set():
            try:
                connection, _ = self.server.accept()
            except OSError:
                return
            self.connection, decoder = connection, StreamDecoder(TABLE.frame_rules("to_robot"))
            self.connections += 1
            connection.settimeout(0.05)
            while not self.closed.is_set():
                try:
                    data = connection.recv(4096)
                except socket.timeout:
                    messages = decoder.idle()
                except OSError:
                    data = b""
                    self.closed.set()
                else:
                    messages = decoder.feed(data) if data else decoder.idle()  # (EOF: the last frame is whole)
                now = time.monotonic()
                with self.lock:
                    self.received += [(self.connections, m, now) for m in messages]
                if not data:
                    break

    def messages(self, connection: int | None = None) -> list[codec.Message]:
        with self.lock:
            return [m for c, m, _ in self.received if connection is None or c == connection]

    def receipt_times(self, name: str) -> list[float]:
        """When each event `name` was decoded here (monotonic)."""
        with self.lock:
            return [t for _, m, t in self.received if m.type == IDS[name]]

    def events(self, name: str, connection: int | None = None) -> list[tuple[int, ...]]:
        return [m.signed_words for m in self.messages(connection) if m.type == IDS[name]]

    def send(self, *messages: codec.Message) -> None:
        self.send_bytes(b"".join(m.encode() for m in messages))

    def send_bytes(self, data: bytes) -> None:
        self.connection.sendall(data)

    def close(self) -> None:
        self.closed.set()
        for sock in (self.connection, self.server):
            if sock is not None:
                try:
                    sock.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                sock.close()
        self.thread.join(timeout=2)


class BridgeObserver:
    def __init__(self, ros, robot_id: str = "poulbot1"):
        from geometry_msgs.msg import Twist
        from poulbot_msgs.msg import ExperimentEvent, LedPattern, Proximity, RobotState, SoundCall
        from sensor_msgs.msg import BatteryState

        from poulbot.tooling.qos import command_qos, event_qos, state_qos

        self.ros, node = ros, ros.node
        self.states, self.battery, self.proximity, self.events = [], [], [], []
        node.create_subscription(RobotState, f"{robot_id}/state", self.states.append, state_qos(100))
        node.create_subscription(BatteryState, f"{robot_id}/battery", self.battery.append, state_qos(100))
        node.create_subscription(Proximity, f"{robot_id}/proximity", self.proximity.append, state_qos(100))
        node.create_subscription(ExperimentEvent, "experiment/events", self.events.append, event_qos())
        self.cmd = node.create_publisher(Twist, f"{robot_id}/cmd_vel", command_qos())
        self.leds = node.create_publisher(LedPattern, f"{robot_id}/leds", state_qos())
        self.call = node.create_publisher(SoundCall, f"{robot_id}/call", state_qos())
        self.Twist, self.RobotState = Twist, RobotState

    def twist(self, linear: float, angular: float):
        message = self.Twist()
        message.linear.x, message.angular.z = linear, angular
        return message

    def link(self):
        return self.states[-1].link if self.states else None

    def wait_link(self, link: int, timeout_s: float, what: str):
        self.ros.spin_until(lambda: self.link() == link, timeout_s, what)


def _bridge(port: int, tmp_path: Path, *extra: str, log: str = "bridge.log"):
    args = ["poulbot", "run", "poulbot_behavior", "robot_bridge", "--ros-args",
            "-p", f"port_url:=socket://127.0.0.1:{port}", "-p", "reconnect_initial_s:=0.1",
            "-p", "reconnect_max_s:=0.8", "-p", "link_timeout_s:=0.0", "-p", "cmd_timeout_s:=0.3", *extra]
    return process(args, tmp_path / log)


def _stop():
    return codec.user_event(IDS["set_speed"], [0, 0])


def test_bridge_drives_reports_stops_and_survives_a_lost_peer(tmp_path):
    from poulbot_msgs.msg import ExperimentEvent, LedPattern, SoundCall
    from std_msgs.msg import ColorRGBA

    peer = FakeRobot()
    port = peer.port
    with _bridge(port, tmp_path) as bridge, ros_node("bridge_observer") as ros:
        observer = BridgeObserver(ros)
        # First words on the link: stop, then node discovery and the program's own speed limit (mm/s).
        ros.spin_until(lambda: len(peer.messages()) >= 3, 30.0, "the bridge's greeting")
        greeting = peer.messages()[:3]
        assert greeting[0] == _stop()
        assert greeting[1].type == codec.MessageType.LIST_NODES
        assert greeting[2] == codec.user_event(IDS["set_speed_limit"], [300])
        observer.wait_link(observer.RobotState.LINK_CONNECTED, 30.0, "link up in state")

        # The robot's events -> the simulator's topics, in SI units.
        ranges_mm = [-1] * 24
        ranges_mm[0], ranges_mm[6] = 120, 300  # 300 mm is beyond the IR range: nothing
        peer.send(codec.Message(1, IDS["battery"], codec.pack_words([3950, 720])),
                  codec.Message(1, IDS["proximity"], codec.pack_words(ranges_mm)),
                  codec.Message(1, IDS["robot_state"], codec.pack_words([1, 1, 40, 160])))
        ros.spin_until(lambda: observer.battery and observer.proximity, 10.0, "battery and proximity")
        assert observer.battery[-1].voltage == pytest.approx(3.95) and observer.battery[-1].percentage == \
            pytest.approx(0.72)
        ranges = observer.proximity[-1].ranges_m
        assert ranges[0] == pytest.approx(0.12) and math.isinf(ranges[6]) and math.isinf(ranges[1])
        ros.spin_until(lambda: observer.states[-1].behavior == "remote", 10.0, "behaviour in state")
        state = observer.states[-1]
        assert state.battery_voltage_v == pytest.approx(3.95) and state.motors_enabled
        assert state.linear_velocity_mps == pytest.approx(0.1)
        assert state.angular_velocity_radps == pytest.approx(0.12 / MARXBOT_WHEEL_BASE_M)

        # Line noise: a truncated frame right before valid ones (its announced payload, which swallows the
        # battery frame, reads 3900 mm at one IR sensor: beyond the table's range, so its header is garbage),
        # then garbage after a pause; both counted, sync regained.
        proximity = codec.Message(1, IDS["proximity"], codec.pack_words([200] * 24)).encode()
        peer.send_bytes(proximity[:20] + codec.Message(1, IDS["battery"], codec.pack_words([3900, 700])).encode()
                        + codec.Message(1, IDS["robot_state"], codec.pack_words([2, 1, 0, 0])).encode() + proximity)
        ros.spin_until(lambda: observer.states[-1].behavior == "stopped"
                       and abs(observer.battery[-1].voltage - 3.9) < 1e-4,
                       10.0, "the frames after a truncated one")
        peer.send_bytes(bytes(range(250, 200, -3)) + codec.Message(1, IDS["battery"],
                                                                   codec.pack_words([3800, 690])).encode())
        ros.spin_until(lambda: abs(observer.battery[-1].voltage - 3.8) < 1e-4, 10.0, "the frame after garbage")
        log = tmp_path / "bridge.log"
        ros.spin_until(lambda: "2 garbage run(s) (37 bytes), 0 truncated frame(s) and 0 unconfirmed" in
                       log.read_text(), 10.0, "the line noise reported")

        # cmd_vel -> set_speed in mm/s; over the caps, both treels scaled together.
        observer.cmd.publish(observer.twist(0.1, 0.5))
        ros.spin_until(lambda: peer.events("set_speed")[1:], 10.0, "a set_speed")
        left, right = twist_to_wheels(0.1, 0.5, MARXBOT_WHEEL_BASE_M)
        assert peer.events("set_speed")[1] == (round(left * 1000), round(right * 1000))
        observer.cmd.publish(observer.twist(1.0, 3.0))
        ros.spin_until(lambda: peer.events("set_speed")[2:], 10.0, "a capped set_speed")
        left, right = twist_to_wheels(0.3, 3.0, MARXBOT_WHEEL_BASE_M)
        scale = 0.3 / max(abs(left), abs(right))
        assert peer.events("set_speed")[2] == (round(left * scale * 1000), round(right * scale * 1000))
        # cmd_vel stops coming: the watchdog stops the robot (cmd_timeout_s 0.3), not before (measured where the
        # peer decodes both, which may hold a frame up to its 0.05 s read timeout: hence 0.3 - 0.05 - margin).
        ros.spin_until(lambda: peer.events("set_speed")[3:], 10.0, "the watchdog's stop")
        assert peer.events("set_speed")[3] == (0, 0)
        capped_at, stopped_at = peer.receipt_times("set_speed")[2:4]
        assert stopped_at - capped_at >= 0.2

        # LEDs: one event per ring, intensity applied; a call with its sound's index.
        leds = LedPattern(pattern_name="imprinting", intensity=0.5, blink_period_s=0.5,
                          colors=[ColorRGBA(r=1.0, g=0.2, b=0.0, a=1.0)] * 72)
        observer.leds.publish(leds)
        observer.call.publish(SoundCall(action=SoundCall.ACTION_PLAY, sound_name="imprinting", frequency_hz=3500.0,
                                        duration_s=0.2, repetition_rate_hz=2.5, repetitions=4, volume=0.8))
        ros.spin_until(lambda: len(peer.events("set_leds")) == 3 and peer.events("play_call"), 10.0, "leds, call")
        assert [e[:2] for e in peer.events("set_leds")] == [(0, 500), (1, 500), (2, 500)]
        assert peer.events("set_leds")[0][2:4] == (0, (16 << 10) | (3 << 5))  # still; r 0.5, g 0.1 of 31
        assert peer.events("play_call")[0] == (TABLE.sounds.index("imprinting"), 3500, 200, 250, 4, 80)
        ros.spin_until(lambda: observer.states[-1].led_pattern == "imprinting", 10.0, "led pattern in state")

        # The peer dies: link lost in state and events, retries with doubling delays (capped at 0.8 s).
        peer.close()
        observer.wait_link(observer.RobotState.LINK_LOST, 10.0, "link lost in state")
        assert not observer.states[-1].motors_enabled
        ros.spin_until(lambda: len(re.findall(r"attempt \d+ .* next in", log.read_text())) >= 5, 30.0,
                       "five failed reconnection attempts")
        delays = [float(d) for d in re.findall(r"attempt \d+ .* next in ([\d.]+) s", log.read_text())]
        assert delays[:5] == pytest.approx([0.2, 0.4, 0.8, 0.8, 0.8])  # 0.1 s went before the first attempt

        # The peer returns on the same port: reconnected, and the stop is the first thing it hears.
        peer = FakeRobot(port)
        try:
            ros.spin_until(lambda: peer.messages(), 10.0, "the reconnection")
            observer.wait_link(observer.RobotState.LINK_CONNECTED, 10.0, "link up again")
            assert peer.messages()[0] == _stop()
            ros.spin_until(lambda: {e.type for e in observer.events} >= {ExperimentEvent.TYPE_LINK_LOST,
                                                                         ExperimentEvent.TYPE_LINK_RESTORED},
                           10.0, "link lost and restored events")
            # Shutdown (SIGTERM): a stop goes out before the port closes.
            observer.cmd.publish(observer.twist(0.1, 0.0))
            ros.spin_until(lambda: peer.events("set_speed")[1:], 10.0, "a command after reconnection")
            os.killpg(bridge.pid, signal.SIGTERM)
            assert bridge.wait(timeout=20) == 0
            ros.spin_until(lambda: peer.events("set_speed")[-1] == (0, 0), 5.0, "the stop at shutdown")
            assert "stop sent, link closed" in log.read_text()
        finally:
            peer.close()


ROBOT_TOPICS = {"subscriptions": ("cmd_vel", "leds", "call"), "publishers": ("state", "battery", "proximity")}


def _heartbeats(peer: FakeRobot, period_s: float, stop: threading.Event) -> threading.Thread:
    """The robot program's heartbeat (and nothing else) every `period_s` until `stop`."""
    def beat():
        count = 0
        while not stop.wait(period_s):
            if peer.connection is not None:
                count += 1
                try:
                    peer.send(codec.Message(1, IDS["heartbeat"], codec.pack_words([count, 300, 0])))
                except OSError:
                    return
    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    return thread


def test_a_quiet_robot_that_beats_keeps_its_link_and_a_silent_one_is_dropped(tmp_path):
    """Issue 23: with link_timeout_s 2.0 the link to a node that streamed nothing dropped and reconnected 8 times
    in 10 s. The program's heartbeat (HEARTBEAT_MS) keeps it: over 10 link timeouts of heartbeats alone the link
    stays the first one; when the beats stop, it is lost."""
    peer, stop = FakeRobot(), threading.Event()
    timeout_s = 5 * TABLE.constants["HEARTBEAT_MS"] / 1000.0  # (margin for a loaded machine)
    try:
        with _bridge(peer.port, tmp_path, "-p", f"link_timeout_s:={timeout_s}") as _, \
                ros_node("quiet_robot") as ros:
            observer = BridgeObserver(ros)
            _heartbeats(peer, TABLE.constants["HEARTBEAT_MS"] / 1000.0, stop)
            observer.wait_link(observer.RobotState.LINK_CONNECTED, 30.0, "link up")
            start = time.monotonic()
            ros.spin_until(lambda: time.monotonic() - start > 10 * timeout_s, 30 * timeout_s,
                           "ten link timeouts of heartbeats")
            assert peer.connections == 1 and observer.link() == observer.RobotState.LINK_CONNECTED
            assert not any(e.type == e.TYPE_LINK_LOST for e in observer.events)
            ros.spin_until(lambda: "robot speed limit = 0.3 m/s, as set" in (tmp_path / "bridge.log").read_text(),
                           10.0, "the heartbeat's speed limit checked")
            stop.set()
            observer.wait_link(observer.RobotState.LINK_LOST, 30.0, "the link lost once the beats stop")
    finally:
        stop.set()
        peer.close()


def test_a_link_timeout_shorter_than_three_heartbeats_is_refused(rclpy_context):
    from rclpy.parameter import Parameter

    from poulbot.tooling.ros_params import ParameterError
    from poulbot_behavior.robot_bridge_node import RobotBridgeNode

    with pytest.raises(ParameterError, match=r"link_timeout_s = 0.3 s is shorter than three of the robot's "
                                             r"heartbeats \(HEARTBEAT_MS = 200"):
        RobotBridgeNode(context=rclpy_context, parameter_overrides=[Parameter("link_timeout_s", value=0.3)])


def test_bridge_offers_the_simulator_topic_interface(tmp_path):
    """The behaviour node cannot tell them apart: same robot topics, types and QoS as the MuJoCo simulator."""
    peer = FakeRobot()
    sim = ["poulbot", "run", "poulbot_sim", "mujoco_sim", "--ros-args", "-p", "publish_images:=false",
           "-p", "chick_count:=0"]
    try:
        with _bridge(peer.port, tmp_path), process(sim, tmp_path / "sim.log"), ros_node("interface_probe") as ros:
            def endpoints(kind: str, topic: str):
                infos = getattr(ros.node, f"get_{kind}_info_by_topic")(f"/poulbot1/{topic}")
                return {info.node_name: (info.topic_type, info.qos_profile.reliability, info.qos_profile.durability)
                        for info in infos}

            def both_seen():
                return all({"robot_bridge", "mujoco_sim"} <= set(endpoints(kind, topic))
                           for kind, topics in ROBOT_TOPICS.items() for topic in topics)

            ros.spin_until(both_seen, 60.0, "the robot topics of the bridge and of the simulator")
            for kind, topics in ROBOT_TOPICS.items():
                for topic in topics:
                    seen = endpoints(kind, topic)
                    assert seen["robot_bridge"] == seen["mujoco_sim"], (kind, topic, seen)
    finally:
        peer.close()


# --- parameters --------------------------------------------------------------------------------------------

def _ranged_parameters():
    from poulbot_behavior.robot_bridge_node import PARAMETERS

    return [spec for spec in PARAMETERS if spec.range is not None]


@pytest.fixture
def rclpy_context():
    with own_rclpy_context() as context:
        yield context


def _out_of_range(spec, above: bool):
    low, high = spec.range
    if isinstance(spec.default, int):
        return int(high) + 1 if above else int(low) - 1
    return float(high) * 2 + 1 if above else float(low) - 1.0


@pytest.mark.parametrize("spec", _ranged_parameters(), ids=lambda s: s.name)
def test_every_ranged_parameter_out_of_range_is_refused_at_start_up_with_its_range(spec, rclpy_context):
    from rclpy.parameter import Parameter

    from poulbot.tooling.ros_params import ParameterError
    from poulbot_behavior.robot_bridge_node import RobotBridgeNode

    for above in (False, True):
        value = _out_of_range(spec, above)
        with pytest.raises(ParameterError) as error:
            RobotBridgeNode(context=rclpy_context, parameter_overrides=[Parameter(spec.name, value=value)])
        low, high = spec.range
        assert spec.name in str(error.value) and f"Min: {low}, Max: {high}" in str(error.value), str(error.value)


def test_live_parameters_are_refused_out_of_range_read_only_or_against_the_rules(rclpy_context):
    from rclpy.parameter import Parameter

    from poulbot_behavior.robot_bridge_node import RobotBridgeNode

    unused = socket.socket()
    unused.bind(("127.0.0.1", 0))  # bound, never listening: connections are refused
    node = RobotBridgeNode(context=rclpy_context, parameter_overrides=[
        Parameter("port_url", value=f"socket://127.0.0.1:{unused.getsockname()[1]}")])
    try:
        for spec in _ranged_parameters():
            if spec.read_only:
                continue
            (result,) = node.set_parameters([Parameter(spec.name, value=_out_of_range(spec, True))])
            low, high = spec.range
            assert not result.successful and f"Min: {low}, Max: {high}" in result.reason, (spec.name, result.reason)
        (result,) = node.set_parameters([Parameter("reconnect_initial_s", value=6.0)])
        assert not result.successful and "must not exceed reconnect_max_s (5.0)" in result.reason
        (result,) = node.set_parameters([Parameter("port_url", value="socket://elsewhere:1")])
        assert not result.successful and "read-only" in result.reason
        (result,) = node.set_parameters([Parameter("reconnect_max_s", value=2.0)])
        assert result.successful and node.link.backoff.max_s == 2.0
    finally:
        node.close()
        node.destroy_node()
        unused.close()


@pytest.mark.parametrize("overrides, problem", [
    ({"port_url": "socket://127.0.0.1"}, "must look like socket://HOST:PORT"),
    ({"port_url": "bogus://x"}, "not usable by pyserial"),
    ({"port_url": ""}, "port URL is empty"),
    ({"table_file": "/nonexistent/table.yaml"}, "no such ASEBA table file"),
    ({"reconnect_initial_s": 8.0}, "reconnect_initial_s (8.0) must not exceed reconnect_max_s (5.0)"),
])
def test_malformed_start_up_values_are_refused_saying_what_is_wrong(overrides, problem, rclpy_context):
    from rclpy.parameter import Parameter

    from poulbot.tooling.ros_params import ParameterError
    from poulbot_behavior.robot_bridge_node import RobotBridgeNode

    with pytest.raises(ParameterError) as error:
        RobotBridgeNode(context=rclpy_context, parameter_overrides=[Parameter(k, value=v)
                                                                    for k, v in overrides.items()])
    assert problem in str(error.value)


def test_a_table_without_the_bridge_events_is_refused(tmp_path, rclpy_context):
    from rclpy.parameter import Parameter

    from poulbot.tooling.ros_params import ParameterError
    from poulbot_behavior.robot_bridge_node import RobotBridgeNode

    text = (Path(__file__).resolve().parents[1] / "config" / "aseba_table.yaml").read_text()
    table = tmp_path / "table.yaml"
    table.write_text(text.replace("  stop_call:", "  halt_call:"))
    with pytest.raises(ParameterError, match="no event 'stop_call'"):
        RobotBridgeNode(context=rclpy_context, parameter_overrides=[Parameter("table_file", value=str(table))])


# --- bad commands (issue 21) ------------------------------------------------------------------------------

def _led(intensity: float = 1.0, blink_period_s: float = 0.0, pattern_name: str = "bad"):
    from poulbot_msgs.msg import LedPattern
    from std_msgs.msg import ColorRGBA

    return LedPattern(pattern_name=pattern_name, intensity=intensity, blink_period_s=blink_period_s,
                      colors=[ColorRGBA(r=0.0, g=1.0, b=0.0, a=1.0)] * 72)


class DiagnosticsWatch:
    """The bridge's refusal counts as it publishes them on /diagnostics."""

    def __init__(self, ros):
        from diagnostic_msgs.msg import DiagnosticArray

        from poulbot.tooling.qos import state_qos

        self.counts: dict[str, int] = {}
        ros.node.create_subscription(DiagnosticArray, "/diagnostics", self._on, state_qos(50))

    def _on(self, message) -> None:
        for status in message.status:
            if status.name.startswith("/robot_bridge"):
                self.counts = {kv.key: int(kv.value) for kv in status.values}


def test_bad_leds_cmd_vel_and_calls_are_refused_counted_and_the_bridge_obeys_the_next_valid_one(tmp_path):
    """Issue 21: one LED message {intensity 1, blink_period_s 40} (or a NaN) killed the bridge, even with the
    link down. Now refused with its field and range, counted in /diagnostics, and the bridge goes on."""
    from poulbot_msgs.msg import SoundCall

    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # nothing listens there yet: the link is down
    log = tmp_path / "bridge.log"
    bad_leds = [_led(1.0, 40.0), _led(1.0, math.nan), _led(math.nan, 0.5), _led(1.5, 0.0), _led(1.0, -1.0)]
    with _bridge(port, tmp_path) as bridge, ros_node("bad_commands") as ros:
        observer, diagnostics = BridgeObserver(ros), DiagnosticsWatch(ros)
        ros.spin_until(lambda: observer.leds.get_subscription_count() and observer.cmd.get_subscription_count()
                       and observer.call.get_subscription_count(), 30.0, "the bridge's subscriptions")
        observer.wait_link(observer.RobotState.LINK_LOST, 30.0, "the link down")
        for message in bad_leds:
            observer.leds.publish(message)
        ros.spin_until(lambda: diagnostics.counts.get("leds out of range") == len(bad_leds), 20.0,
                       "the refusals counted with the link down")
        assert bridge.poll() is None
        text = log.read_text()
        assert "blink_period_s = 40.0 s is outside [0, 32.767] s (0 = steady)" in text, text

        peer = FakeRobot(port)
        try:
            ros.spin_until(lambda: len(peer.messages()) >= 3, 30.0, "the bridge's greeting")
            for message in bad_leds:
                observer.leds.publish(message)
            observer.leds.publish(_led(0.5, 2.0, "good"))
            ros.spin_until(lambda: len(peer.events("set_leds")) >= 3, 10.0, "the valid pattern's events")
            assert [e[:2] for e in peer.events("set_leds")] == [(0, 2000), (1, 2000), (2, 2000)]
            assert peer.events("set_leds")[0][2:4] == (0, 16 << 5)  # still; g 0.5 of 31
            ros.spin_until(lambda: observer.states and observer.states[-1].led_pattern == "good", 10.0,
                           "the valid pattern in state")

            # cmd_vel: NaN/inf refused and the robot stopped; finite speeds clamped to the limits.
            observer.cmd.publish(observer.twist(0.1, 0.0))
            ros.spin_until(lambda: (100, 100) in peer.events("set_speed"), 10.0, "a valid set_speed")
            observer.cmd.publish(observer.twist(math.nan, 0.0))
            ros.spin_until(lambda: peer.events("set_speed")[-1] == (0, 0), 10.0, "the stop after a NaN speed")
            observer.cmd.publish(observer.twist(0.05, math.inf))  # (cmd_vel keeps the newest only: one at a time)
            ros.spin_until(lambda: diagnostics.counts.get("cmd_vel not finite") == 2, 10.0, "the inf refused")
            observer.cmd.publish(observer.twist(1e9, 0.0))
            ros.spin_until(lambda: peer.events("set_speed")[-1] == (300, 300), 10.0, "a clamped set_speed")

            # Calls: NaN volume, a 100 s call, an unknown action refused; the valid one played.
            def call(**fields):
                values = dict(action=SoundCall.ACTION_PLAY, sound_name="maternal", frequency_hz=0.0,
                              duration_s=0.2, repetition_rate_hz=1.0, repetitions=3, volume=0.5)
                return SoundCall(**{**values, **fields})

            for bad in (call(volume=math.nan), call(duration_s=100.0), call(action=7), call(sound_name="bark")):
                observer.call.publish(bad)
            observer.call.publish(call())
            ros.spin_until(lambda: peer.events("play_call"), 10.0, "the valid call")
            assert peer.events("play_call") == [(TABLE.sounds.index("maternal"), 0, 200, 100, 3, 50)]
            ros.spin_until(lambda: diagnostics.counts.get("leds out of range") == 2 * len(bad_leds)
                           and diagnostics.counts.get("cmd_vel not finite") == 2
                           and diagnostics.counts.get("call out of range") == 3
                           and diagnostics.counts.get("call sound unknown") == 1, 20.0,
                           f"every refusal counted in /diagnostics (so far {diagnostics.counts})")
            assert bridge.poll() is None
            text = log.read_text()
            assert "volume = nan is outside [0, 1]" in text and "sound 'bark' is not in" in text, text
            assert "Traceback" not in text
        finally:
            peer.close()
