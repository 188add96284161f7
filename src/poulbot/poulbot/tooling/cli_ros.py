"""The ros2 CLI's introspection verbs for `poulbot`: topic, node, param and interface, with ros2's names, options
and output (the ros2 CLI itself is not installable here, PLATFORM.md). Each verb group lives in its own module;
this one registers them and gives them the same error and Ctrl-C handling:
- a name that is not in the graph, or a bad type or value: one line naming it and what to run, status 1;
- Ctrl-C (or SIGTERM) during echo, hz or pub: a clean stop with status 0."""
from __future__ import annotations

import os
import sys


def add_verbs(verbs) -> None:
    """The verbs on `verbs` (cli.LazyVerbs); interface and service import their modules (YAML, the interface
    index) only when chosen, so that `poulbot node list` starts fast."""
    from poulbot.tooling import cli_node_param, cli_topic, daemon

    cli_topic.add_verbs(verbs, guarded)
    cli_node_param.add_verbs(verbs, guarded)
    verbs.add_module_verb("interface", "message, service and action definitions (like `ros2 interface`)",
                          lambda lazy: _module("cli_interface").add_verbs(lazy, guarded))
    verbs.add_module_verb("service", "list and call services (like `ros2 service`)",
                          lambda lazy: _module("cli_service").add_verbs(lazy, guarded))
    daemon.add_verbs(verbs)


AS_THE_DAEMON_SEES_IT = ("as the graph daemon sees it (or, with --no-daemon, once discovery has settled, at most "
                         "--spin-time)")


def add_verb_group(verbs, name: str, help_text: str, description: str):
    """A verb with verbs of its own (`topic`, `node` ...): the action to add them to (one is required)."""
    parser = verbs.add_parser(name, help=help_text, description=description)
    group = parser.add_subparsers(dest=f"{name}_verb", metavar="VERB")
    group.required = True
    return group


def add_verb(group, run, name: str, handler, help_text: str, description: str | None = None):
    """Verb `name` ('topic hz') of `group`, its handler wrapped by `run` (guarded) under that name; a description
    with line breaks keeps them."""
    import argparse

    formatter = argparse.RawDescriptionHelpFormatter if description and "\n" in description else argparse.HelpFormatter
    parser = group.add_parser(name.split()[-1], help=help_text, description=description, formatter_class=formatter)
    parser.set_defaults(handler=run(handler, name))
    return parser


def add_listing_options(parser, noun: str, hidden_flags: tuple[str, ...] = ()) -> None:
    """A listing's -c/--count-NOUN, its hidden ones' option (--include-hidden-NOUN unless `hidden_flags`), and
    the daemon's and discovery's options."""
    from poulbot.tooling.ros_graph import add_spin_time_argument

    parser.add_argument("-c", f"--count-{noun}", action="store_true", help=f"only print how many {noun} there are")
    parser.add_argument(*(hidden_flags or (f"--include-hidden-{noun}",)), action="store_true",
                        help=f"also hidden {noun} (with a name token starting with '_')")
    add_spin_time_argument(parser, daemon=True)


def print_names(names, count_only: bool) -> int:
    """A listing as ros2 prints it: one name a line, or with -c only how many."""
    for line in [str(len(names))] if count_only else names:
        print(line)
    return 0


def _module(name: str):
    import importlib

    return importlib.import_module(f"poulbot.tooling.{name}")


def guarded(handler, name: str):
    """The handler, with its expected failures turned into a message and an exit status."""

    def run(args) -> int:
        from poulbot.tooling.ros_graph import GraphError, terminate_as_interrupt

        try:
            with terminate_as_interrupt():
                return handler(args)
        except KeyboardInterrupt:
            return 0
        except GraphError as error:
            print(f"poulbot {name}: {error}", file=sys.stderr)
            return 1
        except BrokenPipeError:
            # The reader went away (e.g. `| head`): stop quietly, without a second error when stdout is flushed.
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            return 0
        except Exception as error:
            from poulbot.tooling.message_yaml import MessageYamlError  # imported only for this: it loads YAML

            if not isinstance(error, MessageYamlError):
                raise
            print(f"poulbot {name}: {error}", file=sys.stderr)
            return 1

    return run
