"""web_monitor: the arena live in a web page (top view and 3D), served on loopback by default.

Subscribes `tracking/chicks` (one frame pushed per tracked frame, so at the camera rate), `tracking/group`,
`vision/robots`, `<robot>/state`, `<robot>/leds`, `<robot>/battery`, `behavior/status`, `experiment/events` and
`/parameter_events`. The page's parameter panel and its start / pause / resume / stop buttons go to the behaviour
node through its parameter services and its `experiment/start`, `behavior/pause`, `experiment/stop` services;
each of them needs the token read from `token_file`. The page's emergency stop button engages the behaviour
node's `behavior/emergency_stop` without the token (any viewer may stop the robot); releasing it needs the token.
Several robots on one page: `behavior_node: /{robot}/behavior` gives one panel per robot of `robot_ids` (a
launch file's `robots: all`), each request naming its robot; the emergency stop stops every robot.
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
              "uses (relative names resolve in this node's namespace); with {robot} in it (e.g. /{robot}/behavior) "
              "one panel per robot of robot_ids, each robot's node with its services in its namespace",
              read_only=True),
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
        self.links = self._behavior_links(p["behavior_node"], p["robot_ids"])
        self.requests: collections.deque = collections.deque(maxlen=256)
        self.urgent_requests: collections.deque = collections.deque(maxlen=64)
        self.requests_lock = threading.Lock()
        self.requests_handled = self.requests_refused = 0
        self.estop_requests = 0
        self.pending: list[tuple[object, int, object, float, str]] = []
        self.last_push_s = -1e9
        self.recent_pushes: collections.deque[float] = collections.deque()
        self.frames_pushed = 0

        self._subscribe(p["robot_ids"])
        self.wake = self.create_guard_condition(self._drain_requests)
        self.create_timer(1.0 / p["idle_rate_hz"], self._on_idle)
        self.create_timer(0.25, self._expire_pending)
        self.create_timer(p["parameter_refresh_s"], self._load_panel_if_needed)
        self.add_post_set_parameters_callback(self._on_own_parameters)
        self._start_server(web_root, p)
        self.create_timer(1.0, self._show_refusals)
        self._load_panel_if_needed()

    @property
    def behavior_name(self) -> str:
        """The behaviour node's name (the first one's, with one panel per robot)."""
        return next(iter(self.links.values())).name

    def _behavior_links(self, behavior: str, robot_ids) -> dict[str, BehaviorLink]:
        """The behaviour node(s) the panels follow, keyed by robot ("" for the single node of `behavior_node`
        without {robot}, whose services resolve in this node's namespace, as they always did)."""
        if "{robot}" not in behavior:
            name = behavior if behavior.startswith("/") else f"{self.get_namespace().rstrip('/')}/{behavior}"
            return {"": BehaviorLink(self, "", name, name, ("experiment/start", "behavior/pause",
                                                            "behavior/emergency_stop", "experiment/stop"))}
        if not robot_ids:
            raise ParameterError(f"behavior_node {behavior!r} names one node per robot, but robot_ids is empty: "
                                 f"give the robots' namespaces (-p robot_ids:=[poulbot1,poulbot2])")
        links = {}
        for robot_id in robot_ids:
            name = behavior.replace("{robot}", robot_id)
            name = name if name.startswith("/") else f"{self.get_namespace().rstrip('/')}/{name}"
            space = name.rsplit("/", 1)[0]  # the node's services live in its namespace (/poulbot2/experiment/...)
            links[robot_id] = BehaviorLink(self, robot_id, name, name, tuple(
                f"{space}/{service}" for service in ("experiment/start", "behavior/pause", "behavior/emergency_stop",
                                                     "experiment/stop")))
        return links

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
                                                "behavior_node": self.behavior_name,
                                                "behavior_nodes": {robot: link.name
                                                                   for robot, link in self.links.items()}}))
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
        for link in self.links.values():
            link.load_if_needed()

    def _on_parameter_event(self, event: ParameterEvent) -> None:
        for link in self.links.values():
            if event.node == link.name:
                link.on_parameter_event(event)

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

    def _link_of(self, request) -> BehaviorLink:
        """The behaviour node a request names (its `robot`); with one node the robot may be left out."""
        if request.robot in self.links:
            return self.links[request.robot]
        if not request.robot and len(self.links) == 1:
            return next(iter(self.links.values()))
        known = ", ".join(robot for robot in self.links if robot)
        raise RequestError(f"{request.op}: " + (f"no robot {request.robot!r} on this monitor" if request.robot else
                                                "name the robot") + f" (robots: {known})", "unknown robot")

    def _handle(self, client_id: int, request) -> None:
        if request.op in ("emergency_stop", "release_emergency_stop"):
            self._emergency_stop(client_id, request, engage=request.op == "emergency_stop")
            return
        link = self._link_of(request)
        if request.op == "get_parameters":
            self.server.send_to(client_id, link.panel.encode())
            return
        answer = self._answer_to(client_id, request.request_id)
        if request.op == "set_parameter":
            if not link.loaded:
                raise RequestError(f"the parameters of {link.name} are not known yet (is the behaviour node "
                                   f"running?)", "behaviour node unavailable")
            value = link.panel.check(request.name, request.value)
            kind = link.panel.parameters[request.name].type
            service_request = SetParameters.Request(parameters=[parameter_message(request.name, kind, value)])
            self._call(link, "set", service_request, client_id, f"{request.name} = {value}", answer,
                       parameter=(request.name, value))
        elif request.op == "start":
            self._call(link, "start", StartExperiment.Request(operator_note=request.text), client_id, "start", answer)
        elif request.op in ("pause", "resume"):
            self._call(link, "pause", SetBool.Request(data=request.op == "pause"), client_id, request.op, answer)
        elif request.op == "stop":
            self._call(link, "stop", StopExperiment.Request(reason=request.text or "stopped from the web monitor"),
                       client_id, "stop", answer)

    def _answer_to(self, client_id: int, request_id, **extra):
        """The reply to one request, sent once its behaviour node answered (or did not in time)."""
        def answer(ok: bool, message: str) -> None:
            self.server.send_to(client_id, reply(request_id, ok, message, **extra))
        return answer

    def _emergency_stop(self, client_id: int, request, engage: bool) -> None:
        """Engaging (no token: anyone who sees the page may stop the robots) or releasing the emergency stop of
        the named robot, or of every robot when none is named; one reply once every node answered."""
        if engage:
            self.estop_requests += 1
        links = [self._link_of(request)] if request.robot or len(self.links) == 1 else list(self.links.values())
        what = "emergency stop" if engage else "release of the emergency stop"
        answers: dict[str, tuple[bool, str]] = {}

        def answered(link, ok: bool, message: str) -> None:
            answers[link.robot] = (ok, message if len(links) == 1 else f"{link.robot}: {message}")
            if len(answers) == len(links):
                self.get_logger().info(f"page client {client_id}: {what}: "
                                       f"{'; '.join(m for _, m in answers.values())}")
                # answered_at_s: wall clock, so that the page can tell where time went
                self.server.send_to(client_id, reply(request.request_id, all(ok for ok, _ in answers.values()),
                                                     "; ".join(m for _, m in answers.values()),
                                                     answered_at_s=time.time()))
        for link in links:
            try:
                self._call(link, "emergency_stop", SetBool.Request(data=engage), client_id, what,
                           lambda ok, message, link=link: answered(link, ok, message))
            except RequestError as error:  # one robot's node down: the others are stopped all the same
                if len(links) == 1:
                    raise
                self.gate.refuse(error)
                answered(link, False, str(error))

    def _call(self, link: BehaviorLink, which: str, service_request, client_id: int, what: str, answer,
              parameter=None) -> None:
        client = link.services[which]
        if not client.service_is_ready():
            raise RequestError(f"{what}: the behaviour node does not answer on "
                               f"{self.resolve_service_name(client.srv_name)} (is it running?)",
                               "behaviour node unavailable")
        self.get_logger().info(f"page client {client_id}: {what}" + (f" ({link.robot})" if link.robot else ""))
        future = client.call_async(service_request)
        self.pending.append((future, client_id, time.monotonic() + self.params.values["service_timeout_s"], what,
                             link, answer))
        future.add_done_callback(lambda f: self._on_answer(f, client_id, link, what, parameter, answer))

    def _on_answer(self, future, client_id: int, link: BehaviorLink, what: str, parameter, answer) -> None:
        self.pending = [entry for entry in self.pending if entry[0] is not future]
        if future.cancelled():
            return
        response = future.result()
        if parameter is not None:
            result = response.results[0]
            ok = bool(result.successful)
            message = (f"{link.name} took {what}" if ok else
                       f"{link.name} refused {what}: {result.reason or 'no reason given'}")
            if ok:
                link.panel.set_value(*parameter)
                link.show_panel()
        else:
            ok, message = bool(response.success), response.message
        if not ok:
            self.requests_refused += 1
            self.gate.refuse(RequestError(message, "refused by the behaviour node"))
            self.health.refuse("web request: refused by the behaviour node", f"page client {client_id}: {message}")
        answer(ok, message)

    def _expire_pending(self) -> None:
        now = time.monotonic()
        for entry in list(self.pending):
            future, _client_id, deadline, what, link, answer = entry
            if now > deadline:
                self.pending.remove(entry)
                future.cancel()
                self.requests_refused += 1
                self.gate.refuse(RequestError(what, "behaviour node timeout"))
                self.health.refuse("web request: behaviour node timeout", f"{what}: no answer in time")
                answer(False, f"{what}: {link.name} did not answer within "
                              f"{self.params.values['service_timeout_s']:g} s")

    def close(self) -> None:
        self.server.close()
        stats = self.server.client_stats(include_closed=True)
        print(f"web_monitor: {self.frames_pushed} frames pushed, {self.requests_handled} requests handled, "
              f"{self.requests_refused} refused ({self.gate.refusals.summary()}; connections: "
              f"{self.server.refusals.summary()})" + "".join(f"; client {s.client_id}: {s.frames_sent} sent, "
                                                           f"{s.frames_skipped} skipped" for s in stats), flush=True)


