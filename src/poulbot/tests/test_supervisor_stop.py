"""The launch supervisor's stop sequence: SIGINT to every process group, SIGTERM to those still running after
60 % of stop_timeout_s, then SIGKILL (after SIGUSR1 for their stacks) to those still running at stop_timeout_s;
each step said, each process stopped by the signal it did not ignore."""
from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

from poulbot.tooling.launch_file import LaunchFile
from poulbot.tooling.supervisor import ManagedProcess, Supervisor

WAIT = "import signal, sys, time\n{ignore}print('ready', flush=True)\nwhile True: time.sleep(0.05)\n"


def _started(name: str, ignored: tuple[str, ...], log: Path) -> ManagedProcess:
    ignore = "".join(f"signal.signal(signal.{s}, signal.SIG_IGN)\n" for s in ignored)
    process = ManagedProcess(name, [], [sys.executable, "-c", WAIT.format(ignore=ignore)], {}, log)
    process.popen = subprocess.Popen(process.command, start_new_session=True, stdout=subprocess.PIPE)
    assert process.popen.stdout is not None and process.popen.stdout.readline() == b"ready\n"
    return process


def test_each_process_is_stopped_by_the_first_signal_it_does_not_ignore(tmp_path):
    out = io.StringIO()
    supervisor = Supervisor(LaunchFile(tmp_path / "x.yaml", "x", [], stop_timeout_s=1.0), tmp_path, out=out,
                            keys_fd=None)
    supervisor.processes = [_started("polite", (), tmp_path / "a.log"),
                            _started("deaf_to_int", ("SIGINT",), tmp_path / "b.log"),
                            _started("stubborn", ("SIGINT", "SIGTERM", "SIGUSR1"), tmp_path / "c.log")]
    supervisor._stop_all()
    codes = {p.name: p.popen.returncode for p in supervisor.processes if p.popen is not None}
    assert codes == {"polite": -2, "deaf_to_int": -15, "stubborn": -9}
    said = out.getvalue()
    assert "polite: still running" not in said
    assert "deaf_to_int: still running after SIGINT, sending SIGTERM" in said
    assert "deaf_to_int: still running after SIGTERM" not in said
    assert "stubborn: still running after SIGTERM, sending SIGKILL" in said
