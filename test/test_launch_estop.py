"""`poulbot launch`'s emergency-stop key, driven through a real pseudo-terminal as a person at the keyboard
would: the hint is shown at start; `e` engages the emergency stop of the launched behaviour node (its cmd_vel
goes to zero, the safety_stop event and the status's safety reason follow) and says which node answered, how to
release it, and the run goes on; Ctrl-C still stops it and the terminal's settings are given back. Without a
terminal (stdin a pipe) there is no hint and no key handling."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import pytest
import yaml

from test.helpers.ros_testing import ros_node

pytestmark = pytest.mark.graph

POULBOT = str(Path(sys.executable).parent / "poulbot")
# What a shell does for a foreground job: as the leader of a new session, open the pty's slave (it becomes the
# session's controlling terminal), start the command in a process group of its own, give that group the
# terminal's foreground and wait for the command (through its stops, as job control does). The command's pid
# goes to the file in argv[2].
AS_FOREGROUND_JOB = """
import os, sys, time
fd = os.open(sys.argv[1], os.O_RDWR)
pid = os.fork()
if pid == 0:
    os.setpgid(0, 0)
    deadline = time.monotonic() + 10
    while os.tcgetpgrp(fd) != os.getpgrp() and time.monotonic() < deadline:
        time.sleep(0.01)
    for target in (0, 1, 2):
        os.dup2(fd, target)
    os.close(fd)
    os.execv(sys.argv[3], sys.argv[3:])
try:
    os.setpgid(pid, pid)
except OSError:
    pass
os.tcsetpgrp(fd, pid)
with open(sys.argv[2], "w") as out:
    out.write(str(pid))
while True:
    _, status = os.waitpid(pid, os.WUNTRACED)
    if not os.WIFSTOPPED(status):
        sys.exit(os.waitstatus_to_exitcode(status))
