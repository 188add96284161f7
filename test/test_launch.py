"""`poulbot launch`: a graph of real node processes from YAML; Ctrl-C and SIGTERM stop every process within
5 s with no orphan; a node that dies is reported at once with its exit code, and stops or restarts as the
file says."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
import yaml

from test.helpers.ros_testing import pid_alive, ros_node

pytestmark = pytest.mark.graph

CHICKS = 4


class Launch:
    """`poulbot launch` in a process of its own, its output collected line by line as it comes."""

    def __init__(self, launch_file: Path, output_dir: Path, *extra: str):
        self.popen = subprocess.Popen(["poulbot", "launch", str(launch_file), "--output-dir", str(output_dir),
                                       *extra], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      start_new_session=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for raw in iter(self.popen.stdout.readline, b""):
            self.lines.append(raw.decode(errors="replace").rstrip())

    @property
    def text(self) -> str:
        return "\n".join(self.lines)

    def wait_for_line(self, pattern: str, timeout_s: float = 30.0) -> re.Match:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in list(self.lines):
                match = re.search(pattern, line)
                if match:
                    return match
            if self.popen.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.05)
        raise AssertionError(f"no line matching {pattern!r} within {timeout_s} s; output:\n{self.text}")

    def pids(self) -> dict[str, int]:
        return {m.group(1): int(m.group(2)) for m in
                (re.search(r"^\[launch\] (\S+): started, pid (\d+)", line) for line in self.lines) if m}

    def wait_for_pids(self, names: set[str], timeout_s: float = 30.0) -> dict[str, int]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if names <= set(self.pids()):
                return self.pids()
            time.sleep(0.05)
        raise AssertionError(f"{names} not all started within {timeout_s} s; output:\n{self.text}")

    def wait(self, timeout_s: float) -> int:
        code = self.popen.wait(timeout=timeout_s)
        self._reader.join(timeout=2)
        return code

    def kill(self) -> None:
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, signal.SIGKILL)
            self.popen.wait()


def processes_of_run(run_marker: str) -> list[int]:
    """Pids whose environment names this run's folder: every process the launcher started, and their children."""
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            if run_marker.encode() in (proc / "environ").read_bytes() and pid_alive(int(proc.name)):
                found.append(int(proc.name))
        except (PermissionError, FileNotFoundError, ProcessLookupError):
            continue
    return found


def write_launch(path: Path, nodes: list[dict], **header) -> Path:
    path.write_text(yaml.safe_dump({"launch": {"name": "graphtest", **header}, "nodes": nodes}, sort_keys=False))
    return path


def sim_graph(chick_count: int = CHICKS, **sim_overrides) -> list[dict]:
    return [
        {"name": "arena_sim", "package": "poulbot_sim", "executable": "arena_sim",
         "parameters": [{"chick_count": chick_count, "real_time_factor": 2.0, **sim_overrides}]},
        {"name": "perception", "package": "poulbot_sim", "executable": "ground_truth_perception",
         "parameters": [{"use_sim_time": True}]},
        {"name": "group_stats", "package": "poulbot_tracking", "executable": "group_stats",
         "parameters": [{"use_sim_time": True}]},
    ]


def _run_dir(launch: Launch) -> str:
    return launch.wait_for_line(r"outputs in (\S+)").group(1)


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_graph_exchanges_messages_and_stops_cleanly(tmp_path, stop_signal):
    from poulbot_msgs.msg import GroupState

    from poulbot.tooling.qos import state_qos

    launch = Launch(write_launch(tmp_path / "graph.launch.yaml", sim_graph()), tmp_path / "runs")
    try:
        run_dir = _run_dir(launch)
        groups: list[GroupState] = []
        with ros_node("launch_listener") as listener:
            listener.node.create_subscription(GroupState, "tracking/group", groups.append, state_qos())
            # sim -> perception -> group_stats -> here: three processes exchanged messages.
            listener.spin_until(lambda: any(g.count == CHICKS and g.robot_ids == ["poulbot1"] for g in groups),
                                30.0, f"a tracking/group message counting {CHICKS} chicks\n{launch.text}")
        pids = launch.pids()
        assert set(pids) == {"arena_sim", "perception", "group_stats"}
        assert all(pid_alive(pid) for pid in pids.values())

        sent = time.monotonic()
        os.kill(launch.popen.pid, stop_signal)
        code = launch.wait(timeout_s=10)
        elapsed = time.monotonic() - sent
        assert elapsed < 5.0, f"stopping took {elapsed:.1f} s\n{launch.text}"
        assert code == 0, launch.text
        assert not [name for name, pid in pids.items() if pid_alive(pid)], launch.text
        assert processes_of_run(run_dir) == [], "orphan processes left behind"
        for name in pids:
            assert re.search(rf"^\[launch\] {name}: stopped \(exit code 0\)", launch.text, re.M), launch.text
        summary = (Path(run_dir) / "summary.txt").read_text()
        assert "process arena_sim: exit code 0" in summary
        assert (Path(run_dir) / "logs" / "arena_sim.log").read_text().count("kinematic arena") == 1
    finally:
        launch.kill()


