"""The CLI's view of the ROS graph. The list and info verbs ask the graph daemon (tooling/daemon.py), a
participant that has been watching the graph for a while; with --no-daemon (or when no daemon can be reached),
the command is a fresh DDS participant that knows nothing at first, and waits until discovery is over (see
DiscoveryWatch), always within --spin-time seconds. The graph queries below serve both."""
from __future__ import annotations

import os
import signal
import time
from contextlib import contextmanager
from typing import Any, Callable

# A bound: the verbs go on as soon as the graph shows what they need; a list waits for discovery to settle
# (below), which takes FIRST_QUIET_S and more.
DEFAULT_SPIN_TIME_S = 10.0
# Discovery is taken as over once the graph (the participants seen through their endpoints, the nodes, topics
# and services) has not changed for a quiet period, and every endpoint's node is known. The quiet period grows
# with the time the current burst of changes has taken (half of it, at least QUIET_MIN_S): on a loaded machine
# participants trickle in for longer (PLATFORM.md, "Discovery"). A participant's first discovery waits at least
# FIRST_QUIET_S: Fast DDS announces participants and repeats lost endpoint data every 3 s (its default
# announcement and heartbeat periods), so a peer whose first announcement was lost under load comes within it.
QUIET_MIN_S = 1.0
QUIET_FRACTION = 0.5
FIRST_QUIET_S = 3.5
# Fast DDS names an endpoint's node only once the participant's ros_discovery_info has arrived.
UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"

SPIN_TIME_HELP = ("how long to wait for discovery, in seconds (default {default:g}). Without the daemon this command "
                  "is a new DDS participant: it waits until the graph shows what it needs (a list: until the "
                  "participants, nodes and endpoints have stopped arriving), at most this long")
NO_DAEMON_HELP = ("do not ask the graph daemon (`poulbot daemon status`): join the graph as a new participant and "
                  "wait for discovery (slower)")


class GraphError(LookupError):
    """Something asked for is not in the graph (or did not answer): the text names it and what to run."""


def add_spin_time_argument(parser, daemon: bool = False) -> None:
    """--spin-time, and with `daemon` (the verbs the graph daemon answers) --no-daemon."""
    parser.add_argument("--spin-time", type=float, default=DEFAULT_SPIN_TIME_S, metavar="S",
                        help=SPIN_TIME_HELP.format(default=DEFAULT_SPIN_TIME_S))
    if daemon:
        parser.add_argument("--no-daemon", action="store_true", help=NO_DAEMON_HELP)


def absolute_name(name: str) -> str:
    """Topic and node names are resolved against the root namespace, as the ros2 CLI's own node does."""
    return name if name.startswith("/") else "/" + name


