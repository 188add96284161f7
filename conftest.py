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

# A test run started as a background job of a non-interactive shell (`cmd &`) inherits SIGINT ignored, and so
# would every process the tests start: their Ctrl-C tests would then wait forever. Give them the default Ctrl-C
# (a handler in this process becomes the default disposition in the children, across exec).
import signal  # noqa: E402

if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
