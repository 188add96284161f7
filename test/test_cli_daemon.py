"""`poulbot node list` (and the other list and info verbs) against seven nodes in separate processes, on a loaded
machine (a CPU hog on each core): complete every time, through the graph daemon and without it; and the
daemon's failures: killed (its socket left behind), frozen, asked from another domain."""
from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from test.bench.graph_introspection import cpu_hogs, peer_nodes
from test.helpers.poulbot_command import POULBOT, poulbot
from test.helpers.ros_testing import pid_alive, wait_for

pytestmark = pytest.mark.graph

NODES = 7


def daemon_status(env: dict | None = None) -> dict | None:
    """The daemon's own status (pid, settled ...), or None, asked over its socket as the CLI does."""
    ran = subprocess.run([sys.executable, "-c",
                          "import json; from poulbot.tooling import daemon; print(json.dumps(daemon.status()))"],
                         capture_output=True, text=True, timeout=60, env=env)
    assert ran.returncode == 0, ran.stderr
    return json.loads(ran.stdout)


@pytest.fixture(scope="module")
def loaded_graph():
    """Seven nodes, each in its own process, and every core kept busy; no daemon at the start."""
    poulbot("daemon", "stop")
    with cpu_hogs(os.cpu_count() or 1), peer_nodes(NODES) as names:
        yield names
    poulbot("daemon", "stop")


def listed(result: subprocess.CompletedProcess) -> list[str]:
    assert result.returncode == 0, result.stderr
    return result.stdout.split()


def test_node_list_is_complete_every_time_through_the_daemon(loaded_graph):
    """The first call starts the daemon and waits for its discovery to settle; all 20 list every node."""
    assert poulbot("daemon", "status").returncode == 1  # none yet: the first `node list` starts it
    incomplete = []
    for run in range(20):
        names = listed(poulbot("node", "list"))
        missing = sorted(set(loaded_graph) - set(names))
        if missing:
            incomplete.append((run, missing))
    assert not incomplete, f"runs missing nodes: {incomplete}"
    status = daemon_status()
    assert status is not None and status["settled"] and status["nodes"] >= NODES


def test_no_daemon_waits_for_discovery_until_complete(loaded_graph):
    """A fresh participant each time, on the loaded machine: still every node (it waits until the participants
    and their endpoints stop arriving, not for a fixed second)."""
    for _ in range(3):
        names = listed(poulbot("node", "list", "--no-daemon", "--spin-time", "30"))
        assert set(loaded_graph) <= set(names)


def test_the_other_verbs_answer_from_the_daemon(loaded_graph):
    node = loaded_graph[0]
    topics = listed(poulbot("topic", "list"))
    assert {f"{name}/out" for name in loaded_graph} <= set(topics) and "/shared_in" in topics
    info = poulbot("topic", "info", "/shared_in")
    assert info.returncode == 0 and f"Subscription count: {NODES}" in info.stdout, info.stdout + info.stderr
    node_info = poulbot("node", "info", node)
    assert node_info.returncode == 0, node_info.stderr
    assert f"    {node}/out: std_msgs/msg/String" in node_info.stdout
    assert f"    {node}/trigger: std_srvs/srv/Trigger" in node_info.stdout
    services = listed(poulbot("service", "find", "std_srvs/srv/Trigger"))
    assert {f"{name}/trigger" for name in loaded_graph} <= set(services)
    missing = poulbot("node", "info", "/no_such_node", "--spin-time", "1")
    assert missing.returncode == 1 and "node '/no_such_node' not found" in missing.stderr


def test_a_killed_daemon_is_replaced(loaded_graph):
    """SIGKILL leaves the socket file behind: the next command starts a new daemon and is complete."""
    listed(poulbot("node", "list"))
    old = daemon_status()
    assert old is not None
    os.kill(old["pid"], signal.SIGKILL)
    wait_for(lambda: not pid_alive(old["pid"]), 30, "the killed daemon to go")
    assert Path(old["socket"]).exists()  # what a crash leaves
    assert set(loaded_graph) <= set(listed(poulbot("node", "list")))
    new = daemon_status()
    assert new is not None and new["pid"] != old["pid"]


def test_a_frozen_daemon_is_replaced(loaded_graph):
    """A daemon that accepts connections but never answers (stopped, as a deadlock would leave it) is killed and
    replaced; the listing is complete."""
    listed(poulbot("node", "list"))
    frozen = daemon_status()
    assert frozen is not None
    os.kill(frozen["pid"], signal.SIGSTOP)
    try:
        assert set(loaded_graph) <= set(listed(poulbot("node", "list", timeout=120)))
        wait_for(lambda: not pid_alive(frozen["pid"]), 30, "the frozen daemon to be stopped")
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(frozen["pid"], signal.SIGCONT)
    replacement = daemon_status()
    assert replacement is not None and replacement["pid"] != frozen["pid"]


def test_without_a_daemon_the_command_asks_the_graph_and_says_so(loaded_graph):
    """No daemon can be started (its folder cannot be created): the command joins the graph itself."""
    unusable = dict(os.environ, XDG_RUNTIME_DIR="/proc/self")
    ran = subprocess.run([POULBOT, "node", "list", "--spin-time", "30"], capture_output=True, text=True, timeout=120,
                         env=unusable)
    assert set(loaded_graph) <= set(listed(ran))
    assert "cannot create the daemon's folder" in ran.stderr and "asking the graph directly" in ran.stderr


def test_another_domain_has_a_daemon_of_its_own(loaded_graph):
    other = dict(os.environ, ROS_DOMAIN_ID=str(1 + (int(os.environ["ROS_DOMAIN_ID"]) + 50) % 101))
    try:
        ran = subprocess.run([POULBOT, "node", "list"], capture_output=True, text=True, timeout=120, env=other)
        assert ran.returncode == 0 and not set(loaded_graph) & set(ran.stdout.split()), ran.stdout + ran.stderr
        theirs, ours = daemon_status(other), daemon_status()
        assert theirs is not None and ours is not None and theirs["pid"] != ours["pid"]
        assert theirs["environment"]["ROS_DOMAIN_ID"] == other["ROS_DOMAIN_ID"]
    finally:
        subprocess.run([POULBOT, "daemon", "stop"], capture_output=True, timeout=60, env=other)
