"""Runs an Experiment (poulbot.behavior.experiment) on one robot, one control tick at a time:

    safety layer  >  priority layers (e.g. obstacle avoidance)  >  the state machine's current state

then the speed and acceleration caps. Parameters are read from a live mapping at every tick (`values`, the
behaviour node's parameter table), so a change applies at the next tick. Every change worth recording (session
and trial start and end, behaviour changes, thresholds crossed, safety stops, calls) comes out as an Event."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from poulbot.arena import Arena
from poulbot.behavior.experiment import Experiment, ExperimentError, PrimitiveSpec, StateSpec, field_types
from poulbot.behavior.primitives import PRIMITIVES, Calling, Primitive, make_primitive
from poulbot.behavior.proximity import non_wall_ranges, sector
from poulbot.behavior.safety import CommandLimiter, LimiterParams, SafetyLayer, SafetyParams
from poulbot.behavior.types import CallCommand, Command, EventKind, LedCommand, Observation

# Parameters some flags and the safety layer read from `values` when present (else these defaults).
FLAG_DEFAULTS = {"arrival_radius_m": 0.15, "group_near_m": 0.35, "avoid_distance_m": 0.10}
FRONT_HALF_WIDTH_RAD = 1.2
EVENT_KINDS = tuple(EventKind)  # every kind an Event can have (the node adds none of its own)
LEDS_OFF = LedCommand("off", (0.0, 0.0, 0.0), 0.0, 0.0)


@dataclass
class Event:
    kind: EventKind
    description: str
    data: dict[str, str] = field(default_factory=dict)


@dataclass
class Status:
    experiment: str = ""
    phase: str = "idle"
    active_primitive: str = "stop"
    trial: int = 0
    trials_total: int = 0
    phase_elapsed_s: float = 0.0
    robot_group_distance_m: float = math.nan
    group_dispersion_m: float = math.nan
    thresholds_crossed: list[str] = field(default_factory=list)
    running: bool = False
    safety_stop: bool = False
    safety_reason: str = ""


@dataclass
class Decision:
    linear_mps: float
    angular_radps: float
    leds: LedCommand | None
    calls: list[CallCommand]
    events: list[Event]
    status: Status


class ExperimentRunner:
    def __init__(self, experiment: Experiment, values: Mapping[str, Any] | None = None, arena: Arena | None = None,
                 seed: int = 0):
        self.experiment = experiment
        self.values = values if values is not None else dict(experiment.parameters)
        missing = experiment.referenced_parameters() - set(self.values)
        if missing:
            raise ExperimentError(f"{experiment.source}: no value for {sorted(missing)}: declare them under "
                                  f"parameters:")
        self.arena = arena or Arena()
        self.seed = seed
        self.safety = SafetyLayer(SafetyParams(arena=self.arena))
        self.limiter = CommandLimiter(LimiterParams())
        self.layers = [(layer, self._make(layer.primitive)) for layer in experiment.layers]
        self.phase = "idle"
        self.state: StateSpec | None = None
        self.primitives: list[tuple[PrimitiveSpec, Primitive]] = []
        self.active_layer: str | None = None
        self.layer_clear_s = 0.0
        self.trial = 0
        self.session_elapsed_s = self.trial_elapsed_s = self.state_elapsed_s = 0.0
        self.safety_reason = ""
        self.trials_done = 0
        self.trial_open = False
        self.crossed: set[str] = set()
        self._events: list[Event] = []
        self._calls: list[CallCommand] = []
        self._leds: LedCommand | None = None

    # --- settings and points -------------------------------------------------------------------------------
    def setting(self, key: str):
        value = self.experiment.settings[key]
        if isinstance(value, str) and value.startswith("$"):
            return self.values[value[1:]]
        return value

    @property
    def trials_total(self) -> int:
        return int(self.setting("trials"))

    def point(self, name: str) -> np.ndarray:
        size, inset = self.arena.size_m, float(self.setting("corner_inset_m"))
        if name in ("goal", "start"):
            start, goal = self.setting("start"), self.setting("goal")
            if self.setting("alternate") and self.trial % 2 == 0 and self.trial > 0:
                start, goal = goal, start
            name = goal if name == "goal" else start
        if name == "corner_a":
            return np.array([inset, inset])
        if name == "corner_b":
            return np.array([size - inset, size - inset])
        if name == "centre":
            return np.array([size / 2, size / 2])
        return np.array(self.experiment.points[name])

    # --- primitives ------------------------------------------------------------------------------------------
    def _resolve(self, spec: PrimitiveSpec) -> dict[str, Any]:
        types = field_types(spec.primitive)
        resolved = {}
        for key, value in spec.settings.items():
            if isinstance(value, str) and value.startswith("$"):
                value = self.values[value[1:]]
            kind = types.get(key, object)
            resolved[key] = kind(value) if kind in (bool, int, float, str) else value
        if spec.primitive == "random_walk":
            resolved.setdefault("seed", self.seed)
        return resolved

    def _make(self, spec: PrimitiveSpec) -> Primitive:
        return make_primitive(spec.primitive, self._resolve(spec), self.arena)

    def _retune(self, spec: PrimitiveSpec, primitive: Primitive) -> None:
        for key, value in self._resolve(spec).items():
            if key != "seed":
                setattr(primitive.params, key, value)
        if spec.target is not None:
            primitive.params.target_m = tuple(self.point(spec.target))

    def _apply_safety_values(self) -> None:
        for params in (self.safety.params, self.limiter.params):
            for name in params.__dataclass_fields__:
                if name in self.values and name not in ("arena", "require_tracking"):
                    setattr(params, name, float(self.values[name]))
        self.safety.params.require_tracking = bool(self.setting("require_tracking"))

    # --- session ---------------------------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self.phase not in ("idle", "finished")

    def start(self) -> None:
        self.session_elapsed_s = 0.0
        self.trial = 1
        self.trials_done = 0
        self.trial_elapsed_s = 0.0
        self.crossed = set()
        self.active_layer, self.layer_clear_s = None, 0.0
        self.phase = "starting"
        total = self.trials_total
        self._event(EventKind.SESSION_START, f"session start: {self.experiment.name}"
                    + (f", {total} trial(s)" if total else ""), experiment=self.experiment.name)
        self._start_trial_event()
        self._enter(self.experiment.initial)
        self._refuse_a_trial_that_ends_as_it_starts()

    def _refuse_a_trial_that_ends_as_it_starts(self) -> None:
        """A start within arrival_radius_m of the goal would end every trial "done in 0.0 s": the session stops
        at once, the trial unfinished, with the reason and what to change (not counted as a trial done)."""
        states = self.experiment.states.values()
        heads_for_goal = any(spec.target == "goal" for state in states for spec in state.do) or any(
            "goal" in transition.when.text for state in states for transition in state.transitions)
        if not heads_for_goal:  # e.g. the individual test: its start and goal do not matter
            return
        start, goal = self.point("start"), self.point("goal")
        radius_m = float(self.values.get("arrival_radius_m", FLAG_DEFAULTS["arrival_radius_m"]))
        gap_m = float(np.hypot(*(goal - start)))
        if gap_m < radius_m:
            self.stop(f"refused: the start ({self.setting('start')}) and the goal ({self.setting('goal')}) are "
                      f"{gap_m:.2f} m apart, within arrival_radius_m = {radius_m:g} m, so every trial would end as "
                      f"it starts; give the robot a start and a goal apart (start_point / goal_point)")

    def stop(self, reason: str, completed: bool = False) -> None:
        """End the session; an open trial ends with it, `completed` when its end is the session's (a timed
        experiment), unfinished otherwise."""
        if not self.running:
            return
        self._leave_state()
        if self.trial_open:
            self.trial_open = False
            self.trials_done += int(completed)
            self._event(EventKind.TRIAL_END, f"trial {self.trial} " + ("done" if completed else "ended unfinished")
                        + f" ({reason})", trial=str(self.trial), reason=reason, completed=str(completed).lower(),
                        duration_s=f"{self.trial_elapsed_s:.2f}")
        self._leds = LEDS_OFF
        self.phase, self.state, self.primitives = "finished", None, []
        self._event(EventKind.SESSION_END, f"session end: {reason}", reason=reason, trials_done=str(self.trials_done))

    def jump(self, state: str) -> None:
        """Switch to a state of the experiment now (SetBehavior)."""
        if state not in self.experiment.states:
            raise ExperimentError(f"{self.experiment.name} has no state '{state}' (states: "
                                  f"{', '.join(self.experiment.states)})")
        if not self.running:
            self.start()
        self._enter(state)

    def _start_trial_event(self) -> None:
        self.trial_open = True
        goal = self.point("goal")
        self._event(EventKind.TRIAL_START, f"trial {self.trial} start"
                    + (f"/{self.trials_total}" if self.trials_total else "")
                    + f", towards ({goal[0]:.2f}, {goal[1]:.2f})", trial=str(self.trial),
                    goal_x_m=f"{goal[0]:.3f}", goal_y_m=f"{goal[1]:.3f}")

    def _leave_state(self) -> None:
        for _spec, primitive in self.primitives:
            call = primitive.stop_command().call if isinstance(primitive, Calling) else None
            if call is not None:
                self._calls.append(call)

    def _enter(self, name: str) -> None:
        previous = self.state.name if self.state else ""
        self._leave_state()
        self.state = self.experiment.states[name]
        self.phase = name
        self.state_elapsed_s = 0.0
        self.primitives = [(spec, self._make(spec)) for spec in self.state.do]
        doing = " + ".join(spec.name for spec in self.state.do)
        self._event(EventKind.BEHAVIOR_CHANGE, f"{previous or 'start'} -> {name} ({doing})", **{
            "from": previous, "to": name, "primitive": self._state_motion_name()})

    def _state_motion_name(self) -> str:
        motion = self.state.motion if self.state else None
        return motion.primitive if motion else "stop"

    def note(self, description: str, **data: str) -> None:
        """An operator's note, kept in the record with the next decision's events."""
        self._event(EventKind.INFO, description, **data)

    def _event(self, kind: EventKind, description: str, **data: str) -> None:
        self._events.append(Event(EventKind(kind), description, {k: str(v) for k, v in data.items()}))

    # --- the tick --------------------------------------------------------------------------------------------
    def measures(self, observation: Observation) -> tuple[dict[str, float], dict[str, bool]]:
        pose = observation.pose
        goal, start = self.point("goal"), self.point("start")
        distance = (lambda p: float(np.hypot(*(p - pose[:2])))) if pose is not None else (lambda p: math.nan)
        front = sector(observation.ir_bearings_rad, 0.0, FRONT_HALF_WIDTH_RAD)
        measures = {
            "robot_group_distance_m": float(observation.robot_group_distance_m),
            "group_dispersion_m": float(observation.group_dispersion_m),
            "group_count": float(observation.group_count),
            "elapsed_s": self.state_elapsed_s, "trial_elapsed_s": self.trial_elapsed_s,
            "session_elapsed_s": self.session_elapsed_s,
            "goal_distance_m": distance(goal), "start_distance_m": distance(start), "trial": float(self.trial),
            "front_range_m": float(np.min(np.where(front, observation.ir_ranges_m, np.inf))),
            "front_obstacle_m": float(np.min(np.where(front, self._non_wall(observation), np.inf))),
            "pose_age_s": observation.pose_age_s, "tracking_age_s": observation.tracking_age_s,
        }
        value = lambda name: float(self.values.get(name, FLAG_DEFAULTS[name]))  # noqa: E731
        motion = next((p for s, p in self.primitives if PRIMITIVES[s.primitive].kind == "motion"), None)
        flags = {
            "done": bool(motion is not None and motion.done),
            "at_goal": measures["goal_distance_m"] < value("arrival_radius_m"),
            "group_near": measures["robot_group_distance_m"] < value("group_near_m"),
            "group_known": observation.group_known,
            "obstacle_ahead": measures["front_range_m"] < value("avoid_distance_m"),
        }
        for name, condition in self.experiment.thresholds.items():
            flags[name] = condition(measures, flags, self.values)
        return measures, flags

    def _non_wall(self, observation: Observation) -> np.ndarray:
        p = self.safety.params
        return non_wall_ranges(observation.ir_ranges_m, observation.ir_bearings_rad, observation.pose, self.arena,
                               p.body_radius_m, p.wall_tolerance_m)

    def step(self, observation: Observation, dt_s: float, emergency_stop: bool = False,
             paused: bool = False) -> Decision:
        """One control tick: the safety verdict, the session's clocks, thresholds and transitions, then the
        layers' or the state's command under the speed and acceleration caps."""
        self._apply_safety_values()
        verdict = self.safety.check(observation, emergency_stop, dt_s) if self.running or emergency_stop else None
        reason = verdict.reason if verdict else ""
        self._safety_events(reason)
        status = Status(experiment=self.experiment.name, phase=self.phase, trial=self.trial,
                        trials_total=self.trials_total, robot_group_distance_m=observation.robot_group_distance_m,
                        group_dispersion_m=observation.group_dispersion_m, running=self.running and not paused,
                        safety_stop=bool(reason), safety_reason=reason)
        if not self.running or paused or (verdict and verdict.halt):
            return self._decision(*self.limiter.stop(), status)
        self.session_elapsed_s += dt_s
        self.trial_elapsed_s += dt_s
        self.state_elapsed_s += dt_s
        if self._duration_reached():
            status.phase, status.running = self.phase, False
            return self._decision(*self.limiter.stop(), status)
        measures, flags = self.measures(observation)
        crossed = self._threshold_events(measures, flags)
        self._transitions(measures, flags)
        if not self.running:  # the last trial ended
            status.phase, status.running, status.trial = self.phase, False, self.trial
            return self._decision(*self.limiter.stop(), status)
        command, active = self._command(observation, flags, dt_s)
        status.phase, status.trial, status.active_primitive = self.phase, self.trial, active
        status.phase_elapsed_s, status.thresholds_crossed = self.state_elapsed_s, sorted(crossed)
        return self._decision(*self._capped(command, verdict, observation, dt_s), status)

    def _safety_events(self, reason: str) -> None:
        """A safety stop that starts or clears is an event."""
        if reason != self.safety_reason:
            if reason:
                self._event(EventKind.SAFETY_STOP, f"safety stop: {reason}", reason=reason)
            else:
                self._event(EventKind.SAFETY_CLEAR, f"safety stop cleared ({self.safety_reason})",
                            reason=self.safety_reason)
            self.safety_reason = reason

    def _duration_reached(self) -> bool:
        """The session's duration (duration_s > 0) is over: the session stops."""
        duration = float(self.setting("duration_s"))
        if not (duration > 0 and self.session_elapsed_s >= duration):
            return False
        # A timed experiment whose states never end a trial (the individual test) completes its trial here.
        timed = not any(t.end_trial for state in self.experiment.states.values() for t in state.transitions)
        self.stop(f"duration of {duration:g} s reached", completed=timed)
        return True

    def _threshold_events(self, measures: dict[str, float], flags: dict[str, bool]) -> set[str]:
        """The thresholds that hold now; each one that did not at the last tick is an event."""
        crossed = {name for name in self.experiment.thresholds if flags[name]}
        for name in sorted(crossed - self.crossed):
            self._event(EventKind.THRESHOLD_CROSSED, f"threshold crossed: {name} "
                        f"({self.experiment.thresholds[name].text})", threshold=name,
                        robot_group_distance_m=f"{measures['robot_group_distance_m']:.3f}",
                        group_dispersion_m=f"{measures['group_dispersion_m']:.3f}")
        self.crossed = crossed
        return crossed

    def _command(self, observation: Observation, flags: dict[str, bool], dt_s: float) -> tuple[Command, str]:
        """(command, the primitive that gave it): a priority layer's if one drives, else the state's motion.
        Every primitive of the state steps either way (its LEDs and calls go out)."""
        for spec, primitive in self.primitives:
            self._retune(spec, primitive)
        command, active = self._layer_command(observation, flags, dt_s)
        state_motion = None
        for _spec, primitive in self.primitives:
            answer = primitive.step(observation, dt_s)
            if answer.has_motion and state_motion is None:
                state_motion = answer
            if answer.leds is not None:
                self._leds = answer.leds
            if answer.call is not None:
                self._calls.append(answer.call)
                if answer.call.play:
                    self._event(EventKind.CALL, f"call: {answer.call.sound_name}", sound=answer.call.sound_name,
                                volume=f"{answer.call.volume:.2f}")
        if command is None:
            command, active = state_motion or Command.stop(), self._state_motion_name()
        return command, active

    def _capped(self, command: Command, verdict, observation: Observation, dt_s: float) -> tuple[float, float]:
        """(linear, angular) of the command under the safety verdict and the speed and acceleration caps."""
        if verdict and verdict.no_advance:
            return self.limiter.stop(keep_angular_radps=command.angular_radps, dt_s=dt_s)
        # Near a chick ahead the forward speed is scaled down; slowing for it is braking, not rate-limited.
        linear_mps = command.linear_mps or 0.0  # a command without motion stands still
        if linear_mps > 0:
            linear_mps = command.linear_mps = linear_mps * self.safety.speed_factor(observation)
            self.limiter.velocity[0] = min(self.limiter.velocity[0], linear_mps)
        return self.limiter.limit(linear_mps, command.angular_radps or 0.0, dt_s)

    def _transitions(self, measures: dict[str, float], flags: dict[str, bool]) -> None:
        if self.state is None:  # not running: no state to leave
            return
        for transition in self.state.transitions:
            if not transition.when(measures, flags, self.values):
                continue
            if transition.end_trial:
                self.trials_done += 1
                self.trial_open = False
                self._event(EventKind.TRIAL_END, f"trial {self.trial} done in {self.trial_elapsed_s:.1f} s "
                            f"({transition.when.text})", trial=str(self.trial),
                            duration_s=f"{self.trial_elapsed_s:.2f}", completed="true")
                if self.trials_total and self.trial >= self.trials_total:
                    self.stop(f"all {self.trials_total} trials done")
                    return
            if transition.start_trial:
                self.trial += 1
                self.trial_elapsed_s = 0.0
                self._start_trial_event()
            self._enter(transition.to)
            return

    def _layer_command(self, observation: Observation, flags: dict[str, bool], dt_s: float):
        """The first layer whose condition holds drives; the active one keeps driving for its hold_s after its
        condition stops holding."""
        measures = self.measures(observation)[0] if self.layers else {}
        chosen = None
        for layer, primitive in self.layers:
            if layer.when(measures, flags, self.values):
                chosen = (layer, primitive)
                break
        if chosen is None and self.active_layer is not None:
            layer, primitive = next((lp for lp in self.layers if lp[0].primitive.name == self.active_layer))
            self.layer_clear_s += dt_s
            if self.layer_clear_s < layer.hold_s:
                chosen = (layer, primitive)
        elif chosen is not None:
            self.layer_clear_s = 0.0
        if chosen is None:
            if self.active_layer is not None:
                self._event(EventKind.BEHAVIOR_CHANGE, f"layer {self.active_layer} releases", layer=self.active_layer,
                            active="false")
                self.active_layer = None
            return None, None
        layer, primitive = chosen
        if self.active_layer != layer.primitive.name:
            primitive.reset()
            self._event(EventKind.BEHAVIOR_CHANGE, f"layer {layer.primitive.name} takes over ({layer.when.text})",
                        layer=layer.primitive.name, active="true")
            self.active_layer = layer.primitive.name
        self._retune(layer.primitive, primitive)
        return primitive.step(observation, dt_s), layer.primitive.primitive

    def _decision(self, linear: float, angular: float, status: Status) -> Decision:
        decision = Decision(linear, angular, self._leds, self._calls, self._events, status)
        self._leds, self._calls, self._events = None, [], []
        return decision