def test_a_crashing_node_is_reported_with_its_signal_and_stops_the_graph(tmp_path):
    launch = Launch(write_launch(tmp_path / "graph.launch.yaml", sim_graph()), tmp_path / "runs")
    try:
        run_dir = _run_dir(launch)
        pids = launch.wait_for_pids({"arena_sim", "perception", "group_stats"})
        os.kill(pids["perception"], signal.SIGSEGV)
        launch.wait_for_line(r"^\[launch\] perception: process died \(killed by SIGSEGV\)", 10)
        code = launch.wait(timeout_s=10)
        assert code == 1, launch.text
        assert re.search(r"^\[launch\] stopping: perception died", launch.text, re.M)
        assert processes_of_run(run_dir) == []
    finally:
        launch.kill()


def test_a_node_that_cannot_start_is_reported_with_its_exit_code_and_reason(tmp_path):
    launch = Launch(write_launch(tmp_path / "graph.launch.yaml", sim_graph(chick_count=500)), tmp_path / "runs")
    try:
        launch.wait_for_line(r"^\[launch\] arena_sim: process died \(exit code 2\)", 30)
        assert launch.wait(timeout_s=10) == 1
        # The node said why: the parameter, its value, and the accepted range.
        assert re.search(r"\[arena_sim\] \[FATAL\] .*chick_count.*Min: 0, Max: 60, value: 500", launch.text), \
            launch.text
    finally:
        launch.kill()


