"""The experiment launch file: one YAML file names the nodes, their parameters and remappings.

    launch:
      name: demo                 # names the run folder
      duration_s: 0              # stop by itself after this long (0 = until Ctrl-C or SIGTERM)
      output_dir: runs           # where run folders go, relative to the current directory
    nodes:
      - name: arena_sim
        package: poulbot_sim
        executable: arena_sim
        namespace: ""            # optional
        parameters:              # params files in ROS's own format, and/or inline mappings
          - $(find-pkg-share poulbot_sim)/config/arena_sim.yaml
          - {rate_hz: 20.0}
        remappings: {cmd_vel: poulbot1/cmd_vel}
        arguments: []            # extra command-line arguments before --ros-args
        env: {}                  # extra environment variables
        on_exit: shutdown        # shutdown (default) | restart | ignore
        max_restarts: 3          # with on_exit: restart
        process: vision          # optional: nodes naming the same process share one (with `plugin`)
        plugin: poulbot_vision.camera_node:CameraNode
        robots: each             # optional, with a top-level `robots:` list (below): one node per robot
    robots:                      # optional: several robots as one setting
      - poulbot1                 # a name: its marker colour set is its place in the list
      - {id: poulbot2, start: corner_b, goal: corner_a, markers: 1, parameters: {speed_mps: 0.1}}

Several robots: a node with `robots: each` runs once per robot, in the robot's namespace (/poulbot2/behavior).
The behaviour node gets `robot_id`, the robot's `start`/`goal` as the leadership test's start_point/goal_point
and the robot's `parameters`; another node its `robot_id` and/or `robot_ids` (all of them), where it has them
(e.g. one web monitor for all robots: `robots: all` with `behavior_node: /{robot}/behavior` gives a behaviour
panel per robot). Remappings are
derived: the shared topics (vision/robots, tracking/..., experiment/events, audio/calls, sim/ground_truth,
camera/...) stay global, each robot's own (ROBOT/cmd_vel, leds, call, state, battery, proximity) go to
/ROBOT/..., and its status and services stay in the namespace (/poulbot2/behavior/status,
/poulbot2/behavior/emergency_stop, /poulbot2/experiment/start ...). A node with `robots: all` gets
`robot_ids` (and `marker_colours`, where it has that parameter) for every robot; `robot: ID` names one robot's
node (it gets `robot_id`). Two robots with one id or one marker colour set, and an unknown robot, are refused.

Substitutions in strings: $(find-pkg-share PKG), $(env NAME) or $(env NAME default), $(dirname) (the launch
file's folder), $(run_dir). Inline parameters are written to a params file in the run folder, so every node
gets only `--ros-args --params-file ...`: the same files work with `ros2 run` on a full ROS install.
"""
from __future__ import annotations

import json
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import yaml

from poulbot.safe_yaml import LineIndex, SafeYamlError, is_finite_number, one_line, read_yaml_file
from poulbot.tooling.ros_params import (
    ParamsFileError,
    check_parameter_mapping,
    check_params_file,
    did_you_mean,
    static_parameter_names,
)

ON_EXIT_CHOICES = ("shutdown", "restart", "ignore")
_NODE_KEY_ORDER = ("name", "package", "executable", "namespace", "parameters", "remappings", "arguments", "env",
                   "on_exit", "max_restarts", "restart_delay_s", "process", "plugin", "robots", "robot")
_LAUNCH_KEY_ORDER = ("name", "duration_s", "output_dir", "stop_timeout_s")
_NODE_KEYS = set(_NODE_KEY_ORDER)
_LAUNCH_KEYS = set(_LAUNCH_KEY_ORDER)
# ROS names (rcl refuses others with a traceback at init) and names that become file or folder names.
_BASE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_NAMESPACE = re.compile(r"/?([A-Za-z_][A-Za-z0-9_]*/?)*")
_TOPIC_NAME = re.compile(r"[~/]?([A-Za-z_][A-Za-z0-9_]*|\{[a-z]+\})?(/[A-Za-z_][A-Za-z0-9_]*)*/?")
_FILE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]*")
_PROCESS_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_/-]*")
_RUN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
_PLUGIN = re.compile(r"[A-Za-z_][\w.]*:[A-Za-z_]\w*")
_ENV_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_SUBSTITUTION = re.compile(r"\$\((?P<verb>[a-z-_]+)(?:\s+(?P<args>[^)]*))?\)")


