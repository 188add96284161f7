"""A private rclpy context for the command-line tools (`poulbot bag record|play`, `poulbot topic|node|param`):
their own context, so that nothing global is initialised, with no rclpy signal handlers (the tools install
their own, or take Ctrl-C as KeyboardInterrupt between two short spins), one node without parameter
services, and optionally a single-threaded executor. rclpy is imported inside, so that the core library
imports without ROS."""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # rclpy only for the checker: the library imports without ROS
    from rclpy.context import Context
    from rclpy.executors import Executor
    from rclpy.node import Node

EXECUTOR_SHUTDOWN_TIMEOUT_S = 1.0


@dataclass
class PrivateNode:
    context: Context
    node: Node
    executor: Executor | None = None

    def close(self) -> None:
        """Executor, node, then the context (always, even if one of the others failed)."""
        try:
            if self.executor is not None:
                self.executor.shutdown(timeout_sec=EXECUTOR_SHUTDOWN_TIMEOUT_S)
            self.node.destroy_node()
        finally:
            self.context.try_shutdown()


def private_node(name: str, with_executor: bool = True, enable_rosout: bool = True) -> PrivateNode:
    """A new context, initialised without signal handlers, with one node `name` (and its executor)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    # args=[]: a tool's own command line (e.g. `bag play --remap a:=b`) must not become global remap rules
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node(name, context=context, start_parameter_services=False, enable_rosout=enable_rosout)
    except BaseException:
        context.try_shutdown()
        raise
    executor: Executor | None = None
    if with_executor:
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
    return PrivateNode(context, node, executor)


def wait_for_all_acked(publishers, timeout_s: float) -> None:
    """Wait until reliable subscribers acknowledged everything each publisher sent, `timeout_s` in all."""
    import time

    from rclpy.duration import Duration

    from poulbot.tooling.stamps import seconds_to_ns

    deadline = time.monotonic() + timeout_s
    for publisher in publishers:
        remaining = max(0.0, deadline - time.monotonic())
        publisher.wait_for_all_acked(Duration(nanoseconds=seconds_to_ns(remaining)))
