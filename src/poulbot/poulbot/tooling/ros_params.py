"""One parameter table per node: every parameter declared with a ParameterDescriptor (description, range,
read-only), choices and cross-parameter rules checked in an on-set callback, the current values kept in a
plain dict for the node to read.

The model is ros2/demos' set_parameters_callback.py; ranges are rclpy's own (FloatingPointRange /
IntegerRange), so a value out of range is refused by rclpy with a reason that names the range, whether it
comes from a params file at start-up or from a live `param set`.
"""
from __future__ import annotations

import datetime
import difflib
import importlib
import inspect
import os
import re
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Sequence

from poulbot.safe_yaml import SafeYamlError, YamlLimits, one_line, read_yaml_file


class ParameterError(ValueError):
    """A parameter value the node cannot start with; the message says which, why, and the accepted values."""


class ParamsFileError(ParameterError):
    """A params file rcl would choke on, or that names parameters the node does not have: one line,
    `file:line: what`, so that the node (or the launcher) can refuse it before rcl reads it."""

    def __init__(self, message: str):
        super().__init__(one_line(message))


# Declared by rclpy itself on every node.
BUILTIN_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})
# Declared by rclpy when a publisher or subscription is created with QoS overriding options (after the table).
QOS_OVERRIDES_PREFIX = "qos_overrides."
# rcl's params-file parser refuses every alias; the size bound is the same as for launch files.
PARAMS_FILE_LIMITS = YamlLimits(allow_aliases=False)
_INT64 = (-(1 << 63), (1 << 63) - 1)
_NODE_KEY = re.compile(r"^/?(\*\*|\*|[A-Za-z_][A-Za-z0-9_]*)(/(\*\*|\*|[A-Za-z_][A-Za-z0-9_]*))*/?$")
_PARAMETER_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")


def parameter_value_problem(value: Any) -> str | None:
    """Why rcl cannot take `value` as a parameter value (None if it can): a bool, an int64, a float, a
    string, or a non-empty list of one of these types."""
    if value is None:
        return "has no value (null): give one, or remove the line"
    if isinstance(value, bool) or isinstance(value, float) or isinstance(value, str):
        return None
    if isinstance(value, int):
        if not _INT64[0] <= value <= _INT64[1]:
            return f"{value} does not fit in a 64-bit integer"
        return None
    if isinstance(value, (datetime.date, datetime.datetime)):
        return f"{value} reads as a date: quote it to give a string"
    if isinstance(value, list):
        if not value:
            return "is an empty list, whose type rcl cannot tell: give at least one value"
        kinds = set()
        for item in value:
            if isinstance(item, (list, dict)) or item is None:
                return "is a list holding a list, a mapping or a null: a parameter list holds plain values"
            problem = parameter_value_problem(item)
            if problem:
                return f"has an item that {problem}"
            kinds.add(type(item))
        if len(kinds) > 1:
            names = ", ".join(sorted(kind.__name__ for kind in kinds))
            hint = " (write every number with a decimal point)" if kinds == {int, float} else ""
            return f"is a list mixing {names}: a parameter list holds one type{hint}"
        return None
    return f"is a {type(value).__name__}, not a bool, number, string or list"


def flatten_parameters(values: Mapping[Any, Any], prefix: str = "") -> Iterable[tuple[str, Any, Mapping, Any]]:
    """(dotted name, value, the mapping holding it, its key) for each parameter: nested mappings are
    namespaces, as in rcl (`a: {b: 1}` is parameter `a.b`)."""
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            yield from flatten_parameters(value, f"{name}.")
        else:
            yield name, value, values, key