class LaunchFileError(ValueError):
    """The launch file is malformed; the message names the file, the entry and what to write instead, on one
    line (characters read from the file that would break it are escaped)."""

    def __init__(self, message: str):
        super().__init__(one_line(message))


@dataclass
class NodeSpec:
    name: str
    package: str
    executable: str = ""
    namespace: str = ""
    parameters: list[Any] = field(default_factory=list)  # str (file path) or dict (inline)
    remappings: list[tuple[str, str]] = field(default_factory=list)
    arguments: list[str] = field(default_factory=list)
    env: dict[str, str] = field(default_factory=dict)
    on_exit: str = "shutdown"
    max_restarts: int = 3
    restart_delay_s: float = 1.0
    process: str = ""
    plugin: str = ""
    robots: str = ""  # "each" | "all" | "" (see the module's doc)
    robot: str = ""

    @property
    def fully_qualified_name(self) -> str:
        namespace = "/" + self.namespace.strip("/") if self.namespace.strip("/") else ""
        return f"{namespace}/{self.name}"

    def ros_arguments(self, params_files: list[str]) -> list[str]:
        """`--ros-args` for this node: name, namespace, params files, remappings."""
        arguments = ["--ros-args", "-r", f"__node:={self.name}"]
        if self.namespace.strip("/"):
            arguments += ["-r", f"__ns:=/{self.namespace.strip('/')}"]
        for params_file in params_files:
            arguments += ["--params-file", params_file]
        for source, target in self.remappings:
            arguments += ["-r", f"{source}:={target}"]
        return arguments


@dataclass
class LaunchFile:
    path: Path
    name: str
    nodes: list[NodeSpec]
    duration_s: float = 0.0
    output_dir: str = "runs"
    stop_timeout_s: float = 4.0
    robots: list["RobotEntry"] = field(default_factory=list)

    def processes(self) -> dict[str, list[NodeSpec]]:
        """Process name -> the nodes it runs: one node per process, named after the node's namespace and name
        (e.g. "poulbot1/bridge"), unless `process` groups several."""
        groups: dict[str, list[NodeSpec]] = {}
        for node in self.nodes:
            groups.setdefault(node.process or node.fully_qualified_name.strip("/"), []).append(node)
        return groups


def _substitute(value: Any, context: dict[str, str], where: str) -> Any:
    if isinstance(value, str):
        def replace(match: re.Match) -> str:
            verb, args = match.group("verb"), (match.group("args") or "").split()
            if verb == "find-pkg-share" and len(args) == 1:
                from poulbot.tooling.packages import PackageNotFoundError, package_share

                try:
                    return str(package_share(args[0]))
                except PackageNotFoundError as error:
                    raise LaunchFileError(f"{where}: {error}") from None
            if verb == "env" and len(args) in (1, 2):
                if args[0] in os.environ:
                    return os.environ[args[0]]
                if len(args) == 2:
                    return args[1]
                raise LaunchFileError(f"{where}: environment variable {args[0]} is not set (write "
                                      f"$(env {args[0]} DEFAULT) to give a default)")
            if verb in ("dirname", "run_dir") and not args:
                return context[verb]
            raise LaunchFileError(f"{where}: unknown substitution '{match.group(0)}'; known: "
                                  f"$(find-pkg-share PKG), $(env NAME [DEFAULT]), $(dirname), $(run_dir)")

        return _SUBSTITUTION.sub(replace, value)
    if isinstance(value, list):
        return [_substitute(item, context, where) for item in value]
    if isinstance(value, dict):
        return {key: _substitute(item, context, where) for key, item in value.items()}
    return value


