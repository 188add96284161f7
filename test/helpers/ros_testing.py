"""Helpers for tests that talk to other processes over DDS: an rclpy context of the test's own, waiting for a
condition while spinning (never sleeping and hoping), and node processes that are always cleaned up."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from contextlib import closing, contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HELPERS = Path(__file__).resolve().parent


class RosTestNode:
    __test__ = False

    """An rclpy node with its own context and executor, for the test process's side of a conversation."""

    def __init__(self, name: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout_s: float, what: str = "condition"):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            result = predicate()
            if result:
                return result
            self.executor.spin_once(timeout_sec=0.05)
        raise TimeoutError(f"timed out after {timeout_s:g} s waiting for {what}")

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def spin_until_stopped(node) -> None:
    """A peer process's main loop: spin `node` (in the default context) until Ctrl-C or SIGTERM, then destroy it
    and shut the context down."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def wait_for(predicate, timeout_s: float, what: str):
    """Poll `predicate` (no ROS spinning) until it returns something true, or raise TimeoutError naming `what`."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        result = predicate()
        if result:
            return result
        time.sleep(0.02)
    raise TimeoutError(f"timed out after {timeout_s:g} s waiting for {what}")


@contextmanager
def rclpy_context():
    """A fresh, initialised rclpy context for nodes built in the test process (their callbacks called directly);
    shut down on exit."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        context.try_shutdown()


def ros_node(name: str) -> closing[RosTestNode]:
    """A RosTestNode for a `with` block, closed on exit."""
    return closing(RosTestNode(name))


def venv_python() -> str:
    return sys.executable


@contextmanager
def process(args: list[str], log_path: Path | None = None, **kwargs):
    """Run `args` in its own process group; on exit, stop it (SIGINT, then SIGKILL) whatever happened."""
    log = open(log_path, "wb") if log_path else subprocess.DEVNULL
    popen = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                             env=dict(os.environ, PYTHONUNBUFFERED="1"), **kwargs)
    try:
        yield popen
    finally:
        if popen.poll() is None:
            os.killpg(popen.pid, signal.SIGINT)
            try:
                popen.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(popen.pid, signal.SIGKILL)
                popen.wait()
        if log_path:
            log.close()


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is dead for our purposes (its parent has not reaped it yet).
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False
