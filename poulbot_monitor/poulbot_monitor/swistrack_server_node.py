"""swistrack_server: the SwisTrack-compatible NMEA stream on TCP (port 3000, loopback by default), for existing
SwisTrack clients and users' scripts. Sentences and commands: poulbot.monitor.nmea; the server core, in its own
thread so that no client can block this node's executor: poulbot.monitor.nmea_server.

One step ($STEP_START, $FRAMENUMBER, a $PARTICLE per chick and per robot, $STEP_STOP) per `tracking/chicks`
message, with the robots of `vision/robots` of the same frame (the same stamp, waited for up to 50 ms; else the
newest earlier one). `$START` and `$STOP` when a session starts and ends (experiment/events). New data in new
sentences: `$ROBOT` (<robot>/state), `$BEHAVIOR` (behavior/status), `$GROUP` (tracking/group), `$EVENT`
(experiment/events).

Emergency stop, from ANY client, no token needed (stopping is always safe): `$ESTOP` (or `$ESTOP,true`) calls
the behaviour node's `behavior/emergency_stop` (std_srvs/SetBool, data=true); the answer is `$OK,ESTOP,<the
behaviour node's message>` once it is engaged, or `$ERROR,failed,ESTOP,<why>` (no behaviour node, no answer within
service_timeout_s). Releasing it, `$ESTOP,false`, needs the token like every control command.

Control commands, from an authenticated client only ($AUTH,<token>, the token being the first line of
`token_file`): `$ESTOP,false` releases the emergency stop, `$RUN,false|true` calls the behaviour node's
`behavior/pause` (std_srvs/SetBool, true = pause), `$START[,experiment]` its `experiment/start`,
`$STOP[,reason]` its `experiment/stop`; the service's answer comes back as `$OK` or `$ERROR,failed`. Identical
requests while one is in flight share its call and its answer.

Every refused line, connection and token (by kind: malformed, bad_checksum, line_too_long, unknown_command,
bad_argument, unauthenticated, bad_token, rate_limited, server_full, evicted_idle, idle_timeout, slow_client, ...)
is counted and reaches /diagnostics as `nmea <kind>` (health_of(node)); token-guessing limits and the slot policy:
poulbot.monitor.nmea_server."""
from __future__ import annotations

import collections
import os
import stat
import threading
import time
from datetime import datetime, timezone
from pathlib import Path

from poulbot_msgs.msg import BehaviorStatus, ExperimentEvent, GroupState, RobotDetectionArray, RobotState, \
    TrackedChickArray
from poulbot_msgs.srv import StartExperiment, StopExperiment
from rclpy.node import Node
from std_srvs.srv import SetBool

from poulbot.tooling.node_health import health_of

from poulbot.monitor.nmea import FIELD_ORDERS, iso_date, sentence, step_sentences
from poulbot.monitor.nmea_server import NmeaServer
from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import event_qos, sensor_qos, state_qos
from poulbot.tooling.ros_params import ParameterError, ParamSpec, ParameterNode
from poulbot_monitor.conversions import (behavior_sentence, chick_particles, event_sentence, group_sentence,
                                         robot_particles, robot_sentence, stamp_to_s)

PARAMETERS = [
    ParamSpec("port", 3000, "TCP port (SwisTrack's is 3000; 0 = any free port, logged at start)",
              range=(0, 65535), read_only=True),
    ParamSpec("bind_address", "127.0.0.1", "address to listen on: 127.0.0.1 = this machine only, 0.0.0.0 = every "
              "interface (other PCs)", read_only=True),
    ParamSpec("token_file", "", "file whose first line is the token of $AUTH; empty = every control command "
              "($RUN, $START, $STOP) is refused", read_only=True),
    ParamSpec("field_order", "classic", "$PARTICLE fields: classic (SwisTrack 2007-2021) or 4.2",
              choices=FIELD_ORDERS, read_only=True),
    ParamSpec("robot_ids", ["poulbot1"], "robots whose <robot>/state is streamed as $ROBOT", read_only=True),
    ParamSpec("queue_sentences", 1000, "per client: sentences queued at most; beyond, its oldest steps are dropped",
              range=(10, 1000000), read_only=True),
    ParamSpec("write_timeout_s", 5.0, "a client that takes no data for this long is disconnected",
              range=(0.1, 3600.0), read_only=True),
    ParamSpec("send_buffer_bytes", 262144, "per client: the kernel's send buffer (bounds what a stuck client holds "
              "and how soon it is found)", range=(4096, 16777216), read_only=True),
    ParamSpec("max_clients", 32, "connections served at once", range=(1, 1000), read_only=True),
    ParamSpec("max_clients_per_address", 24, "unauthenticated connections one address may hold (at most "
              "max_clients); beyond, its oldest that never sent a sentence is closed", range=(1, 1000),
              read_only=True),
    ParamSpec("idle_timeout_s", 60.0, "a connection that never sent a sentence and was sent nothing for this long "
              "is closed (0 = never)", range=(0.0, 86400.0), read_only=True),
    ParamSpec("auth_max_delay_s", 60.0, "after 3 wrong tokens from one address, it waits 1 s, then 2 s, 4 s, ... "
              "up to this, between tries", range=(1.0, 86400.0), read_only=True),
    ParamSpec("service_timeout_s", 5.0, "control: how long the behaviour node's service may take to answer",
              range=(0.1, 60.0), read_only=True),
]
ROBOT_FRAMES_KEPT = 10  # vision/robots messages kept to pair each tracked frame with its own robots
PENDING_WAIT_S = 0.05  # how long a tracked frame waits for its own vision/robots
REFUSALS_FORWARD_S = 0.5  # how often the server thread's refusal counts are handed to /diagnostics