class _Check:
    """Schema checks of one launch file: each refusal is one line, `file:line: where: what`, naming the key."""

    def __init__(self, path: Path, lines: LineIndex):
        self.path, self.lines = path, lines

    def at(self, container: Any, key: Any = None) -> str:
        line = self.lines.line(container, key)
        return f"{self.path}:{line}" if line else str(self.path)

    def fail(self, container: Any, key: Any, where: str, problem: str) -> LaunchFileError:
        return LaunchFileError(f"{self.at(container, key)}: {where}: {problem}")

    def keys(self, mapping: dict, known: Sequence[str], where: str) -> None:
        for key in mapping:
            if key not in known:
                raise self.fail(mapping, key, where, f"unknown key {key!r}{did_you_mean(str(key), known)}; known: "
                                                     f"{', '.join(known)}")

    def text(self, mapping: dict, key: str, where: str, pattern: re.Pattern | None = None,
             hint: str = "", lines_from: dict | None = None) -> str | None:
        """A string value (None if the key is absent or null); NUL bytes refused, as no argument carries them.
        `lines_from`: the mapping as read, when `mapping` is its copy with substitutions resolved."""
        value = mapping.get(key)
        line_of = mapping if lines_from is None else lines_from
        if value is None:
            return None
        if not isinstance(value, str):
            raise self.fail(line_of, key, where, f"'{key}' must be a string, got {_shown(value)}")
        if "\x00" in value:
            raise self.fail(line_of, key, where, f"'{key}' holds a NUL character")
        if pattern is not None and not pattern.fullmatch(value):
            raise self.fail(line_of, key, where, f"'{key}' {value!r} is not valid: {hint}")
        return value

    def number(self, mapping: dict, key: str, where: str, default: float, minimum: float = 0.0,
               strictly_above: bool = False, lines_from: dict | None = None) -> float:
        value = mapping.get(key, default)
        line_of = mapping if lines_from is None else lines_from
        if not is_finite_number(value):
            raise self.fail(line_of, key, where, f"'{key}' must be a number of seconds, got {_shown(value)}")
        if value < minimum or (strictly_above and value == minimum):
            bound = f"above {minimum:g}" if strictly_above else f">= {minimum:g}"
            raise self.fail(line_of, key, where, f"'{key}' must be {bound}, got {value:g}")
        return float(value)


def _shown(value: Any) -> str:
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) <= 40 else text[:37] + '...'}"


def _remappings(raw: Any, check: _Check, holder: dict, where: str) -> list[tuple[str, str]]:
    if raw is None:
        return []
    pairs: list[tuple[Any, Any, Any, Any]] = []  # (from, to, container, key) for the message's line
    as_read = holder.get("remappings")  # `raw` resolved; keys and indices are the same
    if isinstance(raw, dict):
        pairs = [(k, v, as_read, k) for k, v in raw.items()]
    elif isinstance(raw, list) and all(isinstance(r, list) and len(r) == 2 for r in raw):
        pairs = [(a, b, as_read, i) for i, (a, b) in enumerate(raw)]
    else:
        raise check.fail(holder, "remappings", where, "remappings must be a mapping {from: to} or a list of "
                                                      "[from, to] pairs")
    for source, target, container, key in pairs:
        for name in (source, target):
            if not isinstance(name, str) or not name or not _TOPIC_NAME.fullmatch(name):
                raise check.fail(container, key, where, f"remapping {source!r} -> {target!r}: {name!r} is not a "
                                                        f"topic or service name (e.g. poulbot1/cmd_vel)")
    return [(a, b) for a, b, _, _ in pairs]


