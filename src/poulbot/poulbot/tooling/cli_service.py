"""`poulbot service list|type|find|call`: the ros2 CLI's service verbs, with its names, options and output, so
that the graph's services (behavior/emergency_stop, behavior/pause, behavior/set_behavior, tracking/correct,
experiment/start ...) can be called from a terminal:

    poulbot service call /behavior/emergency_stop std_srvs/srv/SetBool "{data: true}"

Also the emergency stop of `poulbot launch`'s terminal key (EmergencyStopper): one DDS participant that keeps
a client for every `*/behavior/emergency_stop` service of the graph, so that a key press reaches them all at
once, without waiting for discovery."""
from __future__ import annotations

import argparse
import difflib
import functools
import math
import re
import threading
import time
from typing import TYPE_CHECKING

from poulbot.tooling.cli_ros import AS_THE_DAEMON_SEES_IT, add_listing_options, add_verb, add_verb_group, print_names
from poulbot.tooling.message_yaml import MessageYamlError
from poulbot.tooling.ros_graph import GraphError, absolute_name, add_spin_time_argument, graph_session, services
from poulbot.tooling.stamps import stamp_from_ns

if TYPE_CHECKING:
    from rclpy.client import Client
    from rclpy.guard_condition import GuardCondition

DEFAULT_TIMEOUT_S = 10.0
EMERGENCY_STOP_SUFFIX = "/behavior/emergency_stop"
EMERGENCY_STOP_TYPE = "std_srvs/srv/SetBool"


# ------------------------------------------------------------------------------------------------ names, types

def service_name(name: str) -> str:
    """The absolute service name, or GraphError saying what is wrong with it."""
    from rclpy.exceptions import InvalidServiceNameException, InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name

    full = absolute_name(name)
    try:
        validate_full_topic_name(full, is_service=True)
    except (InvalidServiceNameException, InvalidTopicNameException) as error:
        raise GraphError(" ".join(str(error).split("\n")[0].split()).rstrip(":") + f": '{full}'") from None
    return full


@functools.lru_cache(maxsize=1)
def _interface_index() -> dict[str, list[str]]:
    # Read once per command: the ament index does not change while it runs.
    from poulbot.tooling.cli_interface import interface_index

    return interface_index()


def installed_service_types() -> list[str]:
    return [f"{package}/{entry}" for package, entries in _interface_index().items() for entry in entries
            if entry.startswith("srv/")]


def close_type_names(type_name: str, known: list[str]) -> list[str]:
    """The installed service types that `type_name` most likely meant: the same or a close name (any case),
    in the package given first, then in the others."""
    parts = type_name.strip("/").split("/")
    package, wanted = parts[0], parts[-1].lower()
    scored = []
    for candidate in known:
        score = difflib.SequenceMatcher(None, wanted, candidate.split("/")[-1].lower()).ratio()
        if score >= 0.75:
            scored.append((candidate.split("/")[0] != package, -score, candidate))
    return [candidate for *_, candidate in sorted(scored)[:3]]


