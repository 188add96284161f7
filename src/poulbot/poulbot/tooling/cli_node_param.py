"""`poulbot node list|info` and `poulbot param list|get|set|describe|dump|load`: the ros2 CLI's node and
parameter verbs, over the graph API and each node's parameter services."""
from __future__ import annotations

import argparse
import re
import sys

from poulbot.tooling.cli_ros import AS_THE_DAEMON_SEES_IT, add_listing_options, add_verb, add_verb_group, print_names
from poulbot.tooling.ros_graph import GraphError, add_spin_time_argument, graph_session, node_name

# ------------------------------------------------------------------------------------------------------ node


def cmd_node_list(args: argparse.Namespace) -> int:
    from poulbot.tooling.daemon import graph_answer

    return print_names(graph_answer(args, "node_names", include_hidden=args.all), args.count_nodes)


def cmd_node_info(args: argparse.Namespace) -> int:
    from poulbot.tooling.daemon import graph_answer

    fq = node_name(args.node_name)
    sections = graph_answer(args, "node_interfaces", fq=fq, include_hidden=args.include_hidden)
    if sections is None:
        raise GraphError(f"node '{fq}' not found within {args.spin_time:g} s; see `poulbot node list` (or wait "
                         f"longer with --spin-time)")
    print(fq)
    for label, items in sections:
        print(f"  {label}:")
        if not items:
            print()
        for item_name, types in items:
            print(f"    {item_name}: {', '.join(types)}")
    return 0


# ----------------------------------------------------------------------------------------------------- param

PARAMETER_TYPE_NAMES = {
    0: "not set", 1: "boolean", 2: "integer", 3: "double", 4: "string", 5: "byte array", 6: "boolean array",
    7: "integer array", 8: "double array", 9: "string array",
}
# `ros2 param get`'s wording, per type.
GET_LABELS = {
    1: "Boolean value is", 2: "Integer value is", 3: "Double value is", 4: "String value is",
    5: "Byte values are", 6: "Boolean values are", 7: "Integer values are", 8: "Double values are",
    9: "String values are",
}


class ParameterSession:
    """The parameter services of one remote node, called synchronously with a timeout."""

    def __init__(self, graph, node_name: str):
        from rclpy.parameter_client import AsyncParameterClient

        self.graph = graph
        self.fq = graph.wait_for_node(node_name)
        self.client = AsyncParameterClient(graph.node, self.fq)
        if not graph.wait_for(self.client.services_are_ready, timeout_s=max(graph.remaining_s(), 1.0)):
            raise GraphError(f"node '{self.fq}' offers no parameter services (or they were not discovered within "
                             f"{graph.spin_time_s:g} s; try a longer --spin-time)")

    def call(self, future, what: str):
        self.graph.executor.spin_until_future_complete(future, timeout_sec=max(self.graph.spin_time_s, 2.0))
        if not future.done():
            raise GraphError(f"node '{self.fq}' did not answer the {what} request within "
                             f"{max(self.graph.spin_time_s, 2.0):g} s")
        return future.result()

    def names(self, prefixes=()) -> list[str]:
        return sorted(self.call(self.client.list_parameters(list(prefixes)), "list_parameters").result.names)

    def values(self, names: list[str]) -> list:
        return list(self.call(self.client.get_parameters(names), "get_parameters").values)

    def types(self, names: list[str]) -> list[int]:
        return list(self.call(self.client.get_parameter_types(names), "get_parameter_types").types)

    def describe(self, names: list[str]) -> list:
        return list(self.call(self.client.describe_parameters(names), "describe_parameters").descriptors)

    def set(self, parameters) -> list:
        return list(self.call(self.client.set_parameters(parameters), "set_parameters").results)

    def require(self, name: str) -> int:
        kinds = self.types([name])
        kind = kinds[0] if kinds else 0
        if kind == 0:
            raise GraphError(f"node '{self.fq}' has no parameter '{name}'; see `poulbot param list {self.fq}`")
        return kind


def _value_text(value) -> str:
    from rclpy.parameter import parameter_value_to_python

    python_value = parameter_value_to_python(value)
    if isinstance(python_value, bytes):
        python_value = list(python_value)
    return str(python_value)


def cmd_param_list(args: argparse.Namespace) -> int:
    pattern = re.compile(args.filter) if args.filter else None
    with graph_session(args.spin_time) as graph:
        if not args.node_name:
            graph.wait_discovered()
        nodes = [args.node_name] if args.node_name else graph.node_names()
        unanswered = 0
        for node_name in nodes:
            try:
                session = ParameterSession(graph, node_name)
                names = [n for n in session.names(args.param_prefixes) if not pattern or pattern.search(n)]
                types = session.types(names) if args.param_type and names else []
            except GraphError as error:
                if args.node_name:
                    raise
                # In a listing of every node, one that does not answer is reported and the others still listed.
                print(f"poulbot param list: {error}", file=sys.stderr)
                unanswered += 1
                continue
            if not args.node_name:
                print(f"{session.fq}:")
            for index, name in enumerate(names):
                suffix = f" (type: {PARAMETER_TYPE_NAMES.get(types[index], '?')})" if args.param_type else ""
                print(f"  {name}{suffix}")
    return 1 if unanswered else 0