def _node_module(node: dict) -> str | None:
    """The Python module that defines a node, found without starting it: its plugin's module, or the module
    its console script loads (setuptools writes that in the script's header). None if it cannot be told."""
    if node.get("plugin"):
        return str(node["plugin"]).partition(":")[0]
    from poulbot.tooling.packages import PackageNotFoundError, executable_path

    try:
        script = executable_path(node["package"], node["executable"])
        with open(script, "rb") as stream:
            head = stream.read(4096).decode("utf-8", errors="replace")
    except (PackageNotFoundError, OSError):
        return None
    match = re.search(r"EASY-INSTALL-ENTRY-SCRIPT: '([^']+)','console_scripts','([^']+)'", head)
    if match:
        from importlib.metadata import PackageNotFoundError as DistributionNotFound
        from importlib.metadata import distribution

        try:
            for entry_point in distribution(match.group(1)).entry_points:
                if entry_point.group == "console_scripts" and entry_point.name == match.group(2):
                    return entry_point.value.partition(":")[0]
        except DistributionNotFound:
            return None
        return None
    match = re.search(r"^from ([\w.]+) import \w+", head, re.M)  # newer setuptools' console scripts
    return match.group(1) if match else None


def _check_parameters(raw: dict, resolved: dict, check: _Check, where: str, fully_qualified_name: str) -> list[Any]:
    """The node's resolved `parameters`, each params file and inline mapping checked as rcl will read it,
    parameter names against the node's table when it can be read without starting the node. Lines come from
    `raw` (substitutions change strings only, so its shape is the resolved one's)."""
    raw_parameters = raw.get("parameters")
    if raw_parameters is None:
        return []
    if not isinstance(raw_parameters, list):
        raise check.fail(raw, "parameters", where, "parameters must be a list of params-file paths and/or mappings")
    module = _node_module(resolved)
    known = static_parameter_names(module) if module else None
    for index, (entry, resolved_entry) in enumerate(zip(raw_parameters, resolved["parameters"])):
        entry_where = f"{where}.parameters[{index}]"
        if isinstance(entry, str):
            if "\x00" in resolved_entry or not Path(resolved_entry).is_file():
                raise check.fail(raw_parameters, index, entry_where, f"params file {resolved_entry} does not exist")
            try:
                check_params_file(resolved_entry, fully_qualified_name, known)
            except ParamsFileError as error:
                raise check.fail(raw_parameters, index, entry_where, f"params file {error}") from None
        elif isinstance(entry, dict):
            try:
                check_parameter_mapping(entry, lambda container, key: check.at(container, key), known)
            except ParamsFileError as error:
                # "file:line: problem" -> "file:line: nodes[i].parameters[j]: problem"
                location, _, problem = str(error).partition(": ")
                raise LaunchFileError(f"{location}: {entry_where}: {problem}") from None
        else:
            raise check.fail(raw_parameters, index, entry_where, f"parameters must be a list of params-file paths "
                                                                 f"and/or mappings, got {_shown(entry)}")
    return list(resolved["parameters"])


