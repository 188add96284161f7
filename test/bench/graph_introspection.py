"""How fast `poulbot node list` answers, complete, with the graph daemon and without it (--no-daemon), beside
the peer: a plain rclpy participant's own discovery time (from rclpy.init until it sees every node). NODES
nodes run in separate processes, with a CPU hog on each core (not with --no-load or --smoke) as on a busy lab PC.
Goal: median answer time with the daemon under 0.5 s. The ros2 CLI is not installable here (PLATFORM.md),
so its own figure is not measured.

    python test/bench/graph_introspection.py [--smoke] [--runs N] [--nodes N] [--no-load]
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from contextlib import ExitStack, contextmanager
from pathlib import Path

POULBOT = str(Path(sys.executable).parent / "poulbot")
# One node per process: a publisher, a subscription and a service, as the project's nodes have.
PEER = """
import sys, rclpy
from std_msgs.msg import String
from std_srvs.srv import Trigger
rclpy.init()
node = rclpy.create_node(sys.argv[1])
node.create_publisher(String, sys.argv[1] + "/out", 10)
node.create_subscription(String, "shared_in", lambda message: None, 10)
node.create_service(Trigger, sys.argv[1] + "/trigger", lambda request, response: response)
print("ready", flush=True)
try:
    rclpy.spin(node)
except BaseException:
    pass
"""
# How long a fresh participant takes to see `names`: printed as seconds from before rclpy.init.
DISCOVERY_PROBE = """
import sys, time
started = time.monotonic()
import rclpy
rclpy.init()
node = rclpy.create_node("_probe")
wanted = set(sys.argv[1:])
while not wanted <= {"/" + name for name, _ in node.get_node_names_and_namespaces()}:
    if time.monotonic() - started > 60:
        sys.exit("not all discovered within 60 s")
    time.sleep(0.01)
print(time.monotonic() - started)
"""


def isolated_environment() -> None:
    """Stay on this machine, in a domain of this run's own, with the project's profile (conftest does the same
    for the tests)."""
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 101))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    root = Path(__file__).resolve().parents[2]
    os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(root / "config" / "fastdds.xml"))


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


@contextmanager
def cpu_hogs(count: int):
    """`count` processes that keep one core busy each."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]
    try:
        yield hogs
    finally:
        for hog in hogs:
            _stop(hog)


@contextmanager
def peer_nodes(count: int, timeout_s: float = 120.0):
    """`count` nodes, each in its own process, with names of this run's own; yields their names once every
    process has created its node."""
    prefix = f"peer_{uuid.uuid4().hex[:6]}"
    names = [f"/{prefix}_{index}" for index in range(count)]
    with ExitStack() as stack, tempfile.TemporaryDirectory() as logs:
        processes = []
        for name in names:
            log = stack.enter_context(open(Path(logs) / f"{name[1:]}.log", "w+"))
            processes.append((subprocess.Popen([sys.executable, "-c", PEER, name[1:]], stdout=log,
                                               stderr=subprocess.STDOUT), log))
        try:
            deadline = time.monotonic() + timeout_s
            for process, log in processes:
                while not Path(log.name).read_text().startswith("ready"):
                    if process.poll() is not None or time.monotonic() > deadline:
                        raise RuntimeError(f"peer node did not start: {Path(log.name).read_text()}")
                    time.sleep(0.05)
            yield names
        finally:
            for process, _ in processes:
                _stop(process)


def node_list(*options: str) -> tuple[float, list[str]]:
    """The wall time of one `poulbot node list` (a new process, as a user runs it) and the names it printed."""
    started = time.monotonic()
    ran = subprocess.run([POULBOT, "node", "list", *options], capture_output=True, text=True, timeout=120)
    elapsed = time.monotonic() - started
    if ran.returncode != 0:
        raise RuntimeError(f"poulbot node list {' '.join(options)} failed: {ran.stderr}")
    return elapsed, ran.stdout.split()


def daemon_round_trips_s(count: int) -> list[float]:
    """The daemon's own answer time: one `node_names` request and its reply, from this process (no CLI start-up)."""
    from poulbot.tooling import daemon

    times = []
    for _ in range(count):
        started = time.monotonic()
        daemon.query("node_names", {}, wait_s=10.0)
        times.append(time.monotonic() - started)
    return times


def rclpy_discovery_s(names: list[str]) -> float:
    ran = subprocess.run([sys.executable, "-c", DISCOVERY_PROBE, *names], capture_output=True, text=True,
                         timeout=120, check=True)
    return float(ran.stdout)


def _figures(label: str, times: list[float], complete: int) -> str:
    return (f"{label:<38} median {statistics.median(times):6.3f} s, max {max(times):6.3f} s, complete "
            f"{complete}/{len(times)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true",
                        help="a short run (CI): 3 nodes, 3 runs with the daemon, 1 without and 1 of the peer")
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--nodes", type=int, default=7)
    parser.add_argument("--no-load", action="store_true", help="without the CPU hogs")
    args = parser.parse_args()
    runs, nodes = (3, 3) if args.smoke else (args.runs, args.nodes)
    slow_runs = 1 if args.smoke else runs  # --no-daemon and the peer take seconds each
    isolated_environment()
    hogs = 0 if args.no_load or args.smoke else os.cpu_count() or 1
    print(f"{nodes} nodes in separate processes, {hogs} CPU hogs, {runs} runs with the daemon, {slow_runs} without "
          f"and of the peer, domain "
          f"{os.environ['ROS_DOMAIN_ID']} (this machine is shared: other loads too)")
    subprocess.run([POULBOT, "daemon", "stop"], capture_output=True, timeout=60)
    try:
        with cpu_hogs(hogs), peer_nodes(nodes) as names:
            peer = [rclpy_discovery_s(names) for _ in range(slow_runs)]
            first_s, first = node_list()
            daemon = [node_list() for _ in range(runs)]
            round_trips = daemon_round_trips_s(runs)
            direct = [node_list("--no-daemon") for _ in range(slow_runs)]
    finally:
        subprocess.run([POULBOT, "daemon", "stop"], capture_output=True, timeout=60)
    print(f"first call (starts the daemon, waits for its discovery): {first_s:.3f} s, "
          f"{'complete' if set(names) <= set(first) else 'INCOMPLETE'}")
    for label, results in (("poulbot node list (daemon)", daemon), ("poulbot node list --no-daemon", direct)):
        print(_figures(label, [t for t, _ in results], sum(set(names) <= set(listed) for _, listed in results)))
    print(f"{'the daemon alone (request and reply)':<38} median {statistics.median(round_trips):6.3f} s, max "
          f"{max(round_trips):6.3f} s (the rest of a command's time is its Python start-up)")
    print(f"{'peer: rclpy participant sees all nodes':<38} median {statistics.median(peer):6.3f} s, max "
          f"{max(peer):6.3f} s (its discovery only; no process start-up of a CLI)")
    print("goal: median with the daemon < 0.5 s")


if __name__ == "__main__":
    main()
