"""Runs the processes of a launch file: starts them, prefixes and forwards their output (and keeps it in the
run folder's logs/), reports at once a process that exits, restarts it or stops the graph as its `on_exit`
says, and stops everything cleanly on Ctrl-C, SIGTERM or the end of the run's duration: SIGINT to each
process group, then SIGTERM, then SIGKILL, so that nothing is left behind.

When its standard input is the terminal it runs in the foreground of, `e` engages the emergency stop of every
behaviour node of the graph (cli_service.EmergencyStopper), without stopping the run; releasing it is not offered
there (it needs the token). The terminal is put in cbreak mode (keys arrive one by one, not echoed; Ctrl-C and
Ctrl-Z still act; no Ctrl-S flow control) and given back as it was on exit, on SIGINT/SIGTERM and while
suspended."""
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
from types import FrameType
from typing import IO, TYPE_CHECKING, Any, Callable

from poulbot.tooling.launch_file import LaunchFile, NodeSpec, command_for

if TYPE_CHECKING:
    from poulbot.tooling.cli_service import EmergencyStopper

EMERGENCY_STOP_KEYS = (b"e", b"E")
KEY_HINT = "press e for the emergency stop, Ctrl-C to stop"
HINT_REPEAT_S = 5.0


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


class TerminalKeys:
    """Key presses from a terminal, one by one, in a thread of its own: `on_key(byte)` for each. Does nothing
    (active is False) unless `fd` is a terminal whose foreground process group is ours (a background job
    reading or setting it would be stopped by SIGTTIN/SIGTTOU)."""

    def __init__(self, fd: int, on_key):
        self.fd = fd
        self.on_key = on_key
        self.active = False
        self._saved: list[Any] | None = None  # termios attributes to restore
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._previous_tstp: Callable[[int, FrameType | None], Any] | int | None = None

    def _in_foreground(self) -> bool:
        try:
            return os.isatty(self.fd) and os.tcgetpgrp(self.fd) == os.getpgrp()
        except OSError:
            return False

    def start(self) -> bool:
        import termios

        if not self._in_foreground():
            return False
        try:
            self._saved = termios.tcgetattr(self.fd)
            self._cbreak()
        except (termios.error, OSError):
            return False
        self.active = True
        # Ctrl-Z: give the terminal back as it was while suspended, and take it again on `fg`.
        if threading.current_thread() is threading.main_thread():
            self._previous_tstp = signal.signal(signal.SIGTSTP, self._on_suspend)
        self._thread = threading.Thread(target=self._read, name="terminal-keys", daemon=True)
        self._thread.start()
        return True

    def _on_suspend(self, signum, frame) -> None:
        self.restore()
        signal.signal(signal.SIGTSTP, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGTSTP)
        # Running again (fg or bg): cbreak again only in the foreground.
        signal.signal(signal.SIGTSTP, self._on_suspend)
        if self.active and self._in_foreground():
            import termios

            try:
                self._cbreak()
            except (termios.error, OSError):
                pass

    def _cbreak(self) -> None:
        import termios
        import tty

        tty.setcbreak(self.fd, termios.TCSANOW)
        # Without flow control: a Ctrl-S would hold the terminal's output, then the launcher's forwarding of
        # the nodes' output, then the nodes themselves as their pipes fill.
        attributes = termios.tcgetattr(self.fd)
        attributes[0] &= ~termios.IXON
        termios.tcsetattr(self.fd, termios.TCSANOW, attributes)

    def _read(self) -> None:
        import select

        while not self._stop.is_set():
            try:
                readable, _, _ = select.select([self.fd], [], [], 0.2)
                if not readable or not self._in_foreground():
                    continue
                data = os.read(self.fd, 64)
            except OSError:
                return
            if not data:  # the terminal hung up
                return
            for byte in data:
                self.on_key(bytes([byte]))

    def restore(self) -> None:
        """The terminal's settings as they were before start()."""
        if self._saved is None:
            return
        import termios

        try:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
        except (termios.error, OSError):
            pass

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self.restore()
        if self._previous_tstp is not None:
            signal.signal(signal.SIGTSTP, self._previous_tstp)
            self._previous_tstp = None
        self.active = False


class Supervisor:
    def __init__(self, launch: LaunchFile, run_dir: Path, out: IO[str] = sys.stdout, keys_fd: int | None = 0):
        """`keys_fd`: the terminal to read keys from (standard input by default; None: no keys)."""
        self.launch = launch
        self.keys_fd = keys_fd
        self._keys: TerminalKeys | None = None
        self._stopper: EmergencyStopper | None = None
        self._hint_at = -float("inf")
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

    # -- keys ----------------------------------------------------------------------------------------------
    def _start_keys(self) -> None:
        if self.keys_fd is None:
            return
        keys = TerminalKeys(self.keys_fd, self._on_key)
        if not keys.start():
            return
        from poulbot.tooling.cli_service import EmergencyStopper

        self._keys = keys
        # Its own DDS participant from the start, so that the services are discovered before the key is pressed.
        self._stopper = EmergencyStopper(self.say).start()
        self._hint_at = time.monotonic()
        self.say(KEY_HINT)

    def _on_key(self, key: bytes) -> None:
        if key in EMERGENCY_STOP_KEYS:
            if self._stopper is not None:  # keys are read only while the stopper is up
                self._stopper.press()
        elif key not in (b"\n", b"\r", b" ") and time.monotonic() - self._hint_at > HINT_REPEAT_S:
            # Any other key shows the hint again, once for a burst (a cat on the keyboard, a paste).
            self._hint_at = time.monotonic()
            self.say(KEY_HINT)

    def _stop_keys(self) -> None:
        if self._keys is not None:
            self._keys.close()
            self._keys = None

    def _stop_stopper(self) -> None:
        if self._stopper is not None:
            self._stopper.close()
            self._stopper = None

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

    @staticmethod
    def _wait_then(running, deadline_s: float, then) -> None:
        """Wait for each (process, popen) until the monotonic time deadline_s; `then(process, popen)` for each
        one still running by then."""
        for process, popen in running:
            try:
                popen.wait(timeout=max(0.0, deadline_s - time.monotonic()))
            except subprocess.TimeoutExpired:
                then(process, popen)

    def _terminate(self, process, _popen) -> None:
        self.say(f"{process.name}: still running after SIGINT, sending SIGTERM")
        self._signal_group(process, signal.SIGTERM)

    def _kill(self, process, popen) -> None:
        self.say(f"{process.name}: still running after SIGTERM, sending SIGKILL (its stacks follow)")
        self._signal_group(process, signal.SIGUSR1, leader_only=True)
        try:
            popen.wait(timeout=0.3)
        except subprocess.TimeoutExpired:
            pass
        self._signal_group(process, signal.SIGKILL)
        popen.wait()

    def _stop_all(self) -> None:
        running = [(p, p.popen) for p in self.processes if p.popen is not None and p.popen.poll() is None]
        deadline_int = time.monotonic() + self.launch.stop_timeout_s * 0.6
        deadline_term = time.monotonic() + self.launch.stop_timeout_s
        for process, _popen in running:
            self._signal_group(process, signal.SIGINT)
        self._wait_then(running, deadline_int, self._terminate)
        self._wait_then(running, deadline_term, self._kill)
        # Whatever the leaders left in their groups (a child that outlived its parent) goes too.
        for process in self.processes:
            self._signal_group(process, signal.SIGKILL)
        for process, popen in running:
            code = popen.returncode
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
            self._start_keys()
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
            self._stop_keys()  # the terminal as it was, before anything else can fail
            self._stop_all()
            self._stop_stopper()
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