def test_a_node_marked_restart_is_restarted_after_it_dies(tmp_path):
    nodes = sim_graph()
    nodes[2].update(on_exit="restart", max_restarts=2, restart_delay_s=0.2)
    launch = Launch(write_launch(tmp_path / "graph.launch.yaml", nodes), tmp_path / "runs")
    try:
        run_dir = _run_dir(launch)
        first = int(launch.wait_for_line(r"^\[launch\] group_stats: started, pid (\d+)").group(1))
        os.kill(first, signal.SIGKILL)
        launch.wait_for_line(r"^\[launch\] group_stats: process died \(killed by SIGKILL\)", 10)
        launch.wait_for_line(r"^\[launch\] group_stats: restarting in 0.2 s \(restart 1 of 2\)", 10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and launch.pids()["group_stats"] == first:
            time.sleep(0.05)
        second = launch.pids()["group_stats"]
        assert second != first and pid_alive(second)
        assert launch.popen.poll() is None, "the graph must keep running"
        os.kill(launch.popen.pid, signal.SIGTERM)
        assert launch.wait(timeout_s=10) == 0, launch.text
        assert processes_of_run(run_dir) == []
    finally:
        launch.kill()


def test_a_malformed_launch_file_is_refused_before_anything_starts(tmp_path):
    path = write_launch(tmp_path / "bad.launch.yaml",
                        [{"name": "x", "package": "poulbot_sim", "executable": "arena_sim", "on_exit": "explode"}])
    result = subprocess.run(["poulbot", "launch", str(path), "--output-dir", str(tmp_path / "runs")],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert "on_exit 'explode' is not one of shutdown, restart, ignore" in result.stderr
    missing = write_launch(tmp_path / "missing.launch.yaml",
                           [{"name": "x", "package": "poulbot_sim", "executable": "no_such_node"}])
    result = subprocess.run(["poulbot", "launch", str(missing), "--output-dir", str(tmp_path / "runs")],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert "no executable 'no_such_node' in package 'poulbot_sim'; it has: arena_sim, ground_truth_perception" \
        in result.stderr


def test_nodes_naming_one_process_share_it_and_still_talk(tmp_path):
    """DESIGN.md "Processes": e.g. camera and detector in one process, chosen in the YAML with no code change."""
    from poulbot_msgs.msg import TrackedChickArray

    from poulbot.tooling.qos import state_qos

    nodes = [
        {"name": "arena_sim", "package": "poulbot_sim", "process": "sim_and_perception",
         "plugin": "poulbot_sim.arena_sim_node:ArenaSimNode", "parameters": [{"chick_count": 3}]},
        {"name": "eyes", "package": "poulbot_sim", "process": "sim_and_perception",
         "plugin": "poulbot_sim.ground_truth_perception_node:GroundTruthPerceptionNode",
         "parameters": [{"use_sim_time": True}], "remappings": {"tracking/chicks": "shared/chicks"}},
    ]
    launch = Launch(write_launch(tmp_path / "shared.launch.yaml", nodes), tmp_path / "runs")
    try:
        run_dir = _run_dir(launch)
        chicks: list[TrackedChickArray] = []
        with ros_node("shared_listener") as listener:
            listener.node.create_subscription(TrackedChickArray, "shared/chicks", chicks.append, state_qos())
            listener.spin_until(lambda: any(len(m.chicks) == 3 for m in chicks), 30.0,
                                f"3 chicks on the remapped topic\n{launch.text}")
            names = listener.spin_until(
                lambda: {"arena_sim", "eyes"} <= set(listener.node.get_node_names()) and
                listener.node.get_node_names(), 10.0, "both node names in the graph")
            assert "arena_sim" in names and "eyes" in names
        assert set(launch.pids()) == {"sim_and_perception"}, "the two nodes must run in one process"
        os.kill(launch.popen.pid, signal.SIGINT)
        assert launch.wait(timeout_s=10) == 0, launch.text
        assert processes_of_run(run_dir) == []
    finally:
        launch.kill()


def _billion_laughs() -> str:
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for previous, name in zip("abcdefgh", "bcdefghi"):
        lines.append(f"{name}: &{name} [" + ",".join([f"*{previous}"] * 9) + "]")
    return "\n".join(lines) + "\nnodes:\n  - {name: x, package: poulbot_sim, executable: arena_sim, arguments: *i}\n"


SIM_NODE = "  - {name: arena_sim, package: poulbot_sim, executable: arena_sim"
BAD_LAUNCH_FILES = {
    # name: (file content, words the one line of stderr must hold)
    "random bytes": (bytes(range(256)) * 3, "not UTF-8 text"),
    "recursive alias": ("nodes: &n\n" + SIM_NODE + ", arguments: *n}\n", "recursive alias"),
    "wrong type": ("launch: {duration_s: soon}\nnodes:\n" + SIM_NODE + "}\n",
                   ":1: launch: 'duration_s' must be a number of seconds"),
    "billion laughs": (_billion_laughs(), "expands to more than 200000 values through its aliases"),
    "negative duration": ("launch: {duration_s: -5}\nnodes:\n" + SIM_NODE + "}\n", "'duration_s' must be >= 0"),
    "unknown inline parameter": ("nodes:\n" + SIM_NODE + ", parameters: [{chick_cout: 3}]}\n",
                                 ":2: nodes[0].parameters[0]: unknown parameter 'chick_cout' (did you mean "
                                 "'chick_count'?)"),
    "params file with a syntax error": ("nodes:\n" + SIM_NODE + ", parameters: [PARAMS_SYNTAX]}\n",
                                        "params file PARAMS_SYNTAX:4: not valid YAML"),
    "params file without ros__parameters": ("nodes:\n" + SIM_NODE + ", parameters: [PARAMS_NO_ROS]}\n",
                                            "'chick_count' under node '/**' is not 'ros__parameters'"),
    "params file with an unknown key": ("nodes:\n" + SIM_NODE + ", parameters: [PARAMS_UNKNOWN]}\n",
                                        "PARAMS_UNKNOWN:3: unknown parameter 'chick_cout' (did you mean "
                                        "'chick_count'?)"),
}


@pytest.mark.parametrize("content,words", BAD_LAUNCH_FILES.values(), ids=BAD_LAUNCH_FILES.keys())
def test_bad_launch_files_are_refused_in_one_line_with_exit_2(tmp_path, content, words):
    """Issue 21: tracebacks, silent acceptance and a hang before; now one line naming the file, the line and
    the key, exit code 2, nothing started (no run folder)."""
    params = {"PARAMS_SYNTAX": "/**:\n  ros__parameters:\n    chick_count: [3\n",
              "PARAMS_NO_ROS": "/**:\n  chick_count: 3\n",
              "PARAMS_UNKNOWN": "/**:\n  ros__parameters:\n    chick_cout: 3\n"}
    for marker, text in params.items():
        path = tmp_path / f"{marker.lower()}.yaml"
        path.write_text(text)
        if isinstance(content, str):
            content, words = content.replace(marker, str(path)), words.replace(marker, str(path))
    launch_file = tmp_path / "bad.launch.yaml"
    launch_file.write_bytes(content if isinstance(content, bytes) else content.encode())
    # The timeout is the hang's bound (the billion-laughs file never ended), not a speed requirement.
    result = subprocess.run(["poulbot", "launch", str(launch_file), "--output-dir", str(tmp_path / "runs")],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    assert result.stderr.count("\n") == 1, result.stderr
    assert result.stderr.startswith(f"poulbot launch: {launch_file}"), result.stderr
    assert words in result.stderr, result.stderr
    assert not (tmp_path / "runs").exists(), "nothing may start"


def test_a_negative_duration_on_the_command_line_is_refused(tmp_path):
    path = write_launch(tmp_path / "ok.launch.yaml", sim_graph())
    result = subprocess.run(["poulbot", "launch", str(path), "--duration", "-5", "--output-dir", str(tmp_path / "r")],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "--duration -5: give a number of seconds >= 0" in result.stderr, result.stderr
    assert not (tmp_path / "r").exists()
