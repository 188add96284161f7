"""Test-session isolation for DDS, for every test folder (pytest reads this file first).

Each pytest session gets a ROS domain of its own and stays on localhost, with the project's Fast DDS profile
(large shared-memory segment, fast discovery), so that parallel runs and other graphs on the machine never
cross. Set before anything imports rclpy; the node processes that tests start inherit it."""
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parent


def _free_domain_id() -> int:
    # 1..101 are valid Fast DDS domains on Linux; derive one from the pid so concurrent sessions differ.
    if os.environ.get("POULBOT_TEST_DOMAIN_ID"):
        return int(os.environ["POULBOT_TEST_DOMAIN_ID"])
    return 1 + os.getpid() % 101


os.environ["ROS_DOMAIN_ID"] = str(_free_domain_id())
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(ROOT / "config" / "fastdds.xml")
os.environ.setdefault("MUJOCO_GL", "egl")
# The tests' simulator is the scenario files' own (a preset exported in the shell must not change it).
os.environ.pop("POULBOT_SIM_PRESET", None)

# A test run started as a background job of a non-interactive shell (`cmd &`) inherits SIGINT ignored, and so
# would every process the tests start: their Ctrl-C tests would then wait forever. Give them the default Ctrl-C
# (a handler in this process becomes the default disposition in the children, across exec).
import signal  # noqa: E402

if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# The fuzz suites (Hypothesis): a short deterministic smoke run in `make test`, and the full run of
# `make fuzz` (POULBOT_FUZZ_EXAMPLES=10000, random seeds). No deadline: a loaded machine is slow, not wrong.
try:
    from hypothesis import HealthCheck, settings as _hypothesis_settings
except ImportError:  # the venv is older than requirements.txt: the fuzz tests say so when they import hypothesis
    pass
else:
    _fuzz_examples = int(os.environ.get("POULBOT_FUZZ_EXAMPLES", "200"))
    _hypothesis_settings.register_profile(
        "poulbot", max_examples=_fuzz_examples, deadline=None, derandomize="POULBOT_FUZZ_EXAMPLES" not in os.environ,
        database=None, print_blob=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])
    _hypothesis_settings.load_profile("poulbot")


def pytest_sessionfinish(session, exitstatus):
    """The graph daemon that this session's `poulbot` commands started (one per domain) goes with the session."""
    import subprocess
    import sys

    poulbot = Path(sys.executable).parent / "poulbot"
    if poulbot.exists():
        subprocess.run([str(poulbot), "daemon", "stop"], capture_output=True, timeout=60)