def read_token(path: Path) -> str:
    try:
        text = path.read_text()
    except OSError as error:
        raise ParameterError(f"token_file {path}: cannot read it ({error.strerror}): give a readable file whose "
                             "first line is the control token, or token_file:='' to refuse control") from None
    token = text.splitlines()[0].strip() if text.strip() else ""
    if len(token) < 8 or any(c in token for c in ",*$"):
        raise ParameterError(f"token_file {path}: the token (its first line) must have at least 8 characters and "
                             "no ',' '*' or '$'")
    return token


class SwisTrackServerNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("swistrack_server", PARAMETERS, **node_kwargs)
        p = self.params.values
        token = None
        if p["token_file"]:
            path = Path(p["token_file"]).expanduser()
            token = read_token(path)
            if os.stat(path).st_mode & (stat.S_IRWXG | stat.S_IRWXO):
                self.get_logger().warning(f"{path} is readable by other users: chmod 600 it")
        self.order = p["field_order"]
        self.robot_numbers: dict[str, int] = {}
        self.robot_frames: collections.OrderedDict = collections.OrderedDict()
        self.steps = 0
        self.pending: TrackedChickArray | None = None
        self.pending_since = 0.0
        self.pause_client = self.create_client(SetBool, "behavior/pause")
        self.estop_client = self.create_client(SetBool, "behavior/emergency_stop")
        self._in_flight: dict[tuple, list] = {}  # (command, fields) -> the replies waiting for its one call
        self._in_flight_lock = threading.Lock()
        self._forwarded: dict[str, int] = {}
        if p["max_clients_per_address"] > p["max_clients"]:
            raise ParameterError(f"max_clients_per_address ({p['max_clients_per_address']}) cannot exceed "
                                 f"max_clients ({p['max_clients']})")
        self.start_client = self.create_client(StartExperiment, "experiment/start")
        self.stop_client = self.create_client(StopExperiment, "experiment/stop")
        self.server = NmeaServer(p["bind_address"], p["port"], token, self._on_control,
                                 queue_sentences=p["queue_sentences"], write_timeout_s=p["write_timeout_s"],
                                 max_clients=p["max_clients"], send_buffer_bytes=p["send_buffer_bytes"],
                                 log=lambda text: self.get_logger().info(text),
                                 max_clients_per_address=p["max_clients_per_address"],
                                 idle_timeout_s=p["idle_timeout_s"], auth_max_delay_s=p["auth_max_delay_s"])
        try:
            self.server.start()
        except OSError as error:
            raise ParameterError(str(error)) from None

        self.create_subscription(TrackedChickArray, "tracking/chicks", self._on_chicks, state_qos(depth=20))
        self.create_subscription(RobotDetectionArray, "vision/robots", self._on_robots, sensor_qos())
        for robot_id in p["robot_ids"]:
            self.create_subscription(RobotState, f"{robot_id}/state", self._on_robot_state, state_qos())
        self.create_subscription(BehaviorStatus, "behavior/status", self._on_behavior, state_qos())
        self.create_subscription(GroupState, "tracking/group", self._on_group, state_qos(depth=20))
        self.create_subscription(ExperimentEvent, "experiment/events", self._on_event, event_qos())
        self.create_timer(PENDING_WAIT_S, self._flush_pending)
        self.create_timer(REFUSALS_FORWARD_S, self._forward_refusals)
        self.get_logger().info(f"NMEA stream on {p['bind_address']}:{self.server.port} ({self.order} $PARTICLE "
                               f"order; control {'with token' if token else 'disabled: no token_file'})")

    # --- ROS in, sentences out (the server's broadcast never blocks) ------------------------------------------
    def _on_robots(self, message: RobotDetectionArray) -> None:
        key = (message.header.stamp.sec, message.header.stamp.nanosec)
        self.robot_frames[key] = message
        while len(self.robot_frames) > ROBOT_FRAMES_KEPT:
            self.robot_frames.popitem(last=False)
        if self.pending is not None and self._key(self.pending) == key:
            self._emit(self.pending)

    def _on_chicks(self, message: TrackedChickArray) -> None:
        # The two topics arrive in either order: a frame waits for its own robots until the next frame, or
        # PENDING_WAIT_S, then goes with the newest earlier detection (best effort may have lost its own).
        if self.pending is not None:
            self._emit(self.pending)
        if self._key(message) in self.robot_frames:
            self._emit(message)
        else:
            self.pending, self.pending_since = message, time.monotonic()

    def _flush_pending(self) -> None:
        if self.pending is not None and time.monotonic() - self.pending_since >= PENDING_WAIT_S:
            self._emit(self.pending)

    @staticmethod
    def _key(message) -> tuple[int, int]:
        return message.header.stamp.sec, message.header.stamp.nanosec

    def _emit(self, message: TrackedChickArray) -> None:
        self.pending = None
        key = self._key(message)
        robots = self.robot_frames.get(key)
        if robots is None:
            robots = next((m for k, m in reversed(self.robot_frames.items()) if k <= key), None)
        particles = chick_particles(message)
        names: dict[int, str] = {}
        if robots is not None:
            robot_list, names = robot_particles(robots, self.robot_numbers)
            particles += robot_list
        self.server.broadcast(step_sentences(message.frame_number, particles, self.order, names))
        self.steps += 1

    def _on_robot_state(self, message: RobotState) -> None:
        self.server.broadcast([("ROBOT", robot_sentence(message))])

    def _on_behavior(self, message: BehaviorStatus) -> None:
        self.server.broadcast([("BEHAVIOR", behavior_sentence(message))])

    def _on_group(self, message: GroupState) -> None:
        self.server.broadcast([("GROUP", group_sentence(message))])

    def _on_event(self, message: ExperimentEvent) -> None:
        items = [("EVENT", event_sentence(message))]
        session = {ExperimentEvent.TYPE_SESSION_START: "START", ExperimentEvent.TYPE_SESSION_END: "STOP"}
        if message.type in session:
            stamp_s = stamp_to_s(message.header.stamp)
            # A simulated clock's stamps are not dates: then the time the stream learnt of it.
            when = (datetime.fromtimestamp(stamp_s, timezone.utc) if stamp_s > 946684800
                    else datetime.now(timezone.utc))
            name = session[message.type]
            items.insert(0, (name, sentence(name, iso_date(when))))
        self.server.broadcast(items)

    def _forward_refusals(self) -> None:
        """The server thread counts what it refuses; this (the executor's thread) hands the new ones to
        health_of(node), which logs the first of each kind and publishes the counts on /diagnostics."""
        health = health_of(self)
        for kind, n in self.server.refusal_counts().items():
            new = n - self._forwarded.get(kind, 0)
            if new <= 0:
                continue
            self._forwarded[kind] = n
            detail = self.server.refusal_detail(kind)
            for _ in range(new):
                health.refuse(f"nmea {kind}", detail)

    # --- control (called from the server thread; answers through `reply`, once) ------------------------------
    def _on_control(self, command: str, fields, reply) -> None:
        # A flood of the same request (say $ESTOP from every viewer at once) makes one service call.
        key = (command, tuple(fields))
        with self._in_flight_lock:
            waiting = self._in_flight.get(key)
            if waiting is not None:
                waiting.append(reply)
                return
            self._in_flight[key] = [reply]

        def answer(ok: bool, text: str) -> None:
            with self._in_flight_lock:
                replies = self._in_flight.pop(key, [])
            for waiting_reply in replies:
                waiting_reply(ok, text)

        self._call(command, fields, answer)

    def _call(self, command: str, fields, reply) -> None:
        if command == "ESTOP":
            client, request = self.estop_client, SetBool.Request(data=fields[0].lower() == "true")
        elif command == "RUN":
            client, request = self.pause_client, SetBool.Request(data=fields[0].lower() == "false")
        elif command == "START":
            client = self.start_client
            request = StartExperiment.Request(experiment=fields[0] if fields else "",
                                              operator_note="started from the NMEA stream")
        else:
            client = self.stop_client
            request = StopExperiment.Request(reason=(fields[0] if fields and fields[0] else
                                                     "stopped from the NMEA stream"))
        if not client.service_is_ready():
            reply(False, f"no behaviour node answers {client.srv_name}: is it running?")
            return
        answered = threading.Lock()

        def once(ok: bool, text: str) -> None:
            if answered.acquire(blocking=False):
                reply(ok, text.replace(",", ";"))

        timer = threading.Timer(self.params.values["service_timeout_s"], once, (False, f"{client.srv_name} did not "
                                f"answer within {self.params.values['service_timeout_s']} s"))
        timer.daemon = True
        timer.start()
        future = client.call_async(request)

        def done(f) -> None:
            timer.cancel()
            result = f.result()
            if result is None:
                once(False, f"{client.srv_name} failed: {f.exception()}")
            else:
                once(bool(result.success), result.message or command)

        future.add_done_callback(done)

    def close(self) -> None:
        self.server.close()
        print(f"{self.steps} steps streamed", flush=True)


main = main_for(SwisTrackServerNode)
