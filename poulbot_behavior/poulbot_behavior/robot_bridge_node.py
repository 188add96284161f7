"""robot_bridge: the real PoulBot behind the simulator's topic interface, so that the behaviour node cannot tell
them apart. It talks ASEBA over a serial link (pyserial URL: a Bluetooth serial device, or socket://host:port)
with the event table of a YAML file (poulbot.robot.aseba_table), which the robot's program
(poulbot_behavior/aseba/*.aesl, written from the same table) implements.

In the robot's namespace: subscribes `cmd_vel` (-> set_speed, capped), `leds` (-> set_leds, one per ring),
`call` (-> play_call / stop_call); publishes `state` (link, behaviour, battery, measured velocity), `battery`,
`proximity` from the robot's events. Also `experiment/events` on link loss and recovery.

The program sends a heartbeat every HEARTBEAT_MS (the table's constants), so a quiet robot that is alive
keeps the link up under `link_timeout_s`; the heartbeat also carries the program's speed limit (which the
bridge sets with set_speed_limit and checks) and the count of its own watchdog's stops: the program stops the
wheels when no set_speed came for WATCHDOG_MS, e.g. when the bridge was killed.

Safety: the robot is sent a stop (speed 0) as the first message of every connection (it may still run the last
command it heard before the link broke, and the behaviour node's commands are stale by then), when no cmd_vel
arrived within `cmd_timeout_s`, and at shutdown (SIGINT, SIGTERM) before the port is closed. Commands given
while the link is down are dropped, not replayed.

Bad input (poulbot.robot.commands, the same checks as the simulators'): a cmd_vel with a NaN or infinite speed is
refused and the robot stopped; finite speeds are clamped to max_linear_mps / max_angular_radps and the treels to
max_wheel_mps. An LED pattern or a call with any field out of its range (NaN included) is refused whole, link up
or down, and the previous one stays. Every refusal is counted by kind (health_of(node): the log, once per kind,
and /diagnostics); so are the frames the stream decoder drops (on the line: implausible headers or payloads,
truncated frames) and the events the table does not know or that do not fit it.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

from geometry_msgs.msg import Twist
from poulbot_msgs.msg import ExperimentEvent, LedPattern, Proximity, RobotState, SoundCall
from rclpy.node import Node
from sensor_msgs.msg import BatteryState

from poulbot.robot import aseba_codec as codec
from poulbot.robot.commands import KIND_CALL, KIND_LEDS, CommandError, check_call, check_leds, check_twist
from poulbot.robot.aseba_link import AsebaLink, Backoff, LinkState, check_port_url
from poulbot.robot.aseba_table import FROM_ROBOT, TableError, check_bridge_events, load_table
from poulbot.robot.body import IR_RANGE_M, MAX_ANGULAR_RADPS, MAX_LINEAR_MPS, WHEEL_BASE_M
from poulbot.robot.led_patterns import check_ring_blinks, check_ring_rotations
from poulbot.robot.wheels import cap_wheels, twist_to_wheels, wheels_to_twist
from poulbot.tooling.config_files import package_config_file
from poulbot.tooling.node_health import health_of
from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import command_qos, event_qos, state_qos
from poulbot.tooling.ros_params import ParamSpec, ParameterError, ParameterNode, not_above
from poulbot_behavior.conversions import (bridge_battery_message, bridge_proximity_message, bridge_state_message,
                                          led_ring_values)

PARAMETERS = [
    ParamSpec("robot_id", "poulbot1", "namespace of the robot's topics", read_only=True),
    ParamSpec("port_url", "/dev/rfcomm0", "pyserial URL of the robot: a serial device (Bluetooth: /dev/rfcommN) or "
              "socket://HOST:PORT", read_only=True),
    ParamSpec("baudrate", 115200, "serial baud rate (ignored by socket://)", range=(1200, 4_000_000), read_only=True),
    ParamSpec("table_file", "", "ASEBA event/variable table (YAML); empty = poulbot_behavior's "
              "config/aseba_table.yaml", read_only=True),
    ParamSpec("reconnect_initial_s", 0.2, "first delay before reconnecting; doubles after each failed attempt",
              range=(0.01, 10.0)),
    ParamSpec("reconnect_max_s", 5.0, "longest delay between reconnection attempts", range=(0.1, 120.0),
              constraints="reconnect_initial_s <= reconnect_max_s"),
    ParamSpec("link_timeout_s", 2.0, "the link counts as lost when nothing arrived for this long (the robot's "
              "program sends a heartbeat every HEARTBEAT_MS; 0 = only on a port error, and a dead Bluetooth link may "
              "give none)", range=(0.0, 60.0), read_only=True),
    ParamSpec("cmd_timeout_s", 0.5, "the robot is stopped when no cmd_vel arrived for this long",
              range=(0.05, 5.0)),
    ParamSpec("max_linear_mps", MAX_LINEAR_MPS, "cap on the commanded linear speed", range=(0.0, 0.5)),
    ParamSpec("max_angular_radps", MAX_ANGULAR_RADPS, "cap on the commanded angular speed",
              range=(0.0, 10.0)),
    ParamSpec("max_wheel_mps", MAX_LINEAR_MPS, "cap on each treel's speed (both scaled together, so the "
              "path's curvature is kept); also sent as the robot program's own limit (set_speed_limit)",
              range=(0.0, 0.5)),
    ParamSpec("wheel_base_m", WHEEL_BASE_M, "distance between the treels", range=(0.05, 0.5),
              read_only=True),
    ParamSpec("ir_range_max_m", IR_RANGE_M, "IR readings at or beyond this distance mean nothing in range",
              range=(0.01, 2.0), read_only=True),
    ParamSpec("state_rate_hz", 10.0, "rate of `state`", range=(1.0, 50.0), read_only=True),
]


def _check_rules(values) -> str | None:
    return not_above(values, "reconnect_initial_s", "reconnect_max_s")


def _check_heartbeat(link_timeout_s: float, table) -> None:
    """A link timeout shorter than three heartbeats would drop a robot that is alive but has nothing to say."""
    heartbeat_s = table.constants.get("HEARTBEAT_MS", 0) / 1000.0
    if 0 < link_timeout_s < 3 * heartbeat_s - 1e-9:
        raise ValueError(f"link_timeout_s = {link_timeout_s:g} s is shorter than three of the robot's heartbeats "
                         f"(HEARTBEAT_MS = {heartbeat_s * 1000:g} in {table.source}): use at least "
                         f"{3 * heartbeat_s:g} s, or 0")


def _table_path(value: str) -> Path:
    return Path(value) if value else package_config_file("poulbot_behavior", "aseba_table.yaml", __file__)


_LINK_FIELD = {LinkState.CONNECTING: RobotState.LINK_UNKNOWN, LinkState.CONNECTED: RobotState.LINK_CONNECTED,
               LinkState.LOST: RobotState.LINK_LOST}


class RobotBridgeNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("robot_bridge", PARAMETERS, validate=_check_rules, **node_kwargs)
        p = self.params.values
        self.robot_id = p["robot_id"]
        try:
            check_port_url(p["port_url"])
            self.table = load_table(_table_path(p["table_file"]))
            check_bridge_events(self.table)
            _check_heartbeat(p["link_timeout_s"], self.table)
        except (ValueError, TableError) as error:
            raise ParameterError(str(error)) from None
        self.stop_message = self.table.encode("set_speed", left=0.0, right=0.0)

        # What the robot said of itself (NaN / empty until it says it).
        self.voltage_v = self.fraction = math.nan
        self.behavior, self.measured_twist, self.motors_enabled = "", (math.nan, math.nan), False
        self.led_pattern = ""
        self.counts = {"unknown_events": 0, "malformed_events": 0, "commands_dropped": 0, "watchdog_stops": 0}
        self.last_command_time = None  # monotonic time of the last cmd_vel acted on; None = stopped
        self.speed_limit_confirmed = None
        self.robot_watchdog_stops = 0  # as the robot's heartbeat last said
        self.dropped_reported = (0, 0, 0, 0)
        self.line_drops_counted: dict[str, int] = {}

        self.state_pub = self.create_publisher(RobotState, f"{self.robot_id}/state", state_qos())
        self.battery_pub = self.create_publisher(BatteryState, f"{self.robot_id}/battery", state_qos())
        self.proximity_pub = self.create_publisher(Proximity, f"{self.robot_id}/proximity", state_qos())
        self.event_pub = self.create_publisher(ExperimentEvent, "experiment/events", event_qos())
        self.create_subscription(Twist, f"{self.robot_id}/cmd_vel", self._on_cmd_vel, command_qos())
        self.create_subscription(LedPattern, f"{self.robot_id}/leds", self._on_leds, state_qos())
        self.create_subscription(SoundCall, f"{self.robot_id}/call", self._on_call, state_qos())

        self.link = AsebaLink(p["port_url"], rules=self.table.frame_rules(),
                              backoff=Backoff(p["reconnect_initial_s"], p["reconnect_max_s"]),
                              baudrate=p["baudrate"], silence_timeout_s=p["link_timeout_s"],
                              on_connected=self._greet)
        self.add_post_set_parameters_callback(self._retune)
        self.link_state = LinkState.CONNECTING
        self.create_timer(0.01, self._drain_link)
        self.create_timer(0.05, self._watchdog)
        self.create_timer(1.0 / p["state_rate_hz"], self._publish_state)
        self.link.start()
        self.get_logger().info(f"{self.robot_id}: ASEBA robot node {self.table.node_id} on {p['port_url']}, "
                               f"table {self.table.source}")

    # --- commands to the robot ----------------------------------------------------------------------------------

    def _greet(self, link: AsebaLink) -> None:
        """In the link thread, first thing on every connection: stop, then find the node and set its limit."""
        self.last_command_time = None
        link.send(self.stop_message, codec.list_nodes(), *self._speed_limit_messages())

    def _wheel_speeds(self, message: Twist) -> tuple[float, float]:
        """Clamped to the limits; CommandError for a speed that is not finite."""
        p = self.params.values
        linear, angular = check_twist(message.linear.x, message.angular.z, p["max_linear_mps"],
                                      p["max_angular_radps"])
        return cap_wheels(*twist_to_wheels(linear, angular, p["wheel_base_m"]), p["max_wheel_mps"])

    def _on_cmd_vel(self, message: Twist) -> None:
        try:
            left, right = self._wheel_speeds(message)
        except CommandError as error:
            # Unreadable: stop rather than let the previous command run on.
            self._refuse(error.kind, str(error))
            self.last_command_time = None
            self.link.send(self.stop_message)
            return
        if self.link.send(self.table.encode("set_speed", left=left, right=right)):
            self.last_command_time = time.monotonic() if (left, right) != (0.0, 0.0) else None
        else:
            self.counts["commands_dropped"] += 1

    def _watchdog(self) -> None:
        if self.last_command_time is None:
            return
        if time.monotonic() - self.last_command_time > self.params.values["cmd_timeout_s"]:
            self.last_command_time = None
            self.counts["watchdog_stops"] += 1
            self.link.send(self.stop_message)
            self.get_logger().warning(f"{self.robot_id}: no cmd_vel for {self.params.values['cmd_timeout_s']:g} s:"
                                      " robot stopped")

    def _refuse(self, kind: str, detail: str) -> None:
        health_of(self).refuse(kind, f"{self.robot_id}: {detail}")

    def _on_leds(self, message: LedPattern) -> None:
        try:
            _rgb, _intensity, blink_s = check_leds(message)
            rotations = check_ring_rotations(message)
            blinks = check_ring_blinks(message, blink_s)
            events = [self.table.encode("set_leds", ring=ring, blink_period=blink, rotation=rotation, rgb=values)
                      for ring, (values, rotation, blink) in
                      enumerate(zip(led_ring_values(message), rotations, blinks))]
        except (CommandError, TableError) as error:  # (TableError: a table whose words cannot carry the values)
            self._refuse(KIND_LEDS, str(error))
            return
        if self.link.send(*events):
            self.led_pattern = message.pattern_name
        else:
            self.counts["commands_dropped"] += 1

    def _on_call(self, message: SoundCall) -> None:
        try:
            play = check_call(message)
            sound = self.table.sound_index(message.sound_name) if play else None
        except (CommandError, TableError) as error:
            self._refuse(KIND_CALL if isinstance(error, CommandError) else "call sound unknown", str(error))
            return
        try:
            if play:
                event = self.table.encode(
                    "play_call", sound=sound, frequency=message.frequency_hz,
                    duration=message.duration_s, repetition_rate=message.repetition_rate_hz,
                    repetitions=message.repetitions, volume=message.volume)
            else:
                event = self.table.encode("stop_call")
        except TableError as error:  # (a table whose words cannot carry the values)
            self._refuse(KIND_CALL, str(error))
            return
        if not self.link.send(event):
            self.counts["commands_dropped"] += 1

    def _speed_limit_messages(self) -> list[codec.Message]:
        """The wheel cap as the robot program's own limit (its heartbeat says it back)."""
        self.speed_limit_confirmed = None
        return [self.table.encode("set_speed_limit", limit=self.params.values["max_wheel_mps"])]

    def _retune(self, parameters) -> None:
        # rclpy runs post-set callbacks newest first, so the table's own update of `values` comes after this.
        p = {**self.params.values, **{parameter.name: parameter.value for parameter in parameters}}
        self.params.values.update(p)
        self.link.backoff.initial_s, self.link.backoff.max_s = p["reconnect_initial_s"], p["reconnect_max_s"]
        if any(parameter.name == "max_wheel_mps" for parameter in parameters):
            self.link.send(*self._speed_limit_messages())

    # --- what the robot says --------------------------------------------------------------------------------

    def _drain_link(self) -> None:
        for item in self.link.poll():
            if item.status is not None:
                self._on_link_status(item.status)
            else:
                self._on_message(item.message)

    def _on_link_status(self, status) -> None:
        self.link_state = status.state
        stamp = self.get_clock().now().to_msg()
        if status.state is LinkState.CONNECTED:
            self.get_logger().info(f"{self.robot_id}: link up on {self.link.url} (stop sent)")
            if self.link.connections > 1:
                self._event(ExperimentEvent.TYPE_LINK_RESTORED, f"{self.robot_id}: link restored", stamp)
        elif status.attempt == 0:  # just lost
            self.motors_enabled, self.measured_twist = False, (math.nan, math.nan)
            self.get_logger().warning(f"{self.robot_id}: link lost ({status.reason}); reconnecting in "
                                      f"{status.retry_in_s:.2f} s")
            self._event(ExperimentEvent.TYPE_LINK_LOST, f"{self.robot_id}: link lost: {status.reason}", stamp)
        else:
            # (rclpy refuses two severities from one call site, hence no conditional logger)
            self.get_logger().info(f"{self.robot_id}: connection attempt {status.attempt} to {self.link.url} failed "
                                   f"({status.reason}); next in {status.retry_in_s:.2f} s")
        self._publish_state()

    def _on_message(self, message: codec.Message) -> None:
        try:
            if message.type == codec.MessageType.NODE_PRESENT:
                node, version = codec.parse_node_present(message)
                self.get_logger().info(f"{self.robot_id}: ASEBA node {node} present (protocol {version})")
                return
            event = self.table.decode(message)
        except (codec.CodecError, TableError) as error:
            self.counts["malformed_events"] += 1
            self._refuse("aseba message malformed", str(error))
            return
        if event is None or event.name not in FROM_ROBOT:
            self.counts["unknown_events"] += 1
            self._refuse("aseba message unexpected", f"message type 0x{message.type:04x} from node "
                         f"{message.source} ({event.name if event else 'not in ' + self.table.source}) is not one "
                         "the bridge reads")
            return
        stamp = self.get_clock().now().to_msg()
        values = event.values
        if event.name == "battery":
            self.voltage_v, self.fraction = values["voltage"], values["percentage"]
            self.battery_pub.publish(bridge_battery_message(self.robot_id, stamp, self.voltage_v, self.fraction))
        elif event.name == "proximity":
            self.proximity_pub.publish(bridge_proximity_message(self.robot_id, stamp, values["ranges"],
                                                                self.params.values["ir_range_max_m"]))
        elif event.name == "heartbeat":
            self._on_heartbeat(values)
        else:
            self.behavior = self.table.behavior_name(values["behavior"])
            self.motors_enabled = bool(values["motors_enabled"])
            self.measured_twist = wheels_to_twist(values["left"], values["right"], self.params.values["wheel_base_m"])

    def _on_heartbeat(self, values) -> None:
        """The robot's speed limit checked against ours (logged when that changes), and its watchdog's stops."""
        limit_mps, wanted = values["speed_limit"], self.params.values["max_wheel_mps"]
        confirmed = abs(limit_mps - wanted) <= 1.5 / self.table.event("heartbeat").arguments[1].scale
        if confirmed != self.speed_limit_confirmed:
            self.speed_limit_confirmed = confirmed
            if confirmed:
                self.get_logger().info(f"{self.robot_id}: robot speed limit = {limit_mps:g} m/s, as set")
            else:
                self.get_logger().warning(f"{self.robot_id}: robot speed limit = {limit_mps:g} m/s, not the "
                                          f"{wanted:g} m/s sent: is the robot running poulbot_behavior/aseba's program?")
        stops = int(values["watchdog_stops"])
        if stops > self.robot_watchdog_stops:
            self.get_logger().warning(f"{self.robot_id}: the robot's own watchdog stopped the wheels ({stops} time(s) "
                                      "so far): no set_speed reached it for WATCHDOG_MS")
        self.robot_watchdog_stops = stops

    def _event(self, kind: int, description: str, stamp) -> None:
        event = ExperimentEvent(type=kind, source=self.get_fully_qualified_name(), robot_id=self.robot_id,
                                description=description)
        event.header.stamp = stamp
        self.event_pub.publish(event)

    def _count_line_drops(self, stats) -> None:
        """The decoder's drops and the link thread's errors (counted in the link thread) as refusals, by kind."""
        for kind, count in (("aseba line garbage", stats.garbage_runs),
                            ("aseba frame truncated", stats.truncated_frames),
                            ("aseba frame unconfirmed", stats.unconfirmed_frames)):
            for _ in range(count - self.line_drops_counted.get(kind, 0)):
                self._refuse(kind, f"{stats.garbage_runs} garbage run(s), {stats.truncated_frames} truncated and "
                             f"{stats.unconfirmed_frames} unconfirmed frame(s) dropped so far")
            self.line_drops_counted[kind] = count
        errors = self.link.thread_errors.total
        for _ in range(errors - self.line_drops_counted.get("link thread", 0)):
            self._refuse("aseba link thread error", f"the link reconnects; {self.link.last_thread_error.strip()}")
        self.line_drops_counted["link thread"] = errors

    def _publish_state(self) -> None:
        stats = self.link.stream_stats
        self._count_line_drops(stats)
        dropped = (stats.rejected, self.counts["unknown_events"], self.counts["malformed_events"],
                   self.counts["commands_dropped"])
        if dropped != self.dropped_reported:  # counted as they happen, reported at most at the state rate
            self.dropped_reported = dropped
            self.get_logger().warning(
                f"{self.robot_id}: dropped so far: {stats.garbage_runs} garbage run(s) ({stats.garbage_bytes} bytes), "
                f"{stats.truncated_frames} truncated frame(s) and {stats.unconfirmed_frames} unconfirmed one(s) "
                f"(whole but followed by junk) on the line ({stats.frames} frames decoded), "
                f"{self.counts['unknown_events']} unknown and {self.counts['malformed_events']} malformed event(s), "
                f"{self.counts['commands_dropped']} command(s) not sent (link down)")
        linear, angular = self.measured_twist
        self.state_pub.publish(bridge_state_message(
            self.robot_id, self.get_clock().now().to_msg(), _LINK_FIELD[self.link_state], self.behavior,
            self.voltage_v, self.fraction, linear, angular,
            self.motors_enabled and self.link_state is LinkState.CONNECTED, self.led_pattern))

    def close(self) -> None:
        """Stop the robot, then close the link (run by node_runner on SIGINT/SIGTERM, before the node goes)."""
        sent = self.link.connected and self.link.send(self.stop_message)
        self.link.close()
        # After a signal the context is shut down and the logger could not reach /rosout.
        print(f"[INFO] [robot_bridge]: {self.robot_id}: {'stop sent, ' if sent else ''}link closed", flush=True)


main = main_for(RobotBridgeNode)