def did_you_mean(name: str, known: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, sorted(known), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def unknown_parameter_problem(name: str, known: Iterable[str]) -> str | None:
    """Why `name` is not a parameter of a node whose parameters are `known` (None if it is one)."""
    known = set(known)
    if name in known or name in BUILTIN_PARAMETERS or name.startswith(QOS_OVERRIDES_PREFIX):
        return None
    return (f"unknown parameter '{name}'{did_you_mean(name, known | BUILTIN_PARAMETERS)}; the node's parameters: "
            f"{', '.join(sorted(known))}")


def check_parameter_mapping(values: Any, where: Callable[[Any, Any], str], known: Iterable[str] | None = None,
                            ) -> dict[str, Any]:
    """Dotted name -> value of a `ros__parameters` (or inline) mapping, each name and value checked; `where(
    container, key)` gives the 'file:line' prefix of a message. `known` (if given) are the node's parameters."""
    if not isinstance(values, dict):
        raise ParamsFileError(f"{where(values, None)}: expected a mapping of parameter names to values, got "
                              f"{type(values).__name__}")
    flat = {}
    for name, value, holder, key in flatten_parameters(values):
        if isinstance(key, bool):
            raise ParamsFileError(f"{where(holder, key)}: a parameter name reads as {key} (YAML takes yes, no, on "
                                  f"and off for booleans): quote it")
        if not isinstance(key, str) or not _PARAMETER_NAME.match(name):
            raise ParamsFileError(f"{where(holder, key)}: {name!r} is not a parameter name (letters, digits and "
                                  f"'_', dots between namespaces)")
        problem: str | None
        if isinstance(value, dict):
            problem = "is an empty mapping: give the parameters it holds, or remove it"
        else:
            problem = parameter_value_problem(value)
        if problem:
            raise ParamsFileError(f"{where(holder, key)}: parameter '{name}' {problem}")
        if known is not None:
            problem = unknown_parameter_problem(name, known)
            if problem:
                raise ParamsFileError(f"{where(holder, key)}: {problem}")
        flat[name] = value
    return flat


def node_name_matches(pattern: str, fully_qualified_name: str) -> bool:
    """Whether a params file's node key (`/**`, `/*/cam`, `cam`, `/rig/cam`) applies to the node, as rcl
    matches them (`*` one name, `**` any number of namespaces)."""
    pattern = "/" + pattern.strip("/")
    regex = "".join({"**": r"(/[^/]+)*", "*": r"/[^/]+"}.get(part, "/" + re.escape(part))
                    for part in pattern.strip("/").split("/")) if pattern != "/" else ""
    return re.fullmatch(regex or "/", fully_qualified_name) is not None


def check_params_file(path: str | os.PathLike, node_name: str | None = None,
                      known: Iterable[str] | None = None) -> dict[str, Any]:
    """Check a params file before rcl reads it, and return the parameters it gives the node `node_name`
    (fully qualified; all its parameters if None). Refused with ParamsFileError (`file:line: what`): not
    YAML, aliases, not a mapping of node names, a node entry without `ros__parameters`, values rcl cannot
    read, and (with `known`, the node's parameters) names the node does not have."""
    try:
        document, lines = read_yaml_file(path, "params", PARAMS_FILE_LIMITS)
    except SafeYamlError as error:
        raise ParamsFileError(str(error)) from None
    source = str(path)

    def where(container: Any, key: Any) -> str:
        line = lines.line(container, key)
        return f"{source}:{line}" if line else source

    if not isinstance(document, dict) or not document:
        raise ParamsFileError(f"{where(document, None)}: a params file maps node names to their parameters: "
                              f"write e.g. '/**: {{ros__parameters: {{rate_hz: 10.0}}}}'")
    applying: dict[str, Any] = {}
    found = 0

    def walk(entry: Any, holder: dict, key: Any, name: str) -> None:
        nonlocal found
        if not isinstance(key, str) or not _NODE_KEY.match(key):
            raise ParamsFileError(f"{where(holder, key)}: {key!r} is not a node name (e.g. /** for every node)")
        if not isinstance(entry, dict) or not entry:
            raise ParamsFileError(f"{where(holder, key)}: node '{name}' has no 'ros__parameters' mapping (write "
                                  f"{key}: {{ros__parameters: {{name: value}}}})")
        for sub_key, value in entry.items():
            if sub_key == "ros__parameters":
                found += 1
                matches = node_name is None or node_name_matches(name, node_name)
                checked = check_parameter_mapping(value, where, known if matches else None)
                if matches:
                    applying.update(checked)
            elif isinstance(value, dict) and did_you_mean(str(sub_key), ["ros__parameters"]) and \
                    len(str(sub_key)) > 8:
                raise ParamsFileError(f"{where(entry, sub_key)}: '{sub_key}' under node '{name}'"
                                      f"{did_you_mean(str(sub_key), ['ros__parameters'])}")
            elif isinstance(value, dict):  # a namespace level: `rig: {cam: {ros__parameters: ...}}`
                walk(value, entry, sub_key, f"{name.rstrip('/')}/{str(sub_key).strip('/')}")
            else:
                raise ParamsFileError(f"{where(entry, sub_key)}: '{sub_key}' under node '{name}' is not "
                                      f"'ros__parameters': parameters go in {key}: {{ros__parameters: {{...}}}}"
                                      f"{did_you_mean(str(sub_key), ['ros__parameters'])}")

    for key, entry in document.items():
        walk(entry, document, key, "/" + str(key).strip("/"))
    if not found:
        raise ParamsFileError(f"{source}: no 'ros__parameters' mapping in this params file")
    return applying


def params_files_in_arguments(argv: Sequence[str]) -> list[str]:
    """The `--params-file` paths among a node's `--ros-args` (rcl reads them in rclpy.init)."""
    files, in_ros_args = [], False
    for index, argument in enumerate(argv):
        if argument == "--ros-args":
            in_ros_args = True
        elif argument == "--":
            in_ros_args = False
        elif in_ros_args and argument == "--params-file" and index + 1 < len(argv):
            files.append(argv[index + 1])
    return files


def check_params_files_in_arguments(argv: Sequence[str]) -> None:
    """Check every `--params-file` of a command line before rclpy.init hands it to rcl (whose parse error is
    an RCLError traceback): ParamsFileError names the file, line and problem. Unknown names are checked
    later, against the node's table, in ParameterTable.declare."""
    for path in params_files_in_arguments(argv):
        check_params_file(path)


# A table built from the module's PARAMETERS list as is: `ParameterTable(PARAMETERS` or, in a ParameterNode,
# `super().__init__("name", PARAMETERS`.
_TABLE_FROM_PARAMETERS = re.compile(
    r"(ParameterTable\(|super\(\)\.__init__\(\s*[\"'][^\"']*[\"']\s*,)\s*PARAMETERS\s*[,)]")


def static_parameter_names(module_name: str) -> frozenset[str] | None:
    """The parameter names of the node defined in `module_name`, without starting it: its module-level
    PARAMETERS list, if its ParameterTable is built from that list as is (see _TABLE_FROM_PARAMETERS).
    None when that cannot be told (a table built at start-up, as the behaviour node's from its experiment,
    or a module that does not import): the node then checks the names itself, in ParameterTable.declare."""
    try:
        module = importlib.import_module(module_name)
        source = inspect.getsource(module)
    except Exception:  # noqa: BLE001 - any import failure: the node will say more when it starts
        return None
    specs = getattr(module, "PARAMETERS", None)
    if not _TABLE_FROM_PARAMETERS.search(source) or not isinstance(specs, (list, tuple)):
        return None
    if not all(isinstance(spec, ParamSpec) for spec in specs):
        return None
    return frozenset(spec.name for spec in specs)


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    range: tuple[float, float] | None = None  # inclusive bounds, for int and float parameters
    step: float = 0
    read_only: bool = False  # fixed at start-up (e.g. topic layout, robot id)
    choices: Sequence[str] | None = None  # accepted values of a string parameter
    constraints: str = ""  # human-readable rule shown by `param describe`

    def __post_init__(self) -> None:
        if self.range is not None:
            low, high = self.range
            if not low <= high:
                raise ValueError(f"{self.name}: range {self.range} is empty")
            if isinstance(self.default, (int, float)) and not isinstance(self.default, bool):
                if not low <= self.default <= high:
                    raise ValueError(f"{self.name}: default {self.default} outside {self.range}")
        if self.choices is not None and self.default not in self.choices:
            raise ValueError(f"{self.name}: default {self.default!r} not among {list(self.choices)}")

    def descriptor(self):
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

        constraints = self.constraints
        if self.choices is not None:
            constraints = "; ".join(filter(None, [constraints, f"one of {', '.join(self.choices)}"]))
        descriptor = ParameterDescriptor(
            name=self.name,
            description=self.description,
            read_only=self.read_only,
            additional_constraints=constraints,
        )
        if self.range is not None:
            if isinstance(self.default, bool):
                raise ValueError(f"{self.name}: a bool parameter has no range")
            if isinstance(self.default, int):
                descriptor.integer_range = [
                    IntegerRange(from_value=int(self.range[0]), to_value=int(self.range[1]), step=int(self.step))
                ]
            else:
                descriptor.floating_point_range = [
                    FloatingPointRange(
                        from_value=float(self.range[0]), to_value=float(self.range[1]), step=float(self.step)
                    )
                ]
        return descriptor


Validator = Callable[[Mapping[str, Any]], "str | None"]


def not_above(values: Mapping[str, Any], name: str, limit: str) -> str | None:
    """The rule `name <= limit` between two parameters (e.g. a first retry delay and the longest one): None when
    it holds, else a message naming both and their values."""
    if values[name] > values[limit]:
        return f"{name} ({values[name]}) must not exceed {limit} ({values[limit]})"
    return None


@dataclass
class ParameterTable:
    """The parameters of one node. `declare(node)` declares them all; `values` then follows every accepted
    change. `validate` receives the would-be values (current ones updated with the proposed ones) and returns
    an error message, or None to accept."""

    specs: Sequence[ParamSpec]
    validate: Validator | None = None
    values: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = [spec.name for spec in self.specs]
        if len(names) != len(set(names)):
            raise ValueError(f"duplicate parameter names in table: {names}")
        self._by_name = {spec.name: spec for spec in self.specs}

    def declare(self, node) -> dict[str, Any]:
        from rclpy.exceptions import (
            InvalidParameterTypeException,
            InvalidParameterValueException,
        )

        # Registered first so that the start-up values (params file, overrides) are checked too.
        node.add_on_set_parameters_callback(self._on_set)
        for spec in self.specs:
            try:
                parameter = node.declare_parameter(spec.name, spec.default, spec.descriptor())
            except InvalidParameterValueException as error:
                raise ParameterError(f"{node.get_fully_qualified_name()}: {error}") from None
            except InvalidParameterTypeException as error:
                raise ParameterError(
                    f"{node.get_fully_qualified_name()}: parameter '{spec.name}' must be of type "
                    f"{type(spec.default).__name__} (e.g. {spec.default!r}): {error}"
                ) from None
            self.values[spec.name] = parameter.value
        self._refuse_unknown_overrides(node)
        node.add_post_set_parameters_callback(self._after_set)
        if self.validate is not None:
            problem = self.validate(dict(self.values))
            if problem:
                raise ParameterError(f"{node.get_fully_qualified_name()}: {problem}")
        return self.values

    def _refuse_unknown_overrides(self, node) -> None:
        """rclpy ignores a params-file or `-p` value for a parameter the node never declares: a typo such as
        `chick_cout: 3` would run with the default. Refuse it, naming the closest parameter."""
        overrides = getattr(node, "_parameter_overrides", None) or {}
        for name in sorted(overrides):
            if node.has_parameter(name):  # the table's, rclpy's own (use_sim_time), or declared before it
                continue
            problem = unknown_parameter_problem(name, set(self._by_name) | set(node._parameters))
            if problem:
                raise ParameterError(f"{node.get_fully_qualified_name()}: {problem}")

    def _check(self, proposed: Mapping[str, Any]) -> str | None:
        for name, value in proposed.items():
            spec = self._by_name.get(name)
            if spec is not None and spec.choices is not None and value not in spec.choices:
                return f"parameter '{name}' = {value!r} is not one of {', '.join(spec.choices)}"
        if self.validate is not None and len(self.values) == len(self.specs):
            return self.validate({**self.values, **proposed})
        return None

    def _on_set(self, parameters):
        from rcl_interfaces.msg import SetParametersResult

        proposed = {p.name: p.value for p in parameters}
        problem = self._check(proposed)
        if problem is None and len(self.values) == len(self.specs):
            # Accepted: `values` follows now, because rclpy runs post-set callbacks newest first, so a node's
            # own post-set callback (registered after `declare`) runs before `_after_set` and would read the
            # old values. (The table is the node's one validator: cross-parameter rules go in `validate`.)
            self.values.update({name: value for name, value in proposed.items() if name in self._by_name})
        return SetParametersResult(successful=problem is None, reason=problem or "")

    def _after_set(self, parameters) -> None:
        for parameter in parameters:
            if parameter.name in self._by_name:
                self.values[parameter.name] = parameter.value


class ParameterNode:
    """What every PoulBot node does first: declare its one ParameterTable, so that a bad value (out of range, not
    a choice, an unknown name, a broken cross-parameter rule) stops it before it creates anything. A mixin for
    rclpy's Node, which the core does not import at module level:

        class TrackerNode(ParameterNode, Node):
            def __init__(self, **node_kwargs):
                super().__init__("tracker", PARAMETERS, validate=check_rules, **node_kwargs)
                p = self.params.values

    `self.params.values` follows every accepted change (a node that must act on one adds its own post-set
    callback). `parameters` may be a function of no argument, called once the node exists, for a table built from
    what the node is given at start-up (the behaviour node's, from its experiment file)."""

    params: ParameterTable

    def __init__(self, name: str, parameters: Sequence[ParamSpec] | Callable[[], Sequence[ParamSpec]],
                 validate: Validator | None = None, **node_kwargs: Any) -> None:
        super().__init__(name, **node_kwargs)  # type: ignore[call-arg]  # rclpy's Node, after this in the MRO
        specs = parameters() if callable(parameters) else parameters
        self.params = ParameterTable(specs, validate=validate)
        self.params.declare(self)