class BehaviorLink:
    """One behaviour node the page steers: its service clients, its parameter panel (read when the node
    answers, kept current from /parameter_events) and the robot it is keyed by ("" with a single node)."""

    def __init__(self, node: WebMonitorNode, robot: str, name: str, parameters_of: str,
                 experiment_services: tuple[str, str, str, str]):
        self.node, self.robot, self.name = node, robot, name
        start, pause, estop, stop = experiment_services
        self.services = {
            "list": node.create_client(ListParameters, f"{parameters_of}/list_parameters"),
            "describe": node.create_client(DescribeParameters, f"{parameters_of}/describe_parameters"),
            "get": node.create_client(GetParameters, f"{parameters_of}/get_parameters"),
            "set": node.create_client(SetParameters, f"{parameters_of}/set_parameters"),
            "start": node.create_client(StartExperiment, start),
            "pause": node.create_client(SetBool, pause),
            "emergency_stop": node.create_client(SetBool, estop),
            "stop": node.create_client(StopExperiment, stop),
        }
        self.panel = ParameterPanel(name, robot=robot)
        self.loaded = False
        # The single node's panel keeps its old key, so that a page without a robot selector works as before.
        self.retain_key = f"parameters:{robot}" if robot else "parameters"

    def show_panel(self) -> None:
        self.node.server.retain(self.retain_key, self.panel.encode())

    def load_if_needed(self) -> None:
        if self.loaded or not self.services["list"].service_is_ready():
            return
        self.services["list"].call_async(ListParameters.Request()).add_done_callback(self._on_listed)

    def _on_listed(self, future) -> None:
        result = future.result()
        if result is None:
            return
        names = list(result.result.names)
        describe = self.services["describe"].call_async(DescribeParameters.Request(names=names))
        values = self.services["get"].call_async(GetParameters.Request(names=names))

        def on_both(_):
            if describe.done() and values.done() and describe.result() and values.result() and not self.loaded:
                infos = [parameter_info(d, v) for d, v in zip(describe.result().descriptors, values.result().values)]
                self.panel = ParameterPanel.of(self.name, [i for i in infos if i.name != "use_sim_time"], self.robot)
                self.loaded = True
                self.show_panel()
                self.node.get_logger().info(f"parameter panel: {len(self.panel.parameters)} parameters of "
                                            f"{self.name}")

        describe.add_done_callback(on_both)
        values.add_done_callback(on_both)

    def on_parameter_event(self, event: ParameterEvent) -> None:
        if not self.loaded:
            return
        if event.new_parameters or event.deleted_parameters:
            self.loaded = False  # its table changed (a new experiment): read it again
            self.load_if_needed()
            return
        for parameter in event.changed_parameters:
            self.panel.set_value(parameter.name, parameter_python_value(parameter.value))
        if event.changed_parameters:
            self.show_panel()


main = main_for(WebMonitorNode)
