"""The CLI's view of the ROS graph. Each `poulbot topic|node|param` command is a fresh DDS participant that
knows nothing at first (there is no ros2 daemon here), so it spins until the graph shows what was asked for,
or, for the list verbs, until the graph has stopped changing, always within --spin-time seconds."""
from __future__ import annotations

import os
import signal
import time
from contextlib import contextmanager

DEFAULT_SPIN_TIME_S = 5.0
# A listing is taken once the graph has not changed for this long after the first peer appeared: endpoints
# arrive a few hundred milliseconds after their participant, and on a loaded machine participants trickle in
# over a second or more (PLATFORM.md, "Discovery"). Without a ros2 daemon there is no better sign of "done".
SETTLE_S = 1.0

SPIN_TIME_HELP = (f"how long to wait for discovery, in seconds (default {DEFAULT_SPIN_TIME_S:g}). This command is a "
                  "new DDS participant: it waits until the graph shows what it needs (a list: until the graph "
                  f"has not changed for {SETTLE_S:g} s), at most this long")


class GraphError(LookupError):
    """Something asked for is not in the graph (or did not answer): the text names it and what to run."""


def add_spin_time_argument(parser) -> None:
    parser.add_argument("--spin-time", type=float, default=DEFAULT_SPIN_TIME_S, metavar="S", help=SPIN_TIME_HELP)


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

    def settle(self, snapshot, settle_s: float = SETTLE_S):
        """Spin until snapshot() (a comparable view of the graph) has peers in it and has stayed the same for
        settle_s, or the spin time is over; returns the last snapshot."""
        last = snapshot()
        changed = time.monotonic()
        while True:
            now = time.monotonic()
            if self.has_peers() and now - changed >= settle_s:
                return last
            if self.remaining_s() <= 0:
                return last
            self.spin_once()
            current = snapshot()
            if current != last:
                last, changed = current, time.monotonic()

    def has_peers(self) -> bool:
        # Hidden nodes (other CLI commands, which start and stop all the time) do not count: a listing that
        # settled on them alone would leave out the nodes being asked about.
        return bool(self.node_names(include_hidden=False))

    # ------------------------------------------------------------------------------------------------- the graph

    def node_names(self, include_hidden: bool = False) -> list[str]:
        names = []
        for name, namespace in self.node.get_node_names_and_namespaces():
            fq = namespace.rstrip("/") + "/" + name
            if fq == self.node.get_fully_qualified_name():
                continue
            if include_hidden or not is_hidden(fq):
                names.append(fq)
        return sorted(names)

    def topics(self, include_hidden: bool = False) -> dict[str, list[str]]:
        return {name: types for name, types in sorted(self.node.get_topic_names_and_types())
                if include_hidden or not is_hidden(name)}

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