def service_class(type_name: str):
    """The generated class of a service type ('std_srvs/srv/SetBool' or 'std_srvs/SetBool'); MessageYamlError
    with a "did you mean" if there is none."""
    from poulbot.tooling.message_yaml import get_interface, split_type_name

    package, kind, name = split_type_name(type_name)
    # Only names that can be Python modules and classes get imported (a '.' or '..' would import elsewhere).
    if not (re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", package) and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name)):
        raise MessageYamlError(f"'{type_name}' is not a service type name: write it as package/srv/Name (e.g. "
                               f"{EMERGENCY_STOP_TYPE})")
    if kind in ("msg", "action"):
        raise MessageYamlError(f"'{type_name}' is a {kind} type name, not a service type (package/srv/Name; see "
                               f"`poulbot interface list -s`)")
    try:
        return get_interface(type_name, kinds=("srv",))
    except MessageYamlError as error:
        message = str(error)
        index = _interface_index()
        if package in index and not any(entry.startswith("srv/") for entry in index[package]):
            message = f"unknown type '{type_name}': package '{package}' defines no services"
        close = close_type_names(type_name, installed_service_types())
        hint = f"; did you mean {' or '.join(close)}?" if close else "; see `poulbot interface list -s`"
        raise MessageYamlError(f"{message}{hint}") from None


def request_from_yaml(srv_class, text: str, now=None):
    """The service's Request with the fields given in YAML (message_yaml's rules, as `topic pub`)."""
    import yaml

    from poulbot.tooling.message_yaml import field_names, message_from_yaml

    try:
        values = yaml.safe_load(text) if text.strip() else None
    except yaml.YAMLError as error:  # one line, where the problem is
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(error, "problem", None) or type(error).__name__
        raise MessageYamlError(f"the values are not valid YAML ({problem}{where}): {text!r}; give a mapping of "
                               f"the request's fields, e.g. '{{data: true}}'") from None
    if not field_names(srv_class.Request):  # e.g. std_srvs/Trigger: nothing to give
        if values not in (None, {}):
            raise MessageYamlError(f"{service_type_name(srv_class)}'s request has no fields: give no values "
                                   f"(or {{}}), got {text!r}")
        return srv_class.Request()
    return message_from_yaml(srv_class.Request, text, now=now)


def service_type_name(srv_class) -> str:
    module = srv_class.__module__.split(".")  # e.g. std_srvs.srv._set_bool
    return f"{module[0]}/{module[1]}/{srv_class.__name__}"


def _services(graph, include_hidden: bool = True) -> dict[str, list[str]]:
    return services(graph.node, include_hidden)


def _unknown_service(graph, name: str, waited_s: float) -> GraphError:
    # Names with a server only: our own client puts the name asked for in the graph too.
    known = [k for k in _services(graph, include_hidden=False) if k != name and graph.node.count_services(k) > 0]
    close = difflib.get_close_matches(name, known, n=3, cutoff=0.6)
    same_end = [k for k in known if k.split("/")[-1] == name.split("/")[-1] and k not in close]
    hint = close + same_end[:3]
    return GraphError(f"no service '{name}' within {waited_s:g} s" +
                      (f" (did you mean {' or '.join(hint)}?)" if hint else "") +
                      "; see `poulbot service list` (or wait longer with --timeout)")


# ------------------------------------------------------------------------------------------------------ verbs

def cmd_list(args: argparse.Namespace) -> int:
    from poulbot.tooling.daemon import graph_answer

    listing = graph_answer(args, "service_listing", include_hidden=args.include_hidden_services)
    if args.count_services:
        print(len(listing))
        return 0
    for name, types in listing:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def cmd_type(args: argparse.Namespace) -> int:
    name = service_name(args.service_name)
    with graph_session(args.spin_time) as graph:
        types = graph.wait_for(lambda: _services(graph).get(name))
        if not types:
            raise _unknown_service(graph, name, args.spin_time)
    for type_name in types:
        print(type_name)
    return 0


def cmd_find(args: argparse.Namespace) -> int:
    from poulbot.tooling.daemon import graph_answer

    wanted = service_type_name(service_class(args.service_type))
    services = graph_answer(args, "service_listing", include_hidden=args.include_hidden_services)
    return print_names([name for name, types in services if wanted in types], args.count_services)


def _system_time():
    return stamp_from_ns(time.time_ns())


def cmd_call(args: argparse.Namespace) -> int:
    name = service_name(args.service_name)
    srv = service_class(args.service_type)
    wanted = service_type_name(srv)
    if not 0 < args.timeout < math.inf:
        raise GraphError(f"--timeout must be a positive number of seconds, got {args.timeout:g}")
    # A bad field fails before anything starts. 'now' and 'auto' stamps: the CLI node's clock is the system's.
    request = request_from_yaml(srv, args.values, now=_system_time)
    with graph_session(args.timeout) as graph:
        client = graph.node.create_client(srv, name)
        if not client.service_is_ready():
            print("waiting for service to become available...", flush=True)
        # A server of another type never becomes ready for this client: stop waiting when one shows up (a
        # server under the name, and another type there than ours).
        other = lambda: [t for t in _services(graph).get(name, [])  # noqa: E731
                         if t != wanted and graph.node.count_services(name) > 0]
        graph.wait_for(lambda: client.service_is_ready() or other(), timeout_s=args.timeout)
        if other() and not client.service_is_ready():
            raise GraphError(f"service '{name}' is a {', '.join(other())}, not a {wanted}: give its type (see "
                             f"`poulbot service type {name}`)")
        if not client.service_is_ready():
            raise _unknown_service(graph, name, args.timeout)
        print(f"requester: making request: {request!r}\n", flush=True)
        future = client.call_async(request)
        graph.executor.spin_until_future_complete(future, timeout_sec=args.timeout)
        if not future.done():
            client.remove_pending_request(future)
            raise GraphError(f"service '{name}' did not answer within --timeout {args.timeout:g} s")
        if future.exception() is not None:
            raise GraphError(f"the call of '{name}' failed: {future.exception()}")
        response = future.result()
    print(f"response:\n{response!r}\n", flush=True)
    # Like `param set`'s refusal: a service that says it did not do it (success: false) gives status 1.
    refused = isinstance(getattr(response, "success", None), bool) and not response.success
    return 1 if refused else 0


# --------------------------------------------------------------------------------------------------- parsers

def add_verbs(verbs, run) -> None:
    """`run(handler, name)` wraps a handler with the CLI's error and Ctrl-C handling (cli_ros.guarded)."""
    group = add_verb_group(verbs, "service", "list and call services (like `ros2 service`)",
                           "List, inspect and call the graph's services. Every command first waits for DDS "
                           "discovery; list and find ask the graph daemon.")
    listing = add_verb(group, run, "service list", cmd_list, "the services in the graph",
                       description=f"Print the services of the graph, {AS_THE_DAEMON_SEES_IT}.")
    listing.add_argument("-t", "--show-types", action="store_true", help="also show each service's type")
    add_listing_options(listing, "services")

    type_ = add_verb(group, run, "service type", cmd_type, "a service's type")
    type_.add_argument("service_name", metavar="NAME", help="e.g. /behavior/emergency_stop")
    add_spin_time_argument(type_)

    find = add_verb(group, run, "service find", cmd_find, "the services of a given type")
    find.add_argument("service_type", metavar="TYPE", help="e.g. std_srvs/srv/SetBool")
    add_listing_options(find, "services")

    call = add_verb(group, run, "service call", cmd_call, "call a service once and print its response",
                    description="Send one request to NAME and print the request and the response, as `ros2 service "
                                "call` does. Status 0 when it answered, 1 when it did not (or answered success: "
                                "false), 2 for bad arguments. Examples:\n"
                                "  poulbot service call /behavior/emergency_stop std_srvs/srv/SetBool '{data: true}'\n"
                                "  poulbot service call /behavior/pause std_srvs/srv/SetBool '{data: false}'\n"
                                "  poulbot service call /behavior/set_behavior poulbot_msgs/srv/SetBehavior "
                                "'{robot_id: poulbot1, behavior: wait}'\n"
                                "  poulbot service call /tracking/correct poulbot_msgs/srv/CorrectTrack "
                                "'{action: 2, track_id: 3}'")
    call.add_argument("service_name", metavar="NAME", help="e.g. /behavior/emergency_stop")
    call.add_argument("service_type", metavar="TYPE", help="e.g. std_srvs/srv/SetBool (see `poulbot service "
                                                            "type NAME`)")
    call.add_argument("values", nargs="?", default="", metavar="VALUES",
                      help="the request's fields in YAML, e.g. '{data: true}' (fields left out keep their "
                           "defaults; see `poulbot interface show TYPE`)")
    call.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, metavar="S",
                      help=f"wait at most S seconds for the service to be discovered, then as long for its "
                           f"answer (default {DEFAULT_TIMEOUT_S:g})")


