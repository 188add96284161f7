"""When a graph listing is taken as complete (ros_graph.DiscoveryWatch): never while an endpoint's node is
unknown, at first only after Fast DDS's repeat period of quiet, later after a quiet period that grows with
the burst of changes."""
from __future__ import annotations

from poulbot.tooling.ros_graph import FIRST_QUIET_S, QUIET_FRACTION, QUIET_MIN_S, DiscoveryWatch


def signature(nodes: int, unnamed: int = 0) -> tuple:
    """discovery_signature()'s shape: participants, nodes, topics, services, unnamed endpoints."""
    names = tuple(f"/n{i}" for i in range(nodes))
    return frozenset(names), names, (), (), unnamed


def settled_at(watch: DiscoveryWatch, changes: dict[float, tuple], until_s: float, step_s: float = 0.05):
    """The first time (s) at which the watch says settled, the graph changing at the times given."""
    current = None
    for index in range(int(until_s / step_s) + 1):
        now = index * step_s
        for at in sorted(changes):
            if at <= now:
                current = changes[at]
        watch.observe(current, now)
        if watch.settled(now):
            return now
    return None


def test_a_first_discovery_waits_the_repeat_period_after_the_last_change():
    watch = DiscoveryWatch(0.0)
    at = settled_at(watch, {0.0: signature(0), 0.6: signature(3), 1.2: signature(7)}, 20)
    assert at is not None and abs(at - (1.2 + FIRST_QUIET_S)) < 0.06  # not 1 s after the last change


def test_endpoints_of_an_unknown_node_hold_it_back():
    watch = DiscoveryWatch(0.0)
    at = settled_at(watch, {0.0: signature(2, unnamed=4), 6.0: signature(3)}, 20)
    assert at is not None and at >= 6.0 + FIRST_QUIET_S - 0.06


def test_a_long_burst_wants_a_longer_quiet_period():
    watch = DiscoveryWatch(0.0)
    changes = {t / 2: signature(i) for i, t in enumerate(range(0, 21))}  # a node every 0.5 s for 10 s
    at = settled_at(watch, changes, 40)
    assert at is not None and abs(at - (10.0 + QUIET_FRACTION * 10.0)) < 0.06


def test_after_settling_a_new_node_needs_only_the_short_quiet_period():
    watch = DiscoveryWatch(0.0)
    assert settled_at(watch, {0.0: signature(3)}, 10) is not None
    later = {0.0: signature(3), 20.0: signature(4)}
    # The same watch goes on: the new burst starts at 20 s and settles QUIET_MIN_S after it.
    current, first = None, None
    for index in range(int(10 / 0.05), int(30 / 0.05)):
        now = index * 0.05
        current = later[20.0] if now >= 20.0 else later[0.0]
        watch.observe(current, now)
        if now >= 20.0 and watch.settled(now) and first is None:
            first = now
    assert first is not None and abs(first - (20.0 + QUIET_MIN_S)) < 0.06