def _check_node(raw: Any, index: int, check: _Check, context: dict[str, str], document_nodes: list) -> NodeSpec:
    where = f"nodes[{index}]"
    if not isinstance(raw, dict):
        raise check.fail(document_nodes, index, where, "each node must be a mapping")
    check.keys(raw, _NODE_KEY_ORDER, where)
    for key in ("name", "package"):
        if not isinstance(raw.get(key), str) or not raw[key]:
            raise check.fail(raw, key, where, f"'{key}' is required (a non-empty string)")
    for key in ("executable", "namespace", "process", "plugin"):
        check.text(raw, key, where)
    # Substitutions change strings only: the checked types hold, and lines are looked up in `raw`.
    resolved = _substitute(raw, context, f"{check.at(raw)}: {where}")
    name = check.text(resolved, "name", where, _BASE_NAME, "a node name is letters, digits and '_', not starting "
                                                          "with a digit", raw)
    check.text(resolved, "package", where, _BASE_NAME, "a package name is letters, digits and '_'", raw)
    assert name is not None  # required: checked above
    namespace = check.text(resolved, "namespace", where, _NAMESPACE, "a namespace is names separated by '/', "
                                                                     "e.g. /poulbot1", raw) or ""
    executable = check.text(resolved, "executable", where, _FILE_NAME, "an executable is a file name in the "
                                                                       "package (no '/')", raw) or ""
    plugin = check.text(resolved, "plugin", where, lines_from=raw) or ""
    process = check.text(resolved, "process", where, _PROCESS_NAME, "a process name is letters, digits, '_', "
                                                                    "'-' and '/'", raw) or ""
    if not executable and not plugin:
        raise check.fail(raw, None, where, "give 'executable' (or 'plugin' with 'process')")
    if plugin and not _PLUGIN.fullmatch(plugin):
        raise check.fail(raw, "plugin", where, f"plugin must read 'module:NodeClass', got {plugin!r}")
    if process and not plugin:
        raise check.fail(raw, "process", where, f"a node sharing process '{process}' needs 'plugin: module:Class'")
    on_exit = resolved.get("on_exit", "shutdown")
    if on_exit not in ON_EXIT_CHOICES:
        raise check.fail(raw, "on_exit", where, f"on_exit {on_exit!r} is not one of {', '.join(ON_EXIT_CHOICES)}"
                                                f"{did_you_mean(str(on_exit), ON_EXIT_CHOICES)}")
    max_restarts = resolved.get("max_restarts", 3)
    if not isinstance(max_restarts, int) or isinstance(max_restarts, bool) or max_restarts < 0:
        raise check.fail(raw, "max_restarts", where, f"max_restarts must be an integer >= 0, got "
                                                     f"{_shown(max_restarts)}")
    restart_delay_s = check.number(resolved, "restart_delay_s", where, 1.0, lines_from=raw)
    arguments = resolved.get("arguments") or []
    if not isinstance(arguments, list) or not all(_is_argument(a) for a in arguments):
        raise check.fail(raw, "arguments", where, "arguments must be a list of strings or numbers")
    env = resolved.get("env") or {}
    if not isinstance(env, dict):
        raise check.fail(raw, "env", where, f"env must be a mapping {{NAME: value}}, got {_shown(env)}")
    for key, value in env.items():
        if not isinstance(key, str) or not _ENV_NAME.fullmatch(key):
            raise check.fail(raw.get("env"), key, where, f"env: {key!r} is not an environment variable name")
        if not _is_argument(value):
            raise check.fail(raw.get("env"), key, where, f"env: {key} must be a string or a number, got "
                                                         f"{_shown(value)}")
    robots = check.text(resolved, "robots", where, re.compile("each|all"), "each (one node per robot) or all "
                                                                          "(one node given every robot)", raw) or ""
    robot = check.text(resolved, "robot", where, _BASE_NAME, "a robot id from the top-level robots: list", raw) or ""
    if robots and robot:
        raise check.fail(raw, "robot", where, "give 'robots: each|all' or 'robot: ID', not both")
    if robots == "each" and (namespace.strip("/") or process):
        raise check.fail(raw, "robots", where, "a node run once per robot takes the robot's namespace: leave out "
                                               "'namespace' and 'process'")
    node = NodeSpec(
        name=name, package=resolved["package"], executable=executable, namespace=namespace,
        remappings=_remappings(resolved.get("remappings"), check, raw, where),
        arguments=[str(a) for a in arguments], env={k: str(v) for k, v in env.items()},
        on_exit=on_exit, max_restarts=max_restarts, restart_delay_s=restart_delay_s,
        process=process, plugin=plugin, robots=robots, robot=robot,
    )
    node.parameters = _check_parameters(raw, resolved, check, where, node.fully_qualified_name)
    return node


def _is_argument(value: Any) -> bool:
    return (isinstance(value, str) and "\x00" not in value) or is_finite_number(value)


