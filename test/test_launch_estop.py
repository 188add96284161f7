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
# Becomes the leader of a new session, opens the pty's slave (which thereby becomes its controlling terminal,
# with this process group in the foreground, as a shell would arrange) and runs the command on it.
ON_TERMINAL = ("import os, sys\n"
               "fd = os.open(sys.argv[1], os.O_RDWR)\n"
               "for target in (0, 1, 2): os.dup2(fd, target)\n"
               "os.close(fd)\n"
               "os.execv(sys.argv[2], sys.argv[2:])\n")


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


class TerminalLaunch:
    """`poulbot launch FILE` on the slave side of a pty, its output read from the master as it comes."""

    def __init__(self, launch_file: Path, output_dir: Path):
        self.master, slave = os.openpty()
        self.slave_name = os.ttyname(slave)
        self.settings_before = termios.tcgetattr(slave)
        self._slave = slave  # kept open: the terminal's settings stay readable after the launcher exits
        self.popen = subprocess.Popen(
            [sys.executable, "-c", ON_TERMINAL, self.slave_name, POULBOT, "launch", str(launch_file),
             "--output-dir", str(output_dir)],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
        self.output = ""
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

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
            if self.popen.poll() is not None:
                time.sleep(0.2)  # the last output
                match = re.search(pattern, self.text())
                if match:
                    return match
                break
            time.sleep(0.05)
        raise AssertionError(f"no output matching {pattern!r} within {timeout_s:g} s (exit {self.popen.poll()}); "
                             f"output:\n{self.text()}")

    def type(self, keys: bytes) -> None:
        os.write(self.master, keys)

    def settings_now(self):
        return termios.tcgetattr(self._slave)

    def close(self) -> None:
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, signal.SIGKILL)
            self.popen.wait()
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

            ros.spin_until(lambda: commands and commands[-1][1].linear.x > 0.05, 60.0,
                           f"the robot leading (output:\n{launch.text()})")
            # Another key only shows the hint again.
            launch.type(b"x")
            launch.wait_for(r"press e for the emergency stop.*\n(.|\n)*press e for the emergency stop", 10.0)
            # The launcher's participant has found the service (its client is in the graph), as it will have
            # seconds into a real run: what is measured is the key press, not discovery.
            launcher = f"_poulbot_cli_{launch.popen.pid}"

            def launcher_has_client():
                try:
                    clients = ros.node.get_client_names_and_types_by_node(launcher, "/")
                except Exception:  # noqa: BLE001 - the node is not discovered yet
                    return False
                return any(name == "/behavior/emergency_stop" for name, _ in clients)

            ros.spin_until(launcher_has_client, 30.0, "the launcher's emergency-stop client")
            pressed_at = time.monotonic()
            launch.type(b"e")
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
            assert launch.popen.poll() is None
            assert "stopping:" not in launch.text()

        launch.type(b"\x03")  # Ctrl-C, through the terminal's line discipline
        assert launch.popen.wait(timeout=30) == 0, launch.text()
        launch.wait_for(r"stopping: SIGINT")
        assert launch.settings_now() == launch.settings_before  # the terminal as it was
    finally:
        launch.close()


def test_without_a_terminal_there_is_no_key_handling(tmp_path):
    nodes = [{"name": "behavior", "package": "poulbot_behavior", "executable": "behavior",
              "parameters": [{"experiment": "leadership_test"}]}]
    path = tmp_path / "pipe.launch.yaml"
    path.write_text(yaml.safe_dump({"launch": {"name": "pipe", "duration_s": 0}, "nodes": nodes}))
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
