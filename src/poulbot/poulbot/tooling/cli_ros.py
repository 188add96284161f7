"""The ros2 CLI's introspection verbs for `poulbot`: topic, node, param and interface, with ros2's names, options
and output (the ros2 CLI itself is not installable here, PLATFORM.md). Each verb group lives in its own module;
this one registers them and gives them the same error and Ctrl-C handling:
- a name that is not in the graph, or a bad type or value: one line naming it and what to run, status 1;
- Ctrl-C (or SIGTERM) during echo, hz or pub: a clean stop with status 0."""
from __future__ import annotations

import os
import sys


def add_verbs(verbs) -> None:
    from poulbot.tooling import cli_interface, cli_node_param, cli_topic, daemon

    cli_topic.add_verbs(verbs, guarded)
    cli_node_param.add_verbs(verbs, guarded)
    cli_interface.add_verbs(verbs, guarded)
    daemon.add_verbs(verbs)


def guarded(handler, name: str):
    """The handler, with its expected failures turned into a message and an exit status."""

    def run(args) -> int:
        from poulbot.tooling.message_yaml import MessageYamlError
        from poulbot.tooling.ros_graph import GraphError, terminate_as_interrupt

        try:
            with terminate_as_interrupt():
                return handler(args)
        except KeyboardInterrupt:
            return 0
        except (GraphError, MessageYamlError) as error:
            print(f"poulbot {name}: {error}", file=sys.stderr)
            return 1
        except BrokenPipeError:
            # The reader went away (e.g. `| head`): stop quietly, without a second error when stdout is flushed.
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            return 0

    return run
