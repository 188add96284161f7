"""How every PoulBot node runs as a process: init, build the node, spin, and stop cleanly on Ctrl-C or
SIGTERM. A node that cannot start (a bad parameter, a missing file) says why and exits with code 2; one that
fails while running exits with code 1, so that `poulbot launch` can report it. An exception in a callback does
not stop the node (it is counted, see `guarded_executor_class`); a node that must end raises SystemExit(code)."""
from __future__ import annotations

import faulthandler
import signal
import sys
import time
import traceback
from typing import Callable, Sequence

from poulbot.tooling.exit_watchdog import arm_exit_watchdog

EXIT_OK = 0
EXIT_RUNTIME_ERROR = 1
EXIT_CONFIGURATION_ERROR = 2
# How long the middleware's teardown may take once the nodes are closed (`poulbot launch` sends SIGTERM 2.4 s
# after SIGINT by default).
TEARDOWN_LIMIT_S = 1.5
# How long an exception may precede the context's shutdown and still be taken for a stop signal's.
STOP_SETTLE_S = 0.5


def _context_shuts_down(rclpy, within_s: float) -> bool:
    deadline = time.monotonic() + within_s
    while rclpy.ok():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def guarded_executor_class():
    """rclpy's SingleThreadedExecutor, except that an exception raised by a callback is reported to its node's
    health (logged once per kind, counted in /diagnostics) and the executor goes on: one bad message never stops
    a node. Stop requests (KeyboardInterrupt, ExternalShutdownException) and a shut-down context still end it."""
    from rclpy.executors import (
        ConditionReachedException,
        ExternalShutdownException,
        ShutdownException,
        SingleThreadedExecutor,
        TimeoutException,
    )

    from poulbot.tooling.node_health import health_of

    class GuardedExecutor(SingleThreadedExecutor):
        def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False) -> None:
            entity: object
            try:
                handler, entity, node = self.wait_for_ready_callbacks(timeout_sec, None, wait_condition)
            except (ShutdownException, TimeoutException, ConditionReachedException):
                return
            try:
                handler()
                if handler.exception() is not None:
                    raise handler.exception()
                handler.result()
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception as error:  # noqa: BLE001 - reported to the node's health, then the node goes on
                if not self.context.ok() or node is None:
                    raise
                health_of(node).callback_failed(_callback_name(entity), error)

    return GuardedExecutor


def _callback_name(entity) -> str:
    """'subscription leds', 'service behavior/set_behavior', 'timer', ... for the log and /diagnostics."""
    for kind, attribute in (("subscription", "topic_name"), ("service", "srv_name"), ("client", "srv_name")):
        name = getattr(entity, attribute, None)
        if name:
            return f"{kind} {name}"
    callback = getattr(entity, "callback", None)
    return f"{type(entity).__name__.lower()} {getattr(callback, '__qualname__', '')}".strip()


def run_nodes(factories: Sequence[Callable[[], object]], args: Sequence[str] | None = None) -> int:
    """Build the nodes (each factory returns an rclpy Node) and spin them in one executor until shutdown."""
    import rclpy

    from poulbot.tooling.ros_params import ParameterError, check_params_files_in_arguments

    # SIGUSR1 prints every thread's stack: `poulbot launch` asks for it before it kills a process that ignored
    # SIGINT and SIGTERM, so that the log says where the process was stuck.
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    argv = list(args) if args is not None else list(sys.argv)
    try:  # before rcl reads them: its parse error is a traceback that names neither the line nor the key
        check_params_files_in_arguments(argv)
    except ParameterError as error:
        print(f"[FATAL] cannot start: {error}", file=sys.stderr, flush=True)
        return EXIT_CONFIGURATION_ERROR
    rclpy.init(args=argv)
    run = _NodeRun()
    try:
        run.spin(factories)
    finally:
        run.tear_down()
    return run.code


class _NodeRun:
    """The nodes of one process, their executor and the exit code the run ends with."""

    def __init__(self):
        self.nodes: list = []
        self.executor = None
        self.code = EXIT_OK

    def spin(self, factories: Sequence[Callable[[], object]]) -> None:
        """Build the nodes and spin them; a stop asked for (Ctrl-C, SIGTERM, SystemExit) ends it quietly, a
        configuration error or an unexpected exception with its exit code."""
        import rclpy
        from rclpy.executors import ExternalShutdownException

        from poulbot.tooling.ros_params import ParameterError

        try:
            try:
                for factory in factories:
                    self.nodes.append(factory())
            except (ParameterError, FileNotFoundError, ValueError) as error:
                print(f"[FATAL] cannot start: {error}", file=sys.stderr, flush=True)
                self.code = EXIT_CONFIGURATION_ERROR
            else:
                self.executor = guarded_executor_class()()
                for node in self.nodes:
                    self.executor.add_node(node)
                self.executor.spin()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except SystemExit as wanted:  # a node ends the process on purpose (a file source at its end, unreadable)
            self.code = wanted.code if isinstance(wanted.code, int) else EXIT_RUNTIME_ERROR
        except Exception:  # noqa: BLE001 - reported, then the process fails visibly
            # A signal shuts the context down while the executor may be between two waits: rclpy then raises
            # RCLError ("context is not valid") rather than ExternalShutdownException. Or the signal's
            # KeyboardInterrupt lands inside pybind11's conversion of a message just taken, which reports it as a
            # RuntimeError, a moment before rclpy's signal thread shuts the context down. Both are requested stops.
            if not _context_shuts_down(rclpy, STOP_SETTLE_S):
                traceback.print_exc()
                self.code = EXIT_RUNTIME_ERROR

    def tear_down(self) -> None:
        """Close the nodes (they save what they hold), then the middleware under the exit watchdog."""
        import rclpy

        for node in reversed(self.nodes):
            close = getattr(node, "close", None)
            try:
                if callable(close):
                    close()
            except Exception:  # noqa: BLE001 - shutting down anyway
                traceback.print_exc()
        # Everything is saved; what is left is the middleware's teardown, which now and then blocks for good.
        sys.stdout.flush()
        sys.stderr.flush()
        arm_exit_watchdog(TEARDOWN_LIMIT_S, self.code)
        if self.executor is not None:  # now, while the context is valid: its garbage collection after it prints errors
            try:
                self.executor.shutdown(timeout_sec=0.0)
            except Exception:  # noqa: BLE001 - shutting down anyway
                pass
        for node in reversed(self.nodes):
            try:
                node.destroy_node()
            except Exception:  # noqa: BLE001 - shutting down anyway
                traceback.print_exc()
        rclpy.try_shutdown()


def main_for(node_class) -> Callable[[], None]:
    """A console-script entry point that runs one node class alone."""

    def main(args: Sequence[str] | None = None) -> None:
        sys.exit(run_nodes([node_class], args))

    return main
