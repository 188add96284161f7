"""web_monitor: the arena live in a web page (top view and 3D), served on loopback by default.

Subscribes `tracking/chicks` (one frame pushed per tracked frame, so at the camera rate), `tracking/group`,
`vision/robots`, `<robot>/state`, `<robot>/leds`, `<robot>/battery`, `behavior/status`, `experiment/events` and
`/parameter_events`. The page's parameter panel and its start / pause / resume / stop buttons go to the behaviour
node through its parameter services and its `experiment/start`, `behavior/pause`, `experiment/stop` services;
each of them needs the token read from `token_file`. The page's emergency stop button engages the behaviour
node's `behavior/emergency_stop` without the token (any viewer may stop the robot); releasing it needs the token.
The HTTP + WebSocket server (poulbot.monitor.web_server) runs in a thread of its own; requests cross to the
executor through a guard condition. Every refused request or connection is counted by kind, on /diagnostics
and on the page."""
from __future__ import annotations

import collections
import json
import threading
import time
from pathlib import Path

from poulbot_msgs.msg import BehaviorStatus, ExperimentEvent, GroupState, LedPattern, RobotDetectionArray, RobotState
from poulbot_msgs.msg import TrackedChickArray
from poulbot_msgs.srv import StartExperiment, StopExperiment
from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.node import Node
from sensor_msgs.msg import BatteryState
from std_srvs.srv import SetBool

from poulbot.arena import Arena
from poulbot.monitor.web_control import (CONTROL_OPS, ControlToken, ParameterPanel, RequestError, RequestGate,
                                         TokenBackoff, reply)
from poulbot.monitor.web_server import MonitorServer
from poulbot.tooling.node_health import health_of
from poulbot.monitor.web_state import ArenaMonitor
from poulbot.tooling.node_runner import main_for
from poulbot.tooling.packages import PackageNotFoundError, package_share
from poulbot.tooling.qos import event_qos, sensor_qos, state_qos
from poulbot.tooling.ros_params import ParamSpec, ParameterError, ParameterNode
from poulbot_monitor.conversions import (battery_fields, behavior_view, chick_views, event_view, group_view,
                                         led_fields, parameter_info, parameter_message, parameter_python_value,
                                         robot_poses, robot_state_fields, stamp_to_s)

PARAMETERS = [
    ParamSpec("host", "127.0.0.1", "address the page is served on (loopback by default; 0.0.0.0 serves every "
              "interface: then only the token protects control)", read_only=True),
    ParamSpec("port", 8080, "HTTP and WebSocket port (0 = any free port, logged)", range=(0, 65535),
              read_only=True),
    ParamSpec("allowed_hosts", "", "names or addresses remote browsers use to reach the monitor, comma-separated "
              "(e.g. arena-pc.lab,192.168.1.20); loopback names and `host` are always served, a request naming any "
              "other Host is refused with 403 (DNS rebinding)", read_only=True),
    ParamSpec("max_connections", 64, "open connections at most; at the cap the idlest one is closed for a new one",
              range=(2, 1000), read_only=True),
    ParamSpec("handshake_timeout_s", 5.0, "a connection that sends no complete request within this is closed",
              range=(0.5, 60.0), read_only=True),
    ParamSpec("idle_timeout_s", 30.0, "a WebSocket without the token that answers no ping or takes no frame for "
              "this long is closed (pages answer pings by themselves)", range=(1.0, 600.0), read_only=True),
    ParamSpec("token_max_delay_s", 30.0, "wrong tokens from one address: the next is checked after 0.5 s, then "
              "twice as long after each further one, up to this", range=(0.5, 3600.0), read_only=True),
    ParamSpec("web_root", "", "folder of the page (empty = the package's web/ folder)", read_only=True),
    ParamSpec("robot_ids", ["poulbot1"], "namespaces of the robots shown", read_only=True),
    ParamSpec("behavior_node", "behavior", "name of the behaviour node whose parameters and services the panel "
              "uses (relative names resolve in this node's namespace)", read_only=True),
    ParamSpec("token_file", "", "file holding the control token (one line, at least 8 characters); empty = "
              "view only: every change is refused", read_only=True),
    ParamSpec("arena_size_m", 3.0, "side of the square arena", range=(0.5, 20.0), read_only=True),
    ParamSpec("trail_length", 20, "positions kept in each chick's trail (one per tracked frame)", range=(1, 500)),
    ParamSpec("event_count", 20, "latest experiment events shown", range=(1, 200), read_only=True),
    ParamSpec("max_rate_hz", 30.0, "frames pushed to the page at most this often (the camera rate below it)",
              range=(1.0, 60.0)),
    ParamSpec("idle_rate_hz", 2.0, "frames pushed this often when no tracked frame arrives (status, events)",
              range=(0.1, 10.0)),
    ParamSpec("service_timeout_s", 5.0, "a request to the behaviour node not answered within this is refused",
              range=(0.5, 60.0)),
    ParamSpec("parameter_refresh_s", 5.0, "period of the retries to read the behaviour node's parameters while "
              "it is not reachable", range=(0.5, 600.0)),
]