def load_launch_file(path: str | os.PathLike, run_dir: str | os.PathLike = "") -> LaunchFile:
    """Parse and check a launch file; substitutions are resolved ($(run_dir) to `run_dir`). Every problem
    raises LaunchFileError: one line, `file:line: where: what`, e.g. an unknown key with the closest known one."""
    path = Path(path).resolve()
    try:
        document, lines = read_yaml_file(path, "launch")
    except SafeYamlError as error:
        raise LaunchFileError(str(error)) from None
    check = _Check(path, lines)
    if not isinstance(document, dict) or not isinstance(document.get("nodes"), list) or not document["nodes"]:
        raise LaunchFileError(f"{check.at(document, 'nodes')}: expected a mapping with a non-empty 'nodes' list "
                              f"(see `poulbot launch -h`)")
    check.keys(document, ("launch", "nodes", "robots"), "top level")
    header = document.get("launch")
    if header is None:
        header = {}
    if not isinstance(header, dict):
        raise check.fail(document, "launch", "launch", f"'launch' must be a mapping, got {_shown(header)}")
    check.keys(header, _LAUNCH_KEY_ORDER, "launch")
    name = check.text(header, "name", "launch", _RUN_NAME, "a run name is letters, digits, '_', '-' and '.', "
                                                           "not starting with '.' (it names the run folder)")
    output_dir = check.text(header, "output_dir", "launch")
    duration_s = check.number(header, "duration_s", "launch", 0.0)
    stop_timeout_s = check.number(header, "stop_timeout_s", "launch", 4.0, strictly_above=True)
    context = {"dirname": str(path.parent), "run_dir": str(run_dir)}
    nodes = [_check_node(raw, index, check, context, document["nodes"]) for index, raw in enumerate(document["nodes"])]
    robots = _robots(document, check)
    nodes = _for_robots(nodes, robots, check, document["nodes"])
    names = [n.fully_qualified_name for n in nodes]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise LaunchFileError(f"{path}: node names must be unique, repeated: {duplicates}")
    launch = LaunchFile(path=path, name=name or path.stem.split(".")[0], nodes=nodes, duration_s=duration_s,
                        output_dir=output_dir if output_dir is not None else "runs", stop_timeout_s=stop_timeout_s,
                        robots=robots)
    for process, members in launch.processes().items():
        if len(members) > 1 and any(m.on_exit == "restart" for m in members):
            raise LaunchFileError(f"{path}: process '{process}' holds several nodes: on_exit: restart is not "
                                  f"supported there (restart would re-create all of them)")
    return launch


def write_inline_parameters(node: NodeSpec, params_dir: Path) -> list[str]:
    """Params-file paths for a node: its files as given, then its inline mappings written as a ROS params
    file (later files override earlier ones, as with repeated --params-file)."""
    files: list[str] = []
    for index, entry in enumerate(node.parameters):
        if isinstance(entry, str):
            files.append(entry)
        else:
            params_dir.mkdir(parents=True, exist_ok=True)
            target = params_dir / f"{node.fully_qualified_name.strip('/').replace('/', '__')}.{index}.yaml"
            target.write_text(yaml.safe_dump({node.fully_qualified_name: {"ros__parameters": entry}},
                                             sort_keys=False))
            files.append(str(target))
    return files


def command_for(process_nodes: list[NodeSpec], params_dir: Path) -> list[str]:
    """The command line of one process: the node's executable, or the shared-process container."""
    if len(process_nodes) == 1 and not process_nodes[0].plugin:
        from poulbot.tooling.packages import executable_path

        node = process_nodes[0]
        return [str(executable_path(node.package, node.executable)), *node.arguments,
                *node.ros_arguments(write_inline_parameters(node, params_dir))]
    members = [{"plugin": n.plugin, "arguments": n.ros_arguments(write_inline_parameters(n, params_dir))}
               for n in process_nodes]
    return [sys.executable, "-m", "poulbot.tooling.container", json.dumps(members)]


