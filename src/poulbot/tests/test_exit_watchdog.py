"""The exit watchdog ends a process stuck in C code holding the GIL, with the exit code it was given, and says
where it was stuck; a process that ends on its own keeps its own exit code."""
import subprocess
import sys
import time

import pytest

from poulbot.tooling.exit_watchdog import arm_exit_watchdog

# A catastrophic regular expression: the match runs in C, holding the GIL, for far longer than any test.
STUCK = "import re; re.match(r'(a+)+$', 'a' * 40 + 'b')"


def run(code: str, timeout_s: float = 60.0) -> tuple[subprocess.CompletedProcess, float]:
    started = time.monotonic()
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout_s)
    return done, time.monotonic() - started


def test_a_process_stuck_holding_the_gil_ends_with_the_given_code_and_its_stack():
    done, elapsed = run("from poulbot.tooling.exit_watchdog import arm_exit_watchdog\n"
                        "assert arm_exit_watchdog(0.5, 7)\n" + STUCK + "\nprint('the match ended')")
    assert done.returncode == 7, done.stderr
    assert "the match ended" not in done.stdout
    assert "in match" in done.stderr  # faulthandler's dump of the stuck thread
    assert elapsed < 30.0


def test_zero_is_kept_as_the_exit_code():
    done, _ = run("from poulbot.tooling.exit_watchdog import arm_exit_watchdog\n"
                  "arm_exit_watchdog(0.3, 0)\n" + STUCK)
    assert done.returncode == 0, done.stderr


def test_a_process_that_ends_in_time_keeps_its_own_exit_code():
    done, elapsed = run("import sys\nfrom poulbot.tooling.exit_watchdog import arm_exit_watchdog\n"
                        "arm_exit_watchdog(20.0, 0)\nsys.exit(4)")
    assert done.returncode == 4
    assert "Timeout" not in done.stderr
    assert elapsed < 20.0


def test_a_limit_that_is_not_positive_is_refused():
    with pytest.raises(ValueError, match="must be positive"):
        arm_exit_watchdog(0.0, 0)