"""
# Control keys the terminal turns into signals in cbreak mode (Ctrl-C, Ctrl-\, Ctrl-Z): not typed as junk.
SIGNAL_KEYS = {0x03, 0x1c, 0x1a}


def closed_loop_launch(path: Path) -> Path:
    """The kinematic arena, its ground-truth perception, the group statistics and the behaviour node leading
    (react_after_s so long that it only ever drives on)."""
    nodes = [
        {"name": "arena_sim", "package": "poulbot_sim", "executable": "arena_sim",
         "parameters": [{"chick_count": 4, "real_time_factor": 1.0}]},
        {"name": "perception", "package": "poulbot_sim", "executable": "ground_truth_perception",
         "parameters": [{"use_sim_time": True}]},
        {"name": "group_stats", "package": "poulbot_tracking", "executable": "group_stats",
         "parameters": [{"use_sim_time": True}]},
        {"name": "behavior", "package": "poulbot_behavior", "executable": "behavior",
         "parameters": [{"use_sim_time": True, "experiment": "leadership_test", "react_after_s": 1000.0,
                         "pose_timeout_s": 5.0, "tracking_timeout_s": 5.0}]},
    ]
    path.write_text(yaml.safe_dump({"launch": {"name": "estop", "duration_s": 0}, "nodes": nodes},
                                   sort_keys=False))
    return path


def behavior_only_launch(folder: Path, name: str) -> Path:
    """A launch file `<folder>/<name>.launch.yaml` (run name `name`, until stopped) of the behaviour node alone."""
    nodes = [{"name": "behavior", "package": "poulbot_behavior", "executable": "behavior",
              "parameters": [{"experiment": "leadership_test"}]}]
    path = folder / f"{name}.launch.yaml"
    path.write_text(yaml.safe_dump({"launch": {"name": name, "duration_s": 0}, "nodes": nodes}))
    return path


class TerminalLaunch:
    """`poulbot launch FILE` on the slave side of a pty, its output read from the master as it comes."""

    def __init__(self, launch_file: Path, output_dir: Path):
        self.master, slave = os.openpty()
        self.settings_before = termios.tcgetattr(slave)
        self._slave = slave  # kept open: the terminal's settings stay readable after the launcher exits
        pid_file = output_dir.parent / "launcher.pid"
        self.job = subprocess.Popen(
            [sys.executable, "-c", AS_FOREGROUND_JOB, os.ttyname(slave), str(pid_file), POULBOT, "launch",
             str(launch_file), "--output-dir", str(output_dir)],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
        deadline = time.monotonic() + 30
        while not (pid_file.exists() and pid_file.read_text()):
            assert time.monotonic() < deadline and self.job.poll() is None, "the launcher did not start"
            time.sleep(0.01)
        self.pid = int(pid_file.read_text())
        self.output = ""
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def running(self) -> bool:
        return self.job.poll() is None

    def state(self) -> str:
        """The launcher's state letter in /proc (R, S, T for stopped...)."""
        return Path(f"/proc/{self.pid}/stat").read_text().rsplit(")", 1)[1].split()[0]

    def _read(self) -> None:
        while True:
            try:
                data = os.read(self.master, 4096)
            except OSError:  # EIO: every slave side closed
                return
            if not data:
                return
            with self._lock:
                self.output += data.decode(errors="replace")

    def text(self) -> str:
        with self._lock:
            return self.output

    def wait_for(self, pattern: str, timeout_s: float = 60.0) -> re.Match:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            match = re.search(pattern, self.text())
            if match:
                return match
            if self.job.poll() is not None:
                time.sleep(0.2)  # the last output
                match = re.search(pattern, self.text())
                if match:
                    return match
                break
            time.sleep(0.05)
        raise AssertionError(f"no output matching {pattern!r} within {timeout_s:g} s (exit {self.job.poll()}); "
                             f"output:\n{self.text()}")

    def type(self, keys: bytes) -> None:
        os.write(self.master, keys)

    def settings_now(self):
        return termios.tcgetattr(self._slave)

    def close(self) -> None:
        if self.job.poll() is None:
            for group in (self.pid, self.job.pid):
                try:
                    os.killpg(group, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            self.job.wait()
        os.close(self._slave)
        self._reader.join(timeout=2)
        os.close(self.master)


def test_e_key_engages_the_emergency_stop_and_the_run_goes_on(tmp_path):
    from geometry_msgs.msg import Twist
    from poulbot_msgs.msg import BehaviorStatus, ExperimentEvent

    from poulbot.tooling.qos import event_qos, state_qos

    launch = TerminalLaunch(closed_loop_launch(tmp_path / "estop.launch.yaml"), tmp_path / "runs")
    try:
        with ros_node("estop_key_watcher") as ros:
            commands: list[tuple[float, Twist]] = []
            statuses: list[BehaviorStatus] = []
            events: list[ExperimentEvent] = []
            ros.node.create_subscription(Twist, "poulbot1/cmd_vel",
                                         lambda m: commands.append((time.monotonic(), m)), state_qos(depth=100))
            ros.node.create_subscription(BehaviorStatus, "behavior/status", statuses.append, state_qos(depth=100))
            ros.node.create_subscription(ExperimentEvent, "experiment/events", events.append, event_qos())

            launch.wait_for(r"\[launch\] press e for the emergency stop, Ctrl-C to stop")
            # In cbreak mode, not echoing: the key itself does not show among the nodes' output.
            settings = launch.settings_now()
            assert not settings[3] & termios.ICANON and not settings[3] & termios.ECHO
            assert settings[3] & termios.ISIG  # Ctrl-C still interrupts
            assert not settings[0] & termios.IXON  # a Ctrl-S cannot hold the output (and so the nodes)

            ros.spin_until(lambda: commands and commands[-1][1].linear.x > 0.05, 60.0,
                           f"the robot leading (output:\n{launch.text()})")
            # The launcher's participant has found the service (its client is in the graph), as it will have
            # seconds into a real run: what is measured is the key press, not discovery.
            launcher = f"_poulbot_cli_{launch.pid}"

            def launcher_has_client():
                try:
                    clients = ros.node.get_client_names_and_types_by_node(launcher, "/")
                except Exception:  # noqa: BLE001 - the node is not discovered yet
                    return False
                return any(name == "/behavior/emergency_stop" for name, _ in clients)

            ros.spin_until(launcher_has_client, 30.0, "the launcher's emergency-stop client")
            # Every other byte (but the keys the terminal turns into signals) is no emergency stop.
            launch.type(bytes(b for b in range(256) if b not in SIGNAL_KEYS and b not in b"eE"))
            pressed_at = time.monotonic()
            launch.type(b"e")
            # Moving until the key: the zero that follows is the stop's.
            assert [c for t, c in commands if t <= pressed_at][-1].linear.x > 0.05
            ros.spin_until(lambda: any(t > pressed_at and c.linear.x == 0.0 and c.angular.z == 0.0
                                       for t, c in commands), 10.0, "cmd_vel at zero")
            zero_at = next(t for t, c in commands if t > pressed_at and c.linear.x == 0.0 and c.angular.z == 0.0)
            print(f"\nkey 'e' -> zero cmd_vel: {(zero_at - pressed_at) * 1000:.0f} ms")
            answer = launch.wait_for(r"emergency stop: (/\S*behavior/emergency_stop) engaged after (\d+) ms: "
                                     r"'emergency stop engaged: motors held'", 15.0)
            assert answer.group(1) == "/behavior/emergency_stop"
            print(f"key 'e' -> service answer printed by the launcher: {answer.group(2)} ms")
            assert re.search(r"Releasing is not offered here: it needs the token", launch.text())
            ros.spin_until(lambda: any(e.type == ExperimentEvent.TYPE_SAFETY_STOP and
                                       "emergency stop engaged" in e.description for e in events), 10.0,
                           "the safety_stop event")
            ros.spin_until(lambda: statuses and statuses[-1].safety_stop and
                           statuses[-1].safety_reason == "emergency stop", 10.0, "the status's safety reason")
            # Held: every command after the stop is zero, and the run goes on.
            stopped_at = time.monotonic()
            ros.spin_until(lambda: sum(t > stopped_at for t, _ in commands) >= 10, 20.0, "commands still coming")
            assert all(c.linear.x == 0.0 and c.angular.z == 0.0 for t, c in commands if t > stopped_at)
            assert launch.running() and "stopping:" not in launch.text()
            assert launch.text().count("emergency stop: engaging") == 1  # once, for the one e

        launch.type(b"\x03")  # Ctrl-C, through the terminal's line discipline
        assert launch.job.wait(timeout=30) == 0, launch.text()
        launch.wait_for(r"stopping: SIGINT")
        assert launch.settings_now() == launch.settings_before  # the terminal as it was
    finally:
        launch.close()


def test_the_terminal_is_given_back_while_suspended_and_on_sigterm(tmp_path):
    path = behavior_only_launch(tmp_path, "one")
    launch = TerminalLaunch(path, tmp_path / "runs")
    try:
        launch.wait_for(r"\[launch\] press e for the emergency stop, Ctrl-C to stop")
        cbreak = launch.settings_now()
        assert cbreak != launch.settings_before
        launch.type(b"\x1a")  # Ctrl-Z
        deadline = time.monotonic() + 20
        while launch.state() != "T":
            assert time.monotonic() < deadline, f"not suspended; output:\n{launch.text()}"
            time.sleep(0.05)
        assert launch.settings_now() == launch.settings_before  # a shell's prompt gets a sane terminal
        os.kill(launch.pid, signal.SIGCONT)  # `fg`: the launcher is still the foreground job
        deadline = time.monotonic() + 20
        while launch.settings_now() != cbreak:
            assert time.monotonic() < deadline, "cbreak mode not taken again after SIGCONT"
            time.sleep(0.05)
        assert launch.running() and "stopping:" not in launch.text()
        os.kill(launch.pid, signal.SIGTERM)
        assert launch.job.wait(timeout=30) == 0, launch.text()
        launch.wait_for(r"stopping: SIGTERM")
        assert launch.settings_now() == launch.settings_before
    finally:
        launch.close()


def test_without_a_terminal_there_is_no_key_handling(tmp_path):
    path = behavior_only_launch(tmp_path, "pipe")
    popen = subprocess.Popen([POULBOT, "launch", str(path), "--output-dir", str(tmp_path / "runs")],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             start_new_session=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    try:
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(iter(popen.stdout.readline, b"")), daemon=True)
        reader.start()
        deadline = time.monotonic() + 60
        # The hint would come right after the processes start, before any node's first line.
        while not any(b"experiment 'leadership_test'" in line for line in lines):
            assert time.monotonic() < deadline and popen.poll() is None, b"".join(lines).decode()
            time.sleep(0.05)
        os.killpg(popen.pid, signal.SIGINT)
        assert popen.wait(timeout=30) == 0
        reader.join(timeout=5)
        text = b"".join(lines).decode()
        assert "press e for the emergency stop" not in text and "emergency stop:" not in text, text
    finally:
        if popen.poll() is None:
            os.killpg(popen.pid, signal.SIGKILL)
            popen.wait()