# ----------------------------------------------------------------------------------------- the launch's key

class EmergencyStopper:
    """A DDS participant of its own, in a thread, that keeps a ready client for every `*/behavior/emergency_stop`
    (std_srvs/SetBool) service of the graph; press() calls them all with data=true and reports, through
    `say(text)`, which answered and what, and which did not within `answer_timeout_s`. It never releases."""

    def __init__(self, say, answer_timeout_s: float = 5.0, discover_period_s: float = 0.5):
        self.say = say
        self.answer_timeout_s = answer_timeout_s
        self.discover_period_s = discover_period_s
        self.clients: dict[str, Client] = {}
        self.presses = 0
        self._round: dict | None = None
        self._pending_press = False
        self._guard: GuardCondition | None = None
        self._stopping = threading.Event()
        self._ready = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="emergency-stop", daemon=True)

    def start(self) -> "EmergencyStopper":
        self._thread.start()
        return self

    def press(self) -> None:
        """Engage every behaviour node's emergency stop (from any thread: wakes the participant's executor)."""
        with self._lock:
            self.presses += 1
            if self._guard is None:  # the participant is still starting: it handles the press once up
                self._pending_press = True
                self.say("emergency stop: joining the ROS graph first...")
                return
            self._guard.trigger()

    def close(self, timeout_s: float = 3.0) -> None:
        self._stopping.set()
        with self._lock:
            if self._guard is not None:
                self._guard.trigger()
        self._thread.join(timeout=timeout_s)

    # -- the participant's thread --------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            from poulbot.tooling.ros_graph import Graph

            graph = Graph(spin_time_s=0.0)
        except Exception as error:  # noqa: BLE001 - a thread's failure must be said, not lost
            self.say(f"emergency stop key unavailable: cannot join the ROS graph ({type(error).__name__}: {error}); "
                     f"use `poulbot service call .../behavior/emergency_stop {EMERGENCY_STOP_TYPE} '{{data: true}}'`")
            return
        try:
            from std_srvs.srv import SetBool

            self._SetBool = SetBool
            self._graph = graph
            graph.node.create_timer(self.discover_period_s, self._discover)
            # While a press waits for late services or answers, look again often.
            graph.node.create_timer(0.05, self._follow_round)
            with self._lock:
                self._guard = graph.node.create_guard_condition(self._on_guard)
                if self._pending_press:
                    self._guard.trigger()
            self._ready.set()
            while not self._stopping.is_set():
                try:
                    graph.spin_once(0.2)
                except Exception as error:  # noqa: BLE001 - the launch goes on without the key, and says so
                    self.say(f"emergency stop key: {type(error).__name__}: {error}")
                    time.sleep(0.2)
        finally:
            with self._lock:
                self._guard = None
            graph.close()

    def _discover(self) -> None:
        for name, types in self._graph.node.get_service_names_and_types():
            if name.endswith(EMERGENCY_STOP_SUFFIX) and EMERGENCY_STOP_TYPE in types and name not in self.clients:
                self.clients[name] = self._graph.node.create_client(self._SetBool, name)

    def _on_guard(self) -> None:
        if self._stopping.is_set():
            return
        with self._lock:
            self._pending_press = False
        self._discover()
        self._round = {"started": time.monotonic(), "called": {}, "answered": set()}
        self.say("emergency stop: engaging it on every behaviour node of the graph "
                 f"({len(self.clients)} found so far). Releasing is not offered here: it needs the token (the "
                 f"web page, the NMEA port), or `poulbot service call NAME {EMERGENCY_STOP_TYPE} '{{data: false}}'` "
                 f"by the local operator")
        self._follow_round()

    def _follow_round(self) -> None:
        round_ = self._round
        if round_ is None:
            return
        elapsed_s = time.monotonic() - round_["started"]
        if elapsed_s > self.discover_period_s:
            self._discover()
        for name, client in self.clients.items():
            if name not in round_["called"] and client.service_is_ready():
                future = client.call_async(self._SetBool.Request(data=True))
                round_["called"][name] = future
                future.add_done_callback(lambda f, name=name, r=round_: self._answered(r, name, f))
        if elapsed_s < self.answer_timeout_s:
            return
        self._round = None
        for name, future in round_["called"].items():
            if not future.done():
                self.clients[name].remove_pending_request(future)
                self.say(f"emergency stop: {name} did not answer within {self.answer_timeout_s:g} s")
        for name in self.clients:
            if name not in round_["called"]:
                self.say(f"emergency stop: {name} is in the graph but its server was not reachable within "
                         f"{self.answer_timeout_s:g} s")
        if not self.clients:
            self.say(f"emergency stop: no service named *{EMERGENCY_STOP_SUFFIX} ({EMERGENCY_STOP_TYPE}) found "
                     f"within {self.answer_timeout_s:g} s: no behaviour node is running in this graph")

    def _answered(self, round_: dict, name: str, future) -> None:
        delay_ms = (time.monotonic() - round_["started"]) * 1000
        round_["answered"].add(name)
        if future.cancelled():
            return
        if future.exception() is not None:
            self.say(f"emergency stop: {name} failed: {future.exception()}")
            return
        response = future.result()
        verdict = "engaged" if response.success else "REFUSED"
        self.say(f"emergency stop: {name} {verdict} after {delay_ms:.0f} ms: {response.message!r}")