def cmd_param_get(args: argparse.Namespace) -> int:
    with graph_session(args.spin_time) as graph:
        session = ParameterSession(graph, args.node_name)
        values = session.values([args.parameter_name])  # rclpy answers an undeclared name with no value at all
        value = values[0] if values else None
        if value is None or value.type == 0:
            raise GraphError(f"node '{session.fq}' has no parameter '{args.parameter_name}'; see "
                             f"`poulbot param list {session.fq}`")
    text = _value_text(value)
    print(text if args.hide_type else f"{GET_LABELS[value.type]}: {text}")
    return 0


def _parameter_for(name: str, text: str, declared_type: int):
    """The Parameter to send for a command-line value, read as YAML as `ros2 param set` does; an integer for a
    double parameter, or any value for a string parameter, is converted rather than refused for its type."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rclpy.parameter import get_parameter_value

    value = get_parameter_value(text)
    if declared_type == ParameterType.PARAMETER_DOUBLE and value.type == ParameterType.PARAMETER_INTEGER:
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value.integer_value))
    elif declared_type == ParameterType.PARAMETER_DOUBLE_ARRAY and value.type == ParameterType.PARAMETER_INTEGER_ARRAY:
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                               double_array_value=[float(v) for v in value.integer_array_value])
    elif declared_type == ParameterType.PARAMETER_STRING and value.type != ParameterType.PARAMETER_STRING:
        value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=text)
    return Parameter(name=name, value=value)


def cmd_param_set(args: argparse.Namespace) -> int:
    with graph_session(args.spin_time) as graph:
        session = ParameterSession(graph, args.node_name)
        declared = session.require(args.parameter_name)
        result = session.set([_parameter_for(args.parameter_name, args.value, declared)])[0]
    if result.successful:
        print("Set parameter successful" + (f": {result.reason}" if result.reason else ""))
        return 0
    print("Setting parameter failed" + (f": {result.reason}" if result.reason else ""), file=sys.stderr)
    return 1


def cmd_param_describe(args: argparse.Namespace) -> int:
    with graph_session(args.spin_time) as graph:
        session = ParameterSession(graph, args.node_name)
        for name in args.parameter_names:
            session.require(name)
        descriptors = session.describe(args.parameter_names)
    for descriptor in descriptors:
        print(f"Parameter name: {descriptor.name}")
        print(f"  Type: {PARAMETER_TYPE_NAMES.get(descriptor.type, '?')}")
        if descriptor.description:
            print(f"  Description: {descriptor.description}")
        if (descriptor.read_only or descriptor.dynamic_typing or descriptor.additional_constraints
                or descriptor.integer_range or descriptor.floating_point_range):
            print("  Constraints:")
            if descriptor.read_only:
                print("    Read only: true")
            if descriptor.dynamic_typing:
                print("    Dynamic typing: true")
            if descriptor.additional_constraints:
                print(f"    Additional constraints: {descriptor.additional_constraints}")
            for bounds in (*descriptor.integer_range, *descriptor.floating_point_range):
                print(f"    Min value: {bounds.from_value}")
                print(f"    Max value: {bounds.to_value}")
                if bounds.step:
                    print(f"    Step: {bounds.step}")
    return 0


def parameters_file_text(node_name: str, names: list[str], values: list) -> str:
    """A params file (`/node: ros__parameters: ...`), dotted names nested, that `--params-file` loads back."""
    import yaml
    from rclpy.parameter import parameter_value_to_python

    tree: dict = {}
    for name, value in zip(names, values):
        python_value = parameter_value_to_python(value)
        if python_value is None:
            continue
        if isinstance(python_value, bytes):
            python_value = list(python_value)
        branch = tree
        *parents, leaf = name.split(".")
        for part in parents:
            branch = branch.setdefault(part, {})
        branch[leaf] = python_value
    return yaml.safe_dump({node_name: {"ros__parameters": tree}}, default_flow_style=False, sort_keys=True)


def cmd_param_dump(args: argparse.Namespace) -> int:
    with graph_session(args.spin_time) as graph:
        session = ParameterSession(graph, args.node_name)
        names = session.names()
        values = session.values(names) if names else []
    print(parameters_file_text(session.fq, names, values), end="")
    return 0


def cmd_param_load(args: argparse.Namespace) -> int:
    from rclpy.parameter import parameter_dict_from_yaml_file

    with graph_session(args.spin_time) as graph:
        session = ParameterSession(graph, args.node_name)
        try:
            parameters = parameter_dict_from_yaml_file(args.parameter_file, use_wildcard=True,
                                                       target_nodes=[session.fq])
        except (OSError, RuntimeError) as error:
            raise GraphError(f"cannot read {args.parameter_file}: {error}") from None
        names = sorted(parameters)
        if not names:
            raise GraphError(f"{args.parameter_file} has no parameters for '{session.fq}' (nor for '/**')")
        # A read-only parameter that the file leaves as it is (e.g. qos_overrides in a `param dump`) is skipped,
        # so that a dumped file loads back without refusals.
        current = dict(zip(names, session.values(names)))
        read_only = {d.name for d in session.describe(names) if d.read_only}
        skipped = [n for n in names if n in read_only and current[n] == parameters[n].value]
        names = [n for n in names if n not in skipped]
        # Each parameter on its own, as ros2 does: a refused one does not hold back the others.
        results = session.set([parameters[name] for name in names]) if names else []
    for name in skipped:
        print(f"Parameter {name} is read-only and already has this value: skipped")
    failed = 0
    for name, result in zip(names, results):
        if result.successful:
            print(f"Set parameter {name} successful")
        else:
            failed += 1
            print(f"Set parameter {name} failed" + (f": {result.reason}" if result.reason else ""), file=sys.stderr)
    return 1 if failed else 0


# --------------------------------------------------------------------------------------------------- parsers

def add_verbs(verbs, run) -> None:
    """`node` and `param`; `run(handler, name)` wraps a handler with the CLI's error and Ctrl-C handling."""
    node = add_verb_group(verbs, "node", "the nodes in the graph (like `ros2 node`)",
                          "List nodes and show their topics and services.")
    _add_node_verbs(node, run)
    param = add_verb_group(verbs, "param", "a node's parameters (like `ros2 param`)",
                           "Read and change nodes' parameters through their parameter services.")
    _add_param_list_and_get(param, run)
    _add_param_set_describe_dump_load(param, run)