# ---------------------------------------------------------------------------------------------------------
# Several robots as one setting
# ---------------------------------------------------------------------------------------------------------
SHARED_TOPICS = ("vision/robots", "vision/foreground", "tracking/chicks", "tracking/group", "audio/calls",
                 "experiment/events", "sim/ground_truth", "camera/image_raw", "camera/camera_info")
ROBOT_TOPICS = ("cmd_vel", "leds", "call", "state", "battery", "proximity")
_ROBOT_KEYS = ("id", "start", "goal", "markers", "parameters")
_POINTS = ("corner_a", "corner_b", "centre")  # the builtin ones; an experiment may name more (the node checks)


@dataclass(frozen=True)
class RobotEntry:
    robot_id: str
    markers: int  # index into poulbot.robot.body.MARKER_COLOUR_SETS
    start: str = ""
    goal: str = ""
    parameters: dict[str, Any] = field(default_factory=dict)

    def behaviour_parameters(self) -> dict[str, Any]:
        """What a node run for this robot is given: its id, its trials' start and goal, its own parameters."""
        points = {k: v for k, v in (("start_point", self.start), ("goal_point", self.goal)) if v}
        return {"robot_id": self.robot_id, **points, **self.parameters}


def _robot_entry(raw: Any, index: int, check: _Check, holder: list) -> RobotEntry:
    where = f"robots[{index}]"
    if not isinstance(raw, (str, dict)):
        raise check.fail(holder, index, where, "a robot is its id (e.g. poulbot2) or {id, start, goal, markers, "
                                               "parameters}")
    entry = {"id": raw} if isinstance(raw, str) else raw

    def fail(key: str, problem: str) -> LaunchFileError:  # the line of the key, or of the list item
        if entry is raw:
            return check.fail(entry, key, where, problem)
        return check.fail(holder, index, where, problem)

    check.keys(entry, _ROBOT_KEYS, where)
    robot_id = entry.get("id")
    if not isinstance(robot_id, str) or not _BASE_NAME.fullmatch(robot_id):
        raise fail("id", f"a robot id is letters, digits and '_' (its namespace), e.g. poulbot2; got "
                         f"{_shown(robot_id)}")
    from poulbot.robot.body import MARKER_COLOUR_SETS

    markers = entry.get("markers", index)
    if isinstance(markers, bool) or not isinstance(markers, int) or not 0 <= markers < len(MARKER_COLOUR_SETS):
        raise fail("markers", f"markers must be a colour set 0..{len(MARKER_COLOUR_SETS) - 1} "
                              f"(poulbot.robot.body.MARKER_COLOUR_SETS), got {_shown(markers)}")
    points = {}
    for key in ("start", "goal"):
        value = entry.get(key, "")
        if value and not (isinstance(value, str) and _BASE_NAME.fullmatch(value)):
            raise fail(key, f"{key} {value!r} is not a point name ({', '.join(_POINTS)}, or one of the "
                            f"experiment's points)")
        points[key] = str(value or "")
    if points["start"] and points["start"] == points["goal"]:
        raise fail("goal", f"start and goal are both {points['start']}: a trial would end as it starts (in 0.0 s)")
    parameters = entry.get("parameters") or {}
    if not isinstance(parameters, dict) or not all(_is_argument(v) or isinstance(v, bool) for v in parameters.values()):
        raise fail("parameters", "parameters must be a mapping of names to numbers, texts or booleans")
    return RobotEntry(robot_id, markers, points["start"], points["goal"], dict(parameters))


