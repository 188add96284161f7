"""The real `poulbot` command of the venv, run from tests as a user would: one command, or several at once."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

POULBOT = str(Path(sys.executable).parent / "poulbot")
SPIN = ["--spin-time", "30"]  # a loaded machine can take seconds to discover; the commands stop waiting sooner


def poulbot(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([POULBOT, *args], capture_output=True, text=True, timeout=timeout)


def poulbot_together(*commands: tuple[str, ...], timeout: float = 60) -> list[subprocess.CompletedProcess]:
    """Several `poulbot` commands run at the same time (each one waits for discovery on its own)."""
    running = [subprocess.Popen([POULBOT, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
               for args in commands]
    results = []
    try:
        for args, popen in zip(commands, running):
            stdout, stderr = popen.communicate(timeout=timeout)
            results.append(subprocess.CompletedProcess(args, popen.returncode, stdout, stderr))
    finally:
        for popen in running:  # none outlives the test, even when one timed out
            if popen.poll() is None:
                popen.kill()
                popen.communicate()
    return results