def topic_name(name: str) -> str:
    """The absolute topic name, or GraphError saying what is wrong with it."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name

    full = absolute_name(name)
    try:
        validate_full_topic_name(full)
    except InvalidTopicNameException as error:
        raise GraphError(" ".join(str(error).split("\n")[0].split()).rstrip(":") + f": '{full}'") from None
    return full


def node_name(name: str) -> str:
    """The fully qualified node name, or GraphError saying what is wrong with it."""
    from rclpy.exceptions import InvalidNamespaceException, InvalidNodeNameException
    from rclpy.validate_namespace import validate_namespace
    from rclpy.validate_node_name import validate_node_name

    full = absolute_name(name)
    namespace, _, base = full.rpartition("/")
    try:
        validate_node_name(base)
        validate_namespace(namespace or "/")
    except (InvalidNodeNameException, InvalidNamespaceException) as error:
        raise GraphError(" ".join(str(error).split("\n")[0].split()).rstrip(":") + f": '{full}'") from None
    return full


def is_hidden(name: str) -> bool:
    """A name with a token starting with '_' is hidden (the ros2 CLI's rule), e.g. '/_action/...'."""
    return any(token.startswith("_") for token in name.split("/") if token)


# ------------------------------------------------------------------------------------- discovery, queries
# The queries take an rclpy node and return plain lists and dicts: the daemon sends them as JSON, and a fresh
# participant (--no-daemon) prints them the same way.

def _own(node) -> str:
    return node.get_fully_qualified_name()


def node_names(node, include_hidden: bool = False) -> list[str]:
    """The fully qualified names of the graph's nodes (not the asking node's own)."""
    names = []
    for name, namespace in node.get_node_names_and_namespaces():
        fq = namespace.rstrip("/") + "/" + name
        if fq != _own(node) and (include_hidden or not is_hidden(fq)):
            names.append(fq)
    return sorted(names)


def topics(node, include_hidden: bool = False) -> dict[str, list[str]]:
    return {name: types for name, types in sorted(node.get_topic_names_and_types())
            if include_hidden or not is_hidden(name)}


def services(node, include_hidden: bool = True) -> dict[str, list[str]]:
    return {name: types for name, types in sorted(node.get_service_names_and_types())
            if include_hidden or not is_hidden(name)}


def topic_listing(node, include_hidden: bool = False) -> list[list]:
    """[name, types, publisher count, subscriber count] per topic."""
    return [[name, types, node.count_publishers(name), node.count_subscribers(name)]
            for name, types in topics(node, include_hidden).items()]


def service_listing(node, include_hidden: bool = False) -> list[list]:
    """[name, types] per service."""
    return [[name, types] for name, types in services(node, include_hidden).items()]


def node_interfaces(node, fq: str, include_hidden: bool = False) -> list[list] | None:
    """[label, [[name, types], ...]] per kind of endpoint of node `fq` (ros2's `node info` sections), or None if
    there is no such node."""
    from rclpy.action import get_action_client_names_and_types_by_node, get_action_server_names_and_types_by_node
    from rclpy.node import NodeNameNonExistentError

    namespace, _, name = fq.rpartition("/")
    namespace = namespace or "/"
    try:
        sections = (
            ("Subscribers", node.get_subscriber_names_and_types_by_node(name, namespace)),
            ("Publishers", node.get_publisher_names_and_types_by_node(name, namespace)),
            ("Service Servers", node.get_service_names_and_types_by_node(name, namespace)),
            ("Service Clients", node.get_client_names_and_types_by_node(name, namespace)),
            ("Action Servers", get_action_server_names_and_types_by_node(node, name, namespace)),
            ("Action Clients", get_action_client_names_and_types_by_node(node, name, namespace)),
        )
    except NodeNameNonExistentError:
        return None
    return [[label, sorted([n, list(t)] for n, t in items if include_hidden or not is_hidden(n))]
            for label, items in sections]


def topic_info(node, topic: str) -> dict | None:
    """The topic's types and its endpoints (each as ros2 prints it), or None if the graph does not have it."""
    types = topics(node, include_hidden=True).get(topic)
    if not types:
        return None
    return {"types": types,
            "publishers": [str(e) for e in node.get_publishers_info_by_topic(topic)],
            "subscriptions": [str(e) for e in node.get_subscriptions_info_by_topic(topic)]}


QUERIES: dict[str, Callable[..., Any]] = {
    "node_names": node_names, "topic_listing": topic_listing, "service_listing": service_listing,
    "node_interfaces": node_interfaces, "topic_info": topic_info}


def discovery_signature(node) -> tuple:
    """What discovery still changes: the participants seen through their endpoints (a GID's first 12 bytes are its
    participant's), the nodes, topics and services, and how many endpoints have no node name yet. Hidden nodes
    (other CLI commands, which come and go) do not count."""
    participants = set()
    unnamed = 0
    for name in node.get_topic_names_and_types():
        for endpoint in (*node.get_publishers_info_by_topic(name[0]), *node.get_subscriptions_info_by_topic(name[0])):
            if endpoint.node_name == UNKNOWN_NODE_NAME:
                unnamed += 1
            elif not is_hidden(endpoint.node_namespace.rstrip("/") + "/" + endpoint.node_name):
                participants.add(bytes(endpoint.endpoint_gid)[:12])
    return (frozenset(participants), tuple(node_names(node)), tuple(topics(node, include_hidden=True)),
            tuple(services(node)), unnamed)


class DiscoveryWatch:
    """Follows discovery_signature() over time: settled() once every endpoint's node is known and nothing has
    changed for the quiet period (QUIET_FRACTION of the current burst of changes, at least QUIET_MIN_S; at least
    first_quiet_s in the first burst, from `started_s`, the participant's creation, in monotonic seconds)."""

    def __init__(self, started_s: float, first_quiet_s: float = FIRST_QUIET_S):
        self.started_s = started_s
        self.first_quiet_s = first_quiet_s
        self.signature: tuple | None = None
        self.burst_start_s = started_s
        self.changed_s = started_s
        self._was_settled = False

    def observe(self, signature: tuple, now_s: float) -> None:
        if signature != self.signature:
            if self._was_settled:  # a new burst: the quiet period is measured on it alone
                self.burst_start_s = now_s
            self.signature, self.changed_s = signature, now_s
        self._was_settled = self.settled(now_s)

    def settled(self, now_s: float) -> bool:
        if self.signature is None or self.signature[-1] > 0:
            return False
        shortest_s = self.first_quiet_s if self.burst_start_s == self.started_s else QUIET_MIN_S
        quiet_s = max(shortest_s, QUIET_FRACTION * (self.changed_s - self.burst_start_s))
        return now_s - self.changed_s >= quiet_s


class Graph:
    """One rclpy context and node of the CLI's own, with spin-until-condition helpers."""

    def __init__(self, spin_time_s: float):
        from poulbot.tooling.ros_context import private_node

        self.spin_time_s = spin_time_s
        # No rclpy signal handlers: Ctrl-C arrives as KeyboardInterrupt between two short spins, which the
        # verbs turn into a clean exit.
        self._ros = private_node(f"_poulbot_cli_{os.getpid()}", enable_rosout=False)
        self.context, self.node, self.executor = self._ros.context, self._ros.node, self._ros.executor
        self._started = time.monotonic()

    def close(self) -> None:
        self._ros.close()

    # -------------------------------------------------------------------------------------------------- waiting

    def remaining_s(self) -> float:
        return max(0.0, self._started + self.spin_time_s - time.monotonic())

    def spin_once(self, timeout_s: float = 0.05) -> None:
        if self.executor is None:
            raise GraphError("this graph session has no executor to spin")
        self.executor.spin_once(timeout_sec=timeout_s)

    def wait_for(self, predicate, timeout_s: float | None = None):
        """Spin until predicate() is truthy (returned), or None once the spin time is over."""
        deadline = time.monotonic() + (self.remaining_s() if timeout_s is None else timeout_s)
        while True:
            result = predicate()
            if result:
                return result
            if time.monotonic() >= deadline:
                return None
            self.spin_once()

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.spin_once(min(0.05, max(0.0, deadline - time.monotonic())))

    def wait_discovered(self) -> bool:
        """Spin until discovery is over (DiscoveryWatch) or the spin time is; True if it settled."""
        watch = DiscoveryWatch(self._started)
        while True:
            now = time.monotonic()
            watch.observe(discovery_signature(self.node), now)
            if watch.settled(now):
                return True
            if self.remaining_s() <= 0:
                return False
            self.spin_once()

    # ------------------------------------------------------------------------------------------------- the graph

    def node_names(self, include_hidden: bool = False) -> list[str]:
        return node_names(self.node, include_hidden)

    def topics(self, include_hidden: bool = False) -> dict[str, list[str]]:
        return topics(self.node, include_hidden)

    def topic_endpoints(self, topic: str):
        return self.node.get_publishers_info_by_topic(topic), self.node.get_subscriptions_info_by_topic(topic)

    def wait_for_topic(self, topic: str, need_publisher: bool = False) -> list[str]:
        """The topic's types once it (and a publisher, if asked) is discovered; GraphError if it never is."""
        def found():
            types = self.topics(include_hidden=True).get(topic)
            if types and (not need_publisher or self.node.count_publishers(topic) > 0):
                return types
            return None

        types = self.wait_for(found)
        if types is None:
            what = "published" if need_publisher else "published or subscribed"
            raise GraphError(f"topic '{topic}' is not {what} by any node discovered within "
                             f"{self.spin_time_s:g} s; see `poulbot topic list` (or wait longer with --spin-time)")
        return types

    def split_node_name(self, name: str) -> tuple[str, str]:
        fq = node_name(name)
        namespace, _, name = fq.rpartition("/")
        return name, namespace or "/"

    def wait_for_node(self, name: str) -> str:
        fq = node_name(name)
        if self.wait_for(lambda: fq in self.node_names(include_hidden=True)) is None:
            known = self.node_names()
            raise GraphError(f"node '{fq}' not found within {self.spin_time_s:g} s (nodes seen: "
                             f"{', '.join(known) or 'none'}); see `poulbot node list` (or wait longer with "
                             f"--spin-time)")
        return fq


@contextmanager
def graph_session(spin_time_s: float):
    graph = Graph(spin_time_s)
    try:
        yield graph
    finally:
        graph.close()


@contextmanager
def terminate_as_interrupt():
    """SIGTERM stops a long-running verb the way Ctrl-C does (scripts stop background jobs with SIGTERM)."""
    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