def _robots(document: dict, check: _Check) -> list[RobotEntry]:
    """The top-level `robots:` list, checked: unique ids, one marker colour set each."""
    raw = document.get("robots")
    if raw is None:
        return []
    if not isinstance(raw, list) or not raw:
        raise check.fail(document, "robots", "robots", "robots must be a non-empty list of robot ids or mappings")
    robots = [_robot_entry(item, index, check, raw) for index, item in enumerate(raw)]
    for index, robot in enumerate(robots):
        for other_index, other in enumerate(robots[:index]):
            if robot.robot_id == other.robot_id:
                raise check.fail(raw, index, f"robots[{index}]", f"robot {robot.robot_id!r} is listed twice "
                                                                 f"(robots[{other_index}])")
            if robot.markers == other.markers:
                raise check.fail(raw, index, f"robots[{index}].markers",
                                 f"{robot.robot_id} has the same marker colours (set {robot.markers}) as "
                                 f"{other.robot_id} (robots[{other_index}]): the detector could not tell them "
                                 f"apart; give each robot its own 'markers' set")
    return robots


def derived_remappings(robot_ids: Sequence[str]) -> list[tuple[str, str]]:
    """A node in a robot's namespace: the shared topics stay global, each robot's own (ROBOT/cmd_vel, as the
    nodes name them) go to /ROBOT/... (its own robot's, and the others' for a node that watches them all)."""
    return ([(topic, f"/{topic}") for topic in SHARED_TOPICS]
            + [(f"{robot}/{topic}", f"/{robot}/{topic}") for robot in robot_ids for topic in ROBOT_TOPICS])


def _robot_parameters(node: NodeSpec, robot: RobotEntry, ids: list[str]) -> dict[str, Any]:
    """What a node run for one robot is given: the behaviour node its robot, start, goal and the robot's
    parameters; another node its robot_id and/or robot_ids (every robot: e.g. the web monitor's arena), where
    its parameter table has them."""
    if node.package == "poulbot_behavior" and node.executable == "behavior":
        return robot.behaviour_parameters()
    module = _node_module({"package": node.package, "executable": node.executable, "plugin": node.plugin})
    known = static_parameter_names(module) if module else None
    given: dict[str, Any] = {}
    if known is None or "robot_id" in known:
        given["robot_id"] = robot.robot_id
    if known is not None and "robot_ids" in known:
        given["robot_ids"] = list(ids)
    return given


def _for_robots(nodes: list[NodeSpec], robots: list[RobotEntry], check: _Check, raw_nodes: list) -> list[NodeSpec]:
    """The nodes with `robots: each` expanded, one per robot; `robots: all` and `robot: ID` given theirs."""
    import dataclasses

    from poulbot.robot.body import MARKER_COLOUR_SETS

    ids = [r.robot_id for r in robots]
    expanded: list[NodeSpec] = []
    for index, node in enumerate(nodes):
        where = f"nodes[{index}]"
        if (node.robots or node.robot) and not robots:
            raise check.fail(raw_nodes[index], "robots" if node.robots else "robot", where,
                             "needs a top-level 'robots:' list (e.g. robots: [poulbot1, poulbot2])")
        if node.robot and node.robot not in ids:
            raise check.fail(raw_nodes[index], "robot", where, f"unknown robot {node.robot!r}"
                                                               f"{did_you_mean(node.robot, ids)}; the robots are "
                                                               f"{', '.join(ids)}")
        if node.robots == "each":
            for robot in robots:
                expanded.append(dataclasses.replace(
                    node, namespace=robot.robot_id, remappings=node.remappings + derived_remappings(ids),
                    parameters=[*node.parameters, _robot_parameters(node, robot, ids)], robots="",
                    robot=robot.robot_id))
            continue
        if node.robots == "all":
            colours = [float(v) for r in robots for marker in MARKER_COLOUR_SETS[r.markers] for v in marker]
            module = _node_module({"package": node.package, "executable": node.executable, "plugin": node.plugin})
            known = static_parameter_names(module) if module else None
            given = {"robot_ids": ids, **({"marker_colours": colours} if known and "marker_colours" in known else {})}
            node = dataclasses.replace(node, parameters=[*node.parameters, given])
        elif node.robot:
            node = dataclasses.replace(node, parameters=[*node.parameters, {"robot_id": node.robot}])
        expanded.append(node)
    return expanded
