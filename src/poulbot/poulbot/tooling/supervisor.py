"""Runs the processes of a launch file: starts them, prefixes and forwards their output (and keeps it in the
run folder's logs/), reports at once a process that exits, restarts it or stops the graph as its `on_exit`
says, and stops everything cleanly on Ctrl-C, SIGTERM or the end of the run's duration: SIGINT to each
process group, then SIGTERM, then SIGKILL, so that nothing is left behind."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import IO

from poulbot.tooling.launch_file import LaunchFile, NodeSpec, command_for


def describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


@dataclass
class ManagedProcess:
    name: str
    nodes: list[NodeSpec]
    command: list[str]
    env: dict[str, str]
    log_path: Path
    popen: subprocess.Popen | None = None
    restarts: int = 0
    exit_codes: list[int] = field(default_factory=list)
    restart_at: float | None = None
    reader: threading.Thread | None = None

    @property
    def on_exit(self) -> str:
        return self.nodes[0].on_exit


class Supervisor:
    def __init__(self, launch: LaunchFile, run_dir: Path, out: IO[str] = sys.stdout):
        self.launch = launch
        self.run_dir = run_dir
        self.out = out
        self._print_lock = threading.Lock()
        self._stop_reason: str | None = None
        self.failed = False
        (run_dir / "logs").mkdir(parents=True, exist_ok=True)
        self.processes: list[ManagedProcess] = []
        for name, nodes in launch.processes().items():
            env = dict(os.environ, PYTHONUNBUFFERED="1", RCUTILS_LOGGING_BUFFERED_STREAM="1",
                       POULBOT_RUN_DIR=str(run_dir))
            for node in nodes:
                env.update(node.env)
            self.processes.append(ManagedProcess(
                name=name, nodes=nodes, command=command_for(nodes, run_dir / "params"), env=env,
                log_path=run_dir / "logs" / f"{name.replace('/', '.')}.log"))

    # -- output --------------------------------------------------------------------------------------------
    def say(self, text: str) -> None:
        with self._print_lock:
            self.out.write(f"[launch] {text}\n")
            self.out.flush()

    def _forward(self, process: ManagedProcess, stream: IO[bytes]) -> None:
        with open(process.log_path, "ab") as log:
            for line in iter(stream.readline, b""):
                log.write(line)
                log.flush()
                with self._print_lock:
                    self.out.write(f"[{process.name}] {line.decode(errors='replace').rstrip()}\n")
                    self.out.flush()
        stream.close()

    # -- life cycle ----------------------------------------------------------------------------------------
    def _start(self, process: ManagedProcess) -> None:
        # A session of its own: a terminal's Ctrl-C reaches only the launcher, which then stops each process
        # group in order, grandchildren included.
        process.popen = subprocess.Popen(process.command, env=process.env, stdin=subprocess.DEVNULL,
                                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                         start_new_session=True)
        process.reader = threading.Thread(target=self._forward, args=(process, process.popen.stdout), daemon=True)
        process.reader.start()
        self.say(f"{process.name}: started, pid {process.popen.pid}")

    def request_stop(self, reason: str) -> None:
        if self._stop_reason is None:
            self._stop_reason = reason

    def _signal_group(self, process: ManagedProcess, signum: int, leader_only: bool = False) -> None:
        if process.popen is None:
            return
        try:
            (os.kill if leader_only else os.killpg)(process.popen.pid, signum)
        except ProcessLookupError:
            pass

    def _stop_all(self) -> None:
        running = [p for p in self.processes if p.popen is not None and p.popen.poll() is None]
        deadline_int = time.monotonic() + self.launch.stop_timeout_s * 0.6
        deadline_term = time.monotonic() + self.launch.stop_timeout_s
        for process in running:
            self._signal_group(process, signal.SIGINT)
        for process in running:
            try:
                process.popen.wait(timeout=max(0.0, deadline_int - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.say(f"{process.name}: still running after SIGINT, sending SIGTERM")
                self._signal_group(process, signal.SIGTERM)
        for process in running:
            try:
                process.popen.wait(timeout=max(0.0, deadline_term - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.say(f"{process.name}: still running after SIGTERM, sending SIGKILL (its stacks follow)")
                self._signal_group(process, signal.SIGUSR1, leader_only=True)
                try:
                    process.popen.wait(timeout=0.3)
                except subprocess.TimeoutExpired:
                    pass
                self._signal_group(process, signal.SIGKILL)
                process.popen.wait()
        # Whatever the leaders left in their groups (a child that outlived its parent) goes too.
        for process in self.processes:
            self._signal_group(process, signal.SIGKILL)
        for process in running:
            code = process.popen.returncode
            process.exit_codes.append(code)
            self.say(f"{process.name}: stopped ({describe_exit(code)})")
        for process in self.processes:
            if process.reader is not None:
                process.reader.join(timeout=1.0)

    def _handle_exit(self, process: ManagedProcess, code: int, now: float) -> None:
        process.exit_codes.append(code)
        self.say(f"{process.name}: process died ({describe_exit(code)}); log: {process.log_path}")
        if process.reader is not None:
            process.reader.join(timeout=1.0)
        if process.on_exit == "restart" and process.restarts < process.nodes[0].max_restarts:
            process.restarts += 1
            delay = process.nodes[0].restart_delay_s * process.restarts
            self.say(f"{process.name}: restarting in {delay:.1f} s "
                     f"(restart {process.restarts} of {process.nodes[0].max_restarts})")
            process.restart_at = now + delay
            process.popen = None
        elif process.on_exit == "ignore":
            process.popen = None
        else:
            if process.on_exit == "restart":
                self.say(f"{process.name}: restarted {process.restarts} times already, giving up")
            self.failed = True
            self.request_stop(f"{process.name} died")
            process.popen = None

    def run(self) -> int:
        """Start everything, supervise until asked to stop, stop everything; 0 unless a process failed."""
        previous = {s: signal.signal(s, lambda signum, _f: self.request_stop(signal.Signals(signum).name))
                    for s in (signal.SIGINT, signal.SIGTERM)}
        started_at = time.monotonic()
        self.say(f"run '{self.launch.name}': {len(self.processes)} processes, outputs in {self.run_dir}")
        try:
            for process in self.processes:
                self._start(process)
            while self._stop_reason is None:
                now = time.monotonic()
                for process in self.processes:
                    if process.popen is not None and process.popen.poll() is not None:
                        self._handle_exit(process, process.popen.returncode, now)
                    elif process.popen is None and process.restart_at is not None and now >= process.restart_at:
                        process.restart_at = None
                        self._start(process)
                if all(p.popen is None and p.restart_at is None for p in self.processes):
                    self.request_stop("every process has exited")
                if self.launch.duration_s and now - started_at >= self.launch.duration_s:
                    self.request_stop(f"duration of {self.launch.duration_s:g} s reached")
                time.sleep(0.05)
            self.say(f"stopping: {self._stop_reason}")
        finally:
            self._stop_all()
            for signum, handler in previous.items():
                signal.signal(signum, handler)
        self._write_summary()
        return 1 if self.failed else 0

    def _write_summary(self) -> None:
        lines = [f"run: {self.launch.name}", f"launch file: {self.launch.path}",
                 f"finished: {datetime.now().isoformat(timespec='seconds')}", f"reason: {self._stop_reason}"]
        for process in self.processes:
            codes = ", ".join(describe_exit(c) for c in process.exit_codes) or "never exited"
            lines.append(f"process {process.name}: {codes}")
        (self.run_dir / "summary.txt").write_text("\n".join(lines) + "\n")
        self.say(f"summary: {self.run_dir / 'summary.txt'}")


def new_run_dir(launch: LaunchFile, base: str | os.PathLike | None = None) -> Path:
    base = Path(base if base is not None else launch.output_dir)
    stamp = datetime.now().strftime("%Y-%m-%dT%H-%M-%S")
    run_dir = base / f"{stamp}_{launch.name}"
    suffix = 1
    while run_dir.exists():
        suffix += 1
        run_dir = base / f"{stamp}_{launch.name}_{suffix}"
    run_dir.mkdir(parents=True)
    return run_dir.resolve()