def _add_node_verbs(group, run) -> None:
    """`node list` and `node info`."""
    node_list = add_verb(group, run, "node list", cmd_node_list, "the nodes in the graph",
                         description=f"Print every node's fully qualified name, {AS_THE_DAEMON_SEES_IT}.")
    add_listing_options(node_list, "nodes", hidden_flags=("-a", "--all"))
    node_info = add_verb(group, run, "node info", cmd_node_info, "a node's topics, services and actions",
                         description="Print the subscribers, publishers, service servers and clients, action "
                                     "servers and clients of NODE.")
    node_info.add_argument("node_name", metavar="NODE", help="node name, e.g. /group_stats or poulbot1/behavior")
    node_info.add_argument("--include-hidden", action="store_true", help="also hidden topics and services")
    add_spin_time_argument(node_info, daemon=True)


def _add_param_list_and_get(group, run) -> None:
    """`param list` and `param get`."""
    listing = add_verb(group, run, "param list", cmd_param_list, "parameter names of a node (or of every node)")
    listing.add_argument("node_name", nargs="?", default=None, metavar="NODE", help="default: every node")
    listing.add_argument("--param-type", action="store_true", help="also show each parameter's type")
    listing.add_argument("--param-prefixes", nargs="+", default=[], metavar="PREFIX",
                         help="only parameters under these prefixes")
    listing.add_argument("--filter", default=None, metavar="REGEX", help="only names matching this expression")
    add_spin_time_argument(listing)

    get = add_verb(group, run, "param get", cmd_param_get, "a parameter's value")
    get.add_argument("node_name", metavar="NODE")
    get.add_argument("parameter_name", metavar="NAME")
    get.add_argument("--hide-type", action="store_true", help="print the value only")
    add_spin_time_argument(get)


def _add_param_set_describe_dump_load(group, run) -> None:
    """`param set`, `param describe`, `param dump` and `param load`."""
    set_ = add_verb(group, run, "param set", cmd_param_set, "change a parameter while the node runs",
                    description="Set NAME to VALUE (read as YAML: 1.5, 3, true, [1, 2], text). The node may refuse "
                                "(out of range, read-only, a rule between parameters): its reason is printed and the "
                                "status is 1.")
    set_.add_argument("node_name", metavar="NODE")
    set_.add_argument("parameter_name", metavar="NAME")
    set_.add_argument("value", metavar="VALUE")
    describe = add_verb(group, run, "param describe", cmd_param_describe, "a parameter's type, description and range")
    describe.add_argument("node_name", metavar="NODE")
    describe.add_argument("parameter_names", nargs="+", metavar="NAME")
    dump = add_verb(group, run, "param dump", cmd_param_dump, "all parameters of a node, as a params file",
                    description="Print the node's parameters as a YAML params file (/node: ros__parameters: ...), "
                                "which --ros-args --params-file or `poulbot param load` reads back.")
    dump.add_argument("node_name", metavar="NODE")
    load = add_verb(group, run, "param load", cmd_param_load, "set a node's parameters from a params file",
                    description="Set the parameters that FILE gives for NODE (or for /**).")
    load.add_argument("node_name", metavar="NODE")
    load.add_argument("parameter_file", metavar="FILE")
    for verb in (set_, describe, dump, load):
        add_spin_time_argument(verb)
