"""Experiments declared in YAML: named primitives with their parameters, a state machine whose transitions fire
on named conditions, priority layers above it, trials. A new experiment is a new file, no code. Layout (every
key but `states` optional; see poulbot_behavior/config/experiments/ for the paper's two tests):

    experiment:
      name: leadership_test
      trials: $trials          # 0 = unbounded; a number or a $parameter, as every setting here
      duration_s: 0            # the session ends after this long (0 = when the trials are done)
      start: corner_a          # trial 1 goes from `start` to `goal`; with `alternate`, trial 2 comes back
      goal: corner_b
      alternate: true
      corner_inset_m: 0.3      # corner_a / corner_b: the corners, this far in from both walls
      require_tracking: true   # the safety layer stops the robot when the tracking is stale
    parameters:                # every $name used; the behaviour node makes each a live-tunable parameter
      speed_mps: 0.08          # one of the node's own parameters: its range applies
      my_threshold_m: {value: 0.5, range: [0.0, 3.0], description: "what it is"}   # a new one
    points: {nest: [1.0, 2.0]} # more named points, arena frame (m)
    led_patterns:              # spatial and moving LED patterns (layout: poulbot.robot.led_patterns)
      spin: {rotation: {speed_rps: 0.5}, sectors: [{from_deg: -15, to_deg: 15, colour: [1, 0, 0]}]}
    thresholds:                # named conditions, reported in behavior/status while they hold
      far: robot_group_distance_m > $wait_distance_m
    primitives:                # configured primitives, named for the states
      lead: {primitive: goal_following, target: goal, speed_mps: $speed_mps}
      show: {primitive: colour_pattern, pattern_name: spin}   # names a pattern: shows it (intensity scales it)
    layers:                    # above the state machine, highest first: a layer drives while its condition holds
      - {primitive: obstacle_avoidance, when: obstacle_ahead, hold_s: 0.5}
    initial: heading
    states:
      heading:
        do: [lead, calling]    # configured or bare primitives (at most one moving one)
        transitions:           # checked in order, the first that holds fires
          - {when: at_goal, to: resting, end_trial: true}
          - {when: far, to: waiting}
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping, NoReturn

from poulbot.behavior.conditions import Condition, ConditionError, compile_condition
from poulbot.behavior.primitives import PRIMITIVES, SETTING_RANGES, parameter_names
from poulbot.robot.led_patterns import LedPatternError, LedPatternSpec, patterns_from_dict
from poulbot.yaml_files import read_yaml

# What conditions can measure (the runner fills them at every tick) and the flags it computes.
MEASURES = ("robot_group_distance_m", "group_dispersion_m", "group_count", "elapsed_s", "trial_elapsed_s",
            "session_elapsed_s", "goal_distance_m", "start_distance_m", "trial", "front_range_m", "front_obstacle_m",
            "pose_age_s", "tracking_age_s")  # front_obstacle_m: nearest IR reading ahead that is not a wall
FLAGS = ("done", "at_goal", "group_near", "group_known", "obstacle_ahead")
SETTINGS = {"trials": 0, "duration_s": 0.0, "start": "corner_a", "goal": "corner_b", "alternate": True,
            "corner_inset_m": 0.3, "require_tracking": True}
BUILTIN_POINTS = ("corner_a", "corner_b", "centre", "goal", "start")


class ExperimentError(ValueError):
    """An experiment file that cannot be used; the message names the file, the place and what to write."""


@dataclass(frozen=True)
class ExtraParameter:
    """A parameter the experiment declares itself (not one of the behaviour node's own)."""

    name: str
    value: Any
    range: tuple[float, float] | None
    description: str
    choices: tuple[str, ...] | None = None  # a text naming one of these (e.g. the point a trial starts from)


@dataclass
class PrimitiveSpec:
    name: str                     # as referred to in `do:` (the configured name, or the primitive's)
    primitive: str                # key of PRIMITIVES
    settings: dict[str, Any]      # field -> literal or "$parameter"
    target: str | None = None     # named point (goal_following)


@dataclass
class Transition:
    when: Condition
    to: str
    end_trial: bool = False
    start_trial: bool = False


@dataclass
class StateSpec:
    name: str
    do: list[PrimitiveSpec]
    transitions: list[Transition]

    @property
    def motion(self) -> PrimitiveSpec | None:
        return next((p for p in self.do if PRIMITIVES[p.primitive].kind == "motion"), None)


@dataclass
class LayerSpec:
    primitive: PrimitiveSpec
    when: Condition
    hold_s: float = 0.5  # keeps driving this long after its condition stops holding (no stutter at a threshold)


@dataclass
class Experiment:
    name: str
    description: str
    settings: dict[str, Any]
    parameters: dict[str, Any]               # name -> value (the experiment's defaults)
    extra_parameters: dict[str, ExtraParameter]
    points: dict[str, tuple[float, float]]
    thresholds: dict[str, Condition]
    layers: list[LayerSpec]
    initial: str
    states: dict[str, StateSpec]
    source: str = ""
    led_patterns: dict[str, LedPatternSpec] = field(default_factory=dict)  # `led_patterns:`, by name

    @classmethod
    def load(cls, path: str | Path) -> "Experiment":
        document = read_yaml(path, ExperimentError, "experiment")
        return cls.from_dict(document, str(path))

    @classmethod
    def from_dict(cls, document: Any, source: str = "<experiment>") -> "Experiment":
        try:
            return _Parser(source).experiment(document)
        except ConditionError as error:
            raise ExperimentError(f"{source}: {error}") from None

    @classmethod
    def single(cls, primitive: str, settings: Mapping[str, Any] | None = None,
               ranges: Mapping[str, tuple[float, float]] | None = None) -> "Experiment":
        """A one-state experiment running one primitive (SetBehavior), with literal settings, each checked for
        its type and range (`check_settings`; `ranges`: the behaviour node's parameter ranges)."""
        if primitive in PRIMITIVES:
            settings = check_settings(primitive, settings or {}, ranges)
        return cls.from_dict({"experiment": {"name": f"manual_{primitive}", "require_tracking": False},
                              "initial": primitive,
                              "states": {primitive: {"do": [{"primitive": primitive, **dict(settings or {})}]}}},
                             f"<manual {primitive}>")

    def referenced_parameters(self) -> set[str]:
        names = {v[1:] for v in self.settings.values() if isinstance(v, str) and v.startswith("$")}
        specs = [layer.primitive for layer in self.layers] + [p for s in self.states.values() for p in s.do]
        for spec in specs:
            names |= {v[1:] for v in spec.settings.values() if isinstance(v, str) and v.startswith("$")}
        return names


class _Parser:
    def __init__(self, source: str):
        self.source = source

    def fail(self, where: str, problem: str) -> NoReturn:
        raise ExperimentError(f"{self.source}: {where}: {problem}")

    def mapping(self, value, where: str) -> dict:
        if value is None:
            return {}
        if not isinstance(value, dict):
            self.fail(where, f"expected a mapping, got {type(value).__name__} {value!r}")
        return value

    def experiment(self, document) -> Experiment:
        """The whole document, section by section; the first problem found is an ExperimentError."""
        document = self.mapping(document, "top level")
        unknown = set(document) - {"experiment", "parameters", "points", "thresholds", "primitives", "layers",
                                   "initial", "states", "led_patterns"}
        if unknown:
            self.fail("top level", f"unknown keys {sorted(unknown)}")
        try:
            self.led_patterns = patterns_from_dict(document.get("led_patterns"), self.source)
        except LedPatternError as error:
            raise ExperimentError(str(error)) from None
        header = self.mapping(document.get("experiment"), "experiment")
        name = str(header.get("name") or Path(self.source).stem)
        settings = self.settings_section(header)
        self.parameters, self.extras = self.parameter_section(self.mapping(document.get("parameters"), "parameters"))
        for key, value in settings.items():
            self.check_value(value, f"experiment.{key}")
        self.points = self.points_section(self.mapping(document.get("points"), "points"), settings)
        self.thresholds = {}
        for threshold, text in self.mapping(document.get("thresholds"), "thresholds").items():
            self.thresholds[str(threshold)] = self.condition(text, f"thresholds.{threshold}")
        self.configured = {}
        for configured, body in self.mapping(document.get("primitives"), "primitives").items():
            self.configured[str(configured)] = self.primitive(body, f"primitives.{configured}", str(configured))
        layers = [self.layer(layer, f"layers[{index}]") for index, layer in enumerate(document.get("layers") or [])]
        states = self.states_section(self.mapping(document.get("states"), "states"))
        initial = str(document.get("initial") or next(iter(states)))
        if initial not in states:
            self.fail("initial", f"unknown state '{initial}' (states: {', '.join(states)})")
        return Experiment(name, str(header.get("description", "")), settings, self.parameters, self.extras,
                          self.points, self.thresholds, layers, initial, states, self.source, self.led_patterns)

    def settings_section(self, header: dict) -> dict:
        """SETTINGS with the experiment header's values (its name and description aside)."""
        settings = dict(SETTINGS)
        for key, value in header.items():
            if key in ("name", "description"):
                continue
            if key not in SETTINGS:
                self.fail("experiment", f"unknown setting '{key}' (settings: name, description, "
                                        f"{', '.join(SETTINGS)})")
            settings[key] = value
        return settings

    def points_section(self, section: dict, settings: dict) -> dict[str, tuple[float, float]]:
        """The named points ([x, y] in metres); the start and goal settings must name one."""
        points = {}
        for point, xy in section.items():
            if (not isinstance(xy, (list, tuple)) or len(xy) != 2
                    or not all(isinstance(c, (int, float)) and math.isfinite(c) for c in xy)):
                self.fail(f"points.{point}", f"expected [x, y] in metres, got {xy!r}")
            points[str(point)] = (float(xy[0]), float(xy[1]))
        known = set(points) | {"corner_a", "corner_b", "centre"}
        for key in ("start", "goal"):
            value = settings[key]
            name = value[1:] if isinstance(value, str) and value.startswith("$") else None
            if name is not None:  # a parameter naming the point, e.g. each robot its own start and goal
                value = self.parameters.get(name)
            if not isinstance(value, str) or value not in known:
                self.fail(f"experiment.{key}", f"'{value}' is not a point (corner_a, corner_b, centre, "
                                               f"or one under points:)")
            if name is not None and name in self.extras:  # live changes limited to the points
                self.extras[name] = dataclasses.replace(self.extras[name], choices=tuple(sorted(known)))
        return points

    def layer(self, layer, where: str) -> LayerSpec:
        """One priority layer: a motion primitive, the condition under which it drives, and its hold time."""
        layer = dict(self.mapping(layer, where))
        if "when" not in layer:
            self.fail(where, "needs 'when:' (the condition under which the layer drives)")
        when = self.condition(layer.pop("when"), f"{where}.when")
        hold_s = layer.pop("hold_s", 0.5)
        if not isinstance(hold_s, (int, float)) or hold_s < 0:
            self.fail(f"{where}.hold_s", f"expected seconds >= 0, got {hold_s!r}")
        spec = self.primitive(layer, where)
        if PRIMITIVES[spec.primitive].kind != "motion":
            self.fail(where, f"'{spec.primitive}' does not move the robot: a layer must")
        return LayerSpec(spec, when, float(hold_s))

    def states_section(self, states_doc: dict) -> dict:
        """The states (at least one), each transition going to one of them."""
        if not states_doc:
            self.fail("states", "an experiment needs at least one state")
        states = {}
        for state_name, body in states_doc.items():
            states[str(state_name)] = self.state(str(state_name), self.mapping(body, f"states.{state_name}"))
        for state in states.values():
            for index, transition in enumerate(state.transitions):
                if transition.to not in states:
                    self.fail(f"states.{state.name}.transitions[{index}]",
                              f"goes to unknown state '{transition.to}' (states: {', '.join(states)})")
        return states

    def parameter_section(self, section: dict):
        values, extras = {}, {}
        for name, body in section.items():
            name = str(name)
            if isinstance(body, dict):
                unknown = set(body) - {"value", "range", "description"}
                if unknown or "value" not in body:
                    self.fail(f"parameters.{name}", "write a value, or {value: V, range: [LOW, HIGH], "
                                                    "description: TEXT}")
                value, bounds = body["value"], body.get("range")
                if bounds is not None:
                    if (not isinstance(bounds, (list, tuple)) or len(bounds) != 2
                            or not all(isinstance(b, (int, float)) for b in bounds) or bounds[0] > bounds[1]):
                        self.fail(f"parameters.{name}.range", f"expected [low, high], got {bounds!r}")
                    if not isinstance(value, (int, float)) or not bounds[0] <= value <= bounds[1]:
                        self.fail(f"parameters.{name}", f"value {value!r} outside its range {list(bounds)}")
                    bounds = (bounds[0], bounds[1])
                extras[name] = ExtraParameter(name, value, bounds, str(body.get("description", "")))
            else:
                value = body
            if not isinstance(value, (bool, int, float, str)):
                self.fail(f"parameters.{name}", f"a parameter is a number, a bool or a text, got {value!r}")
            values[name] = value
        return values, extras

    def check_value(self, value, where: str) -> None:
        if isinstance(value, str) and value.startswith("$") and value[1:] not in self.parameters:
            self.fail(where, f"'{value}' is not declared under parameters: (declared: "
                             f"{', '.join(sorted(self.parameters)) or 'none'})")

    def condition(self, text, where: str) -> Condition:
        try:
            return compile_condition(text, MEASURES, set(FLAGS) | set(getattr(self, "thresholds", {})),
                                     self.parameters)
        except ConditionError as error:
            self.fail(where, str(error))

    def primitive(self, body, where: str, name: str | None = None) -> PrimitiveSpec:
        if isinstance(body, str):
            body = {"primitive": body}
        body = dict(self.mapping(body, where))
        primitive = body.pop("primitive", None)
        if primitive not in PRIMITIVES:
            self.fail(where, f"unknown primitive {primitive!r} (primitives: {', '.join(PRIMITIVES)})")
        target = body.pop("target", None)
        if target is not None:
            if primitive != "goal_following":
                self.fail(where, f"'target' is for goal_following, not {primitive}")
            if target not in set(self.points) | set(BUILTIN_POINTS):
                self.fail(f"{where}.target", f"'{target}' is not a point ({', '.join(BUILTIN_POINTS)}, or one "
                                             f"under points:)")
        allowed = [n for n in parameter_names(primitive) if n != "target_m"]
        for key, value in body.items():
            if key not in allowed:
                self.fail(where, f"{primitive} has no parameter '{key}' (parameters: {', '.join(allowed)})")
            self.check_value(value, f"{where}.{key}")
        if primitive == "goal_following" and target is None:
            target = "goal"
        if primitive == "colour_pattern" and self.led_patterns:
            body["led_patterns"] = self.led_patterns  # (looked up by pattern_name as it runs: it may be a $parameter)
        return PrimitiveSpec(name or primitive, primitive, body, target)

    def state(self, name: str, body: dict) -> StateSpec:
        where = f"states.{name}"
        unknown = set(body) - {"do", "transitions"}
        if unknown:
            self.fail(where, f"unknown keys {sorted(unknown)} (a state has do: and transitions:)")
        do = []
        for index, item in enumerate(body.get("do") or ["stop"]):
            if isinstance(item, str) and item in self.configured:
                do.append(self.configured[item])
            else:
                do.append(self.primitive(item, f"{where}.do[{index}]"))
        if sum(PRIMITIVES[p.primitive].kind == "motion" for p in do) > 1:
            self.fail(f"{where}.do", "at most one moving primitive per state (use layers: for priorities)")
        transitions = []
        for index, item in enumerate(body.get("transitions") or []):
            item_where = f"{where}.transitions[{index}]"
            item = self.mapping(item, item_where)
            unknown = set(item) - {"when", "to", "end_trial", "start_trial"}
            if unknown or "when" not in item or "to" not in item:
                self.fail(item_where, "write {when: CONDITION, to: STATE} (optional end_trial, start_trial)")
            transitions.append(Transition(self.condition(item["when"], f"{item_where}.when"), str(item["to"]),
                                          bool(item.get("end_trial", False)), bool(item.get("start_trial", False))))
        return StateSpec(name, do, transitions)


def field_types(primitive: str) -> dict[str, type]:
    """Type of each settable field of a primitive (from its default), to convert parameter values."""
    cls = PRIMITIVES[primitive].Params
    return {f.name: type(getattr(cls(), f.name)) if f.name != "arena" else object for f in fields(cls)}



def setting_range(primitive: str, name: str,
                  ranges: Mapping[str, tuple[float, float]] | None = None) -> tuple[float, float] | None:
    """The accepted range of a primitive's setting: the node parameter's of the same name, else the primitive's."""
    if ranges and name in ranges:
        return ranges[name]
    return SETTING_RANGES.get(primitive, {}).get(name)


def check_settings(primitive: str, settings: Mapping[str, Any],
                   ranges: Mapping[str, tuple[float, float]] | None = None) -> dict[str, Any]:
    """Literal settings of a primitive, of its fields' types (an int for a float is converted) and within their
    ranges; ExperimentError naming the setting, the value and what is accepted otherwise."""
    types = field_types(primitive)
    checked = {}
    for name, value in settings.items():
        kind = types.get(name)
        if kind is None or name == "target_m":
            continue  # the parser names the unknown ones, with the primitive's parameters
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if kind in (bool, int, float, str) and type(value) is not kind:
            article = {bool: "true or false", int: "an integer", float: "a number", str: "a text"}[kind]
            raise ExperimentError(f"{primitive}: {name} must be {article}, got {value!r}")
        if kind in (int, float):
            bounds = setting_range(primitive, name, ranges)
            if not math.isfinite(value):
                raise ExperimentError(f"{primitive}: {name} = {value!r} is not a finite number")
            if bounds is not None and not bounds[0] <= value <= bounds[1]:
                raise ExperimentError(f"{primitive}: {name} = {value!r} is outside its range "
                                      f"[{bounds[0]:g}, {bounds[1]:g}]")
        checked[name] = value
    return {**settings, **checked}