def default_web_root() -> Path:
    # The build installs this module as a symlink (colcon --symlink-install): its source tree holds web/, with
    # three.js under web/node_modules from the build's npm ci.
    source = Path(__file__).resolve().parents[1] / "web"
    if (source / "index.html").is_file():
        return source
    try:
        return package_share("poulbot_monitor") / "web"
    except PackageNotFoundError:
        return source


class WebMonitorNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("web_monitor", PARAMETERS, **node_kwargs)
        p = self.params.values
        web_root = self._web_root(p, self.get_logger())
        self.token = ControlToken.from_file(p["token_file"])
        self.gate = RequestGate(self.token, TokenBackoff(first_delay_s=min(0.5, p["token_max_delay_s"]),
                                                         max_delay_s=p["token_max_delay_s"]))
        self.health = health_of(self)
        self.server_refusals: collections.deque = collections.deque(maxlen=1024)
        self.status_shown: dict | None = None
        self.monitor = ArenaMonitor(Arena(size_m=p["arena_size_m"]), trail_length=p["trail_length"],
                                    event_count=p["event_count"])
        behavior = p["behavior_node"]
        self.behavior_name = behavior if behavior.startswith("/") else \
            f"{self.get_namespace().rstrip('/')}/{behavior}"
        self.panel = ParameterPanel(self.behavior_name)
        self.panel_loaded = False
        self.requests: collections.deque = collections.deque(maxlen=256)
        self.urgent_requests: collections.deque = collections.deque(maxlen=64)
        self.requests_lock = threading.Lock()
        self.requests_handled = self.requests_refused = 0
        self.estop_requests = 0
        self.pending: list[tuple[object, int, object, float, str]] = []
        self.last_push_s = -1e9
        self.recent_pushes: collections.deque[float] = collections.deque()
        self.frames_pushed = 0

        self._connect_to_behavior(p["behavior_node"])
        self._subscribe(p["robot_ids"])
        self.wake = self.create_guard_condition(self._drain_requests)
        self.create_timer(1.0 / p["idle_rate_hz"], self._on_idle)
        self.create_timer(0.25, self._expire_pending)
        self.create_timer(p["parameter_refresh_s"], self._load_panel_if_needed)
        self.add_post_set_parameters_callback(self._on_own_parameters)
        self._start_server(web_root, p)
        self.create_timer(1.0, self._show_refusals)
        self._load_panel_if_needed()

    @staticmethod
    def _web_root(p, logger) -> Path:
        """The page's folder (web_root, else the installed one): it must hold index.html; three.js missing
        only loses the 3D view."""
        web_root = Path(p["web_root"]) if p["web_root"] else default_web_root()
        if not (web_root / "index.html").is_file():
            raise ParameterError(f"web_root {web_root} has no index.html: give the folder of the monitor's page")
        if not (web_root / "node_modules" / "three" / "build" / "three.module.js").is_file():
            logger.warning(f"three.js is not installed under {web_root}/node_modules: the 3D view will not load "
                           f"(run `make build`, which runs npm ci there)")
        return web_root

    def _connect_to_behavior(self, behavior: str) -> None:
        """Clients of the behaviour node's parameter services and of the experiment services."""
        self.behavior_services = {
            "list": self.create_client(ListParameters, f"{behavior}/list_parameters"),
            "describe": self.create_client(DescribeParameters, f"{behavior}/describe_parameters"),
            "get": self.create_client(GetParameters, f"{behavior}/get_parameters"),
            "set": self.create_client(SetParameters, f"{behavior}/set_parameters"),
            "start": self.create_client(StartExperiment, "experiment/start"),
            "pause": self.create_client(SetBool, "behavior/pause"),
            "emergency_stop": self.create_client(SetBool, "behavior/emergency_stop"),
            "stop": self.create_client(StopExperiment, "experiment/stop"),
        }

    def _subscribe(self, robot_ids) -> None:
        """The arena's data, the behaviour's status and events, parameter events, and each robot's topics."""
        self.create_subscription(TrackedChickArray, "tracking/chicks", self._on_chicks, state_qos())
        self.create_subscription(GroupState, "tracking/group", self._on_group, state_qos())
        self.create_subscription(RobotDetectionArray, "vision/robots", self._on_robots, sensor_qos())
        self.create_subscription(BehaviorStatus, "behavior/status", self._on_status, state_qos())
        self.create_subscription(ExperimentEvent, "experiment/events", self._on_event, event_qos())
        self.create_subscription(ParameterEvent, "/parameter_events", self._on_parameter_event, state_qos(depth=50))
        for robot_id in robot_ids:
            self.monitor.robot(robot_id)
            # A behaviour node per robot in the robot's namespace (launch files' `robots: each`): its status.
            self.create_subscription(BehaviorStatus, f"/{robot_id}/behavior/status", self._on_status, state_qos())
            self.create_subscription(RobotState, f"{robot_id}/state",
                                     lambda m, r=robot_id: self.monitor.update_robot(r, **robot_state_fields(m)),
                                     state_qos())
            self.create_subscription(LedPattern, f"{robot_id}/leds",
                                     lambda m, r=robot_id: self.monitor.update_robot(r, **led_fields(m)), state_qos())
            self.create_subscription(BatteryState, f"{robot_id}/battery",
                                     lambda m, r=robot_id: self.monitor.update_robot(r, **battery_fields(m)),
                                     state_qos())

    def _start_server(self, web_root: Path, p: dict) -> None:
        """The page's HTTP and WebSocket server; a port that cannot be served is a ParameterError."""
        allowed = [name.strip() for name in p["allowed_hosts"].split(",") if name.strip()]
        self.server = MonitorServer(web_root, p["host"], p["port"], on_message=self._on_page_message,
                                    allowed_hosts=allowed, on_refusal=self._on_server_refusal,
                                    max_connections=p["max_connections"],
                                    handshake_timeout_s=p["handshake_timeout_s"], idle_timeout_s=p["idle_timeout_s"])
        try:
            self.server.start()
        except OSError as error:
            raise ParameterError(f"cannot serve on {p['host']}:{p['port']}: {error.strerror or error} (choose "
                                 f"another port with -p port:=N)") from None
        control = f"needs the token of {self.token.source}" if self.token.enabled else "disabled: view only"
        self.server.retain("hello", json.dumps({"type": "hello", "control_enabled": self.token.enabled,
                                                "behavior_node": self.behavior_name}))
        self.get_logger().info(f"web monitor on http://{p['host']}:{self.server.port}/ (page from {web_root}; "
                               f"control {control}; serves the names {', '.join(sorted(self.server.names))})")

    # --- arena data --------------------------------------------------------------------------------------------
    def _on_chicks(self, message: TrackedChickArray) -> None:
        self.monitor.update_chicks(message.frame_number, stamp_to_s(message.header.stamp), chick_views(message))
        # At most max_rate_hz frames in any second, but a burst of frames (a loaded machine delivers them in
        # pairs) is passed on, not thinned.
        now = time.monotonic()
        while self.recent_pushes and now - self.recent_pushes[0] > 1.0:
            self.recent_pushes.popleft()
        if len(self.recent_pushes) < self.params.values["max_rate_hz"]:
            self.recent_pushes.append(now)
            self._push()

    def _on_group(self, message: GroupState) -> None:
        self.monitor.update_group(group_view(message))

    def _on_robots(self, message: RobotDetectionArray) -> None:
        for robot_id, pose in robot_poses(message):
            self.monitor.update_robot_pose(robot_id, pose)

    def _on_status(self, message: BehaviorStatus) -> None:
        self.monitor.update_behavior(behavior_view(message))
        if message.robot_id in self.monitor.robots and message.active_primitive:
            self.monitor.update_robot(message.robot_id, behavior=message.active_primitive)

    def _on_event(self, message: ExperimentEvent) -> None:
        self.monitor.add_event(event_view(message))

    def _on_idle(self) -> None:
        if time.monotonic() - self.last_push_s >= 1.0 / self.params.values["idle_rate_hz"]:
            self._push()

    def _push(self) -> None:
        self.last_push_s = time.monotonic()
        self.server.publish_frame(self.monitor.encode_frame())
        self.frames_pushed += 1

    def _on_own_parameters(self, parameters) -> None:
        for parameter in parameters:
            if parameter.name == "trail_length":
                self.monitor.trail_length = int(parameter.value)
                self.monitor.trails.clear()

    # --- the behaviour node's parameters -----------------------------------------------------------------------
    def _load_panel_if_needed(self) -> None:
        if self.panel_loaded or not self.behavior_services["list"].service_is_ready():
            return
        future = self.behavior_services["list"].call_async(ListParameters.Request())
        future.add_done_callback(self._on_listed)

    def _on_listed(self, future) -> None:
        result = future.result()
        if result is None:
            return
        names = list(result.result.names)
        describe = self.behavior_services["describe"].call_async(DescribeParameters.Request(names=names))
        values = self.behavior_services["get"].call_async(GetParameters.Request(names=names))

        def on_both(_):
            if describe.done() and values.done() and describe.result() and values.result():
                infos = [parameter_info(d, v) for d, v in zip(describe.result().descriptors, values.result().values)]
                self.panel = ParameterPanel.of(self.behavior_name, [i for i in infos if i.name != "use_sim_time"])
                self.panel_loaded = True
                self.server.retain("parameters", self.panel.encode())
                self.get_logger().info(f"parameter panel: {len(self.panel.parameters)} parameters of "
                                       f"{self.behavior_name}")

        describe.add_done_callback(on_both)
        values.add_done_callback(on_both)

    def _on_parameter_event(self, event: ParameterEvent) -> None:
        if event.node != self.behavior_name or not self.panel_loaded:
            return
        if event.new_parameters or event.deleted_parameters:
            self.panel_loaded = False  # its table changed (a new experiment): read it again
            self._load_panel_if_needed()
            return
        for parameter in event.changed_parameters:
            self.panel.set_value(parameter.name, parameter_python_value(parameter.value))
        if event.changed_parameters:
            self.server.retain("parameters", self.panel.encode())

    # --- requests from the page (server thread -> executor) ----------------------------------------------------
    def _on_page_message(self, client_id: int, address: str, text) -> None:
        # An emergency stop jumps the queue, and a flood of other requests can never crowd it out.
        urgent = isinstance(text, str) and "emergency_stop" in text
        with self.requests_lock:
            queue = self.urgent_requests if urgent else self.requests
            full = len(queue) == queue.maxlen
            if full:
                self.server_refusals.append(("request queue full", f"client {client_id}: a request dropped"))
            else:
                queue.append((client_id, address, text))
        if full:
            self.server.send_to(client_id, reply(None, False, f"request dropped: {queue.maxlen} requests are "
                                                 f"waiting already; send fewer at a time"))
        self.wake.trigger()

    def _on_server_refusal(self, kind: str, detail: str) -> None:
        with self.requests_lock:
            self.server_refusals.append((kind, detail))
        self.wake.trigger()

    def _drain_requests(self) -> None:
        while True:
            with self.requests_lock:
                refused = list(self.server_refusals)
                self.server_refusals.clear()
                item = (self.urgent_requests.popleft() if self.urgent_requests else
                        self.requests.popleft() if self.requests else None)
            if item is None and not refused:
                return
            for kind, detail in refused:
                self.health.refuse(f"web: {kind}", detail)
            if item is not None:
                self._answer_request(*item)

    def _answer_request(self, client_id: int, address: str, text) -> None:
        try:
            request = self.gate.admit(text, address, time.monotonic())  # counts its own refusals
        except RequestError as error:
            self._refused(client_id, address, error.request_id, error)
            return
        if request.op in CONTROL_OPS:
            self.server.authenticated(client_id)  # the gate checked the token
        try:
            self._handle(client_id, request)
            self.requests_handled += 1  # answered, or relayed to the behaviour node
        except RequestError as error:  # found after the gate: a value out of range, the node not running
            self.gate.refuse(error)
            self._refused(client_id, address, request.request_id, error)
        except Exception as error:  # noqa: BLE001 - one request fails, the monitor goes on
            self.requests_refused += 1
            self.gate.refuse(RequestError("", f"internal error: {type(error).__name__}"))
            self.health.callback_failed("web request", error)
            self.server.send_to(client_id, reply(request.request_id, False, f"{request.op} failed in the monitor: "
                                                 f"{type(error).__name__}: {error} (counted in /diagnostics)"))

    def _refused(self, client_id: int, address: str, request_id, error: RequestError) -> None:
        self.requests_refused += 1
        self.health.refuse(f"web request: {error.kind}", f"page client {client_id} ({address}): {error}")
        self.server.send_to(client_id, reply(request_id, False, str(error)))

    def _show_refusals(self) -> None:
        """The refusal counts on the page (retained, so that a new page sees them), when they changed."""
        status = {"type": "monitor_status", "requests": dict(self.gate.refusals.counts),
                  "connections": dict(self.server.refusals.counts)}
        if status != self.status_shown:
            self.status_shown = status
            total = sum(status["requests"].values()) + sum(status["connections"].values())
            self.server.retain("monitor_status", json.dumps({**status, "refused_total": total}))

    def _handle(self, client_id: int, request) -> None:
        if request.op == "emergency_stop":  # no token: anyone who sees the page may stop the robot
            self.estop_requests += 1
            self._call("emergency_stop", SetBool.Request(data=True), client_id, request.request_id,
                       "emergency stop")
            return
        if request.op == "release_emergency_stop":
            self._call("emergency_stop", SetBool.Request(data=False), client_id, request.request_id,
                       "release of the emergency stop")
            return
        if request.op == "get_parameters":
            self.server.send_to(client_id, self.panel.encode())
            return
        if request.op == "set_parameter":
            if not self.panel_loaded:
                raise RequestError(f"the parameters of {self.behavior_name} are not known yet (is the behaviour "
                                   f"node running?)", "behaviour node unavailable")
            value = self.panel.check(request.name, request.value)
            kind = self.panel.parameters[request.name].type
            service_request = SetParameters.Request(parameters=[parameter_message(request.name, kind, value)])
            self._call("set", service_request, client_id, request.request_id,
                       f"{request.name} = {value}", parameter=(request.name, value))
            return
        if request.op == "start":
            self._call("start", StartExperiment.Request(operator_note=request.text), client_id, request.request_id,
                       "start")
        elif request.op in ("pause", "resume"):
            self._call("pause", SetBool.Request(data=request.op == "pause"), client_id, request.request_id,
                       request.op)
        elif request.op == "stop":
            self._call("stop", StopExperiment.Request(reason=request.text or "stopped from the web monitor"),
                       client_id, request.request_id, "stop")

    def _call(self, which: str, service_request, client_id: int, request_id, what: str, parameter=None) -> None:
        client = self.behavior_services[which]
        if not client.service_is_ready():
            raise RequestError(f"{what}: the behaviour node does not answer on "
                               f"{self.resolve_service_name(client.srv_name)} (is it running?)",
                               "behaviour node unavailable")
        self.get_logger().info(f"page client {client_id}: {what}")
        future = client.call_async(service_request)
        self.pending.append((future, client_id, request_id, time.monotonic() + self.params.values[
            "service_timeout_s"], what))
        future.add_done_callback(lambda f: self._on_answer(f, client_id, request_id, what, parameter))

    def _on_answer(self, future, client_id: int, request_id, what: str, parameter) -> None:
        self.pending = [entry for entry in self.pending if entry[0] is not future]
        if future.cancelled():
            return
        response = future.result()
        if parameter is not None:
            result = response.results[0]
            ok = bool(result.successful)
            message = (f"{self.behavior_name} took {what}" if ok else
                       f"{self.behavior_name} refused {what}: {result.reason or 'no reason given'}")
            if ok:
                self.panel.set_value(*parameter)
                self.server.retain("parameters", self.panel.encode())
        else:
            ok, message = bool(response.success), response.message
        extra = {}
        if which_is_estop(what):
            self.get_logger().info(f"page client {client_id}: {message}")
            extra["answered_at_s"] = time.time()  # wall clock, so that the page can tell where time went
        if not ok:
            self.requests_refused += 1
            self.gate.refuse(RequestError(message, "refused by the behaviour node"))
            self.health.refuse("web request: refused by the behaviour node", f"page client {client_id}: {message}")
        self.server.send_to(client_id, reply(request_id, ok, message, **extra))

    def _expire_pending(self) -> None:
        now = time.monotonic()
        for future, client_id, request_id, deadline, what in list(self.pending):
            if now > deadline:
                self.pending.remove((future, client_id, request_id, deadline, what))
                future.cancel()
                self.requests_refused += 1
                self.gate.refuse(RequestError(what, "behaviour node timeout"))
                self.health.refuse("web request: behaviour node timeout", f"{what}: no answer in time")
                self.server.send_to(client_id, reply(request_id, False, f"{what}: {self.behavior_name} did not "
                                                     f"answer within {self.params.values['service_timeout_s']:g} s"))

    def close(self) -> None:
        self.server.close()
        stats = self.server.client_stats(include_closed=True)
        print(f"web_monitor: {self.frames_pushed} frames pushed, {self.requests_handled} requests handled, "
              f"{self.requests_refused} refused ({self.gate.refusals.summary()}; connections: "
              f"{self.server.refusals.summary()})" + "".join(f"; client {s.client_id}: {s.frames_sent} sent, "
                                                           f"{s.frames_skipped} skipped" for s in stats), flush=True)


def which_is_estop(what: str) -> bool:
    return "emergency stop" in what


main = main_for(WebMonitorNode)
