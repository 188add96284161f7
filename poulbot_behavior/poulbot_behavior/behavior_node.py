"""behavior: drives one robot through an experiment declared in YAML (poulbot.behavior: primitives, a state
machine on named conditions, priority layers, the safety layer and the speed and acceleration caps).

Subscribes `vision/robots` (its pose), `tracking/group`, `tracking/chicks`, `<robot>/proximity`, `<robot>/state`;
publishes `<robot>/cmd_vel`, `<robot>/leds`, `<robot>/call`, `behavior/status` at every tick and
`experiment/events` (transient local) at every change. Services: `behavior/emergency_stop` and `behavior/pause`
(std_srvs/SetBool), `behavior/set_behavior` (SetBehavior), `experiment/start` (StartExperiment),
`experiment/stop` (StopExperiment). Every parameter the experiment uses is a live-tunable parameter of this node,
with its range; the experiment file gives its values, a params file or `-p` overrides them.

Inputs are checked where they enter, and every refusal is counted in /diagnostics (node_health): a value the
loop cannot use (poulbot.behavior.inputs: NaN, infinite or far-off positions, malformed arrays), a stamp not
accepted by time sanity (poulbot.tooling.message_time: in the future beyond `future_stamp_tolerance_s`, not a
time, jumping backwards, or before the clock runs), and a service request outside the parameters' ranges and
types. The ages the safety layer reads are the times since the last accepted message of each input, on this
node's clock (sim time under use_sim_time), never less, so that no stamp can make stale data look fresh."""
from __future__ import annotations

import collections
import csv
import dataclasses
import math
import re
from datetime import datetime, timezone
from pathlib import Path

import yaml
from geometry_msgs.msg import Twist
from poulbot_msgs.msg import (BehaviorStatus, ChickCall, ExperimentEvent, GroupState, LedPattern, Proximity,
                              RobotDetectionArray, RobotState, SoundCall, TrackedChickArray)
from poulbot_msgs.srv import SetBehavior, StartExperiment, StopExperiment
from rclpy.node import Node
from std_srvs.srv import SetBool

from poulbot.behavior.experiment import Experiment, ExperimentError
from poulbot.behavior.inputs import InputRefused
from poulbot.behavior.primitives import PRIMITIVES
from poulbot.behavior.runner import ExperimentRunner
from poulbot.behavior.types import EventKind, Observation
from poulbot.tooling.config_files import named_config_file
from poulbot.tooling.message_time import FUTURE_TOLERANCE_S, Refusal, StampedInput, stamp_seconds
from poulbot.tooling.node_health import health_of
from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import command_qos, event_qos, sensor_qos, state_qos
from poulbot.tooling.ros_params import ParamSpec, ParameterError, ParameterNode
from poulbot_behavior.conversions import (call_message, chick_positions, decision_input_stamp,
                                          distress_call_position, event_message,
                                          group_measures, led_message, proximity_arrays, robot_pose,
                                          status_message, twist)

EXPERIMENT = ParamSpec("experiment", "individual_test", "experiment YAML: a path, or the name of one in "
                       "poulbot_behavior's config/experiments/ (its values are this node's defaults)", read_only=True)
PARAMETERS = [
    EXPERIMENT,
    ParamSpec("robot_id", "poulbot1", "namespace of the robot to drive", read_only=True),
    ParamSpec("control_rate_hz", 20.0, "rate of the control loop", range=(1.0, 50.0), read_only=True),
    ParamSpec("tick_on_pose", True, "also decide at once on each new pose and group state (camera frame to command "
              "latency)",
              read_only=True),
    ParamSpec("autostart", True, "start the experiment at once (else on experiment/start)", read_only=True),
    ParamSpec("seed", 0, "seed of the random walk", range=(0, 2**31 - 1), read_only=True),
    ParamSpec("trace_csv", "", "write every decision (pose, group, phase, command) to this CSV (empty = none)",
              read_only=True),
    # Motion.
    ParamSpec("speed_mps", 0.08, "cruising speed (random walk, leading)", range=(0.0, 0.3)),
    ParamSpec("fetch_speed_mps", 0.08, "speed when going back to fetch the group", range=(0.0, 0.3)),
    ParamSpec("turn_rate_radps", 1.0, "angular speed of the random turns", range=(0.0, 3.0)),
    ParamSpec("mean_run_s", 4.0, "random walk: mean time between random turns", range=(0.5, 60.0)),
    ParamSpec("wall_margin_m", 0.35, "random walk: turns back when it could travel less than this before a wall",
              range=(0.1, 1.0)),
    ParamSpec("arrival_radius_m", 0.15, "a goal is reached within this distance", range=(0.02, 1.0)),
    ParamSpec("corner_inset_m", 0.3, "corner_a / corner_b: this far in from both walls", range=(0.1, 1.4)),
    ParamSpec("avoid_distance_m", 0.0, "obstacle avoidance: IR range ahead below which the robot turns away "
              "(0 = off)", range=(0.0, 0.25)),
    # Thresholds.
    ParamSpec("wait_distance_m", 0.6, "robot-group distance above which the robot waits", range=(0.05, 4.0)),
    ParamSpec("fetch_distance_m", 1.2, "robot-group distance above which it goes back to fetch the group",
              range=(0.05, 4.0)),
    ParamSpec("dispersion_threshold_m", 0.6, "group dispersion above which the robot waits", range=(0.01, 3.0)),
    ParamSpec("group_near_m", 0.4, "the group has joined when its centre is this close", range=(0.05, 2.0)),
    # Durations and counts.
    ParamSpec("wait_timeout_s", 15.0, "after waiting this long the robot gives up waiting",
              range=(0.0, 3600.0)),
    ParamSpec("react_after_s", 5.0, "the robot leads at least this long before reacting to the group again",
              range=(0.0, 3600.0)),
    ParamSpec("rest_s", 20.0, "rest in the corner this long between trials", range=(0.0, 3600.0)),
    ParamSpec("experiment_duration_s", 600.0, "length of a timed experiment (individual test)",
              range=(0.0, 86400.0)),
    ParamSpec("trials", 4, "trials of the experiment (0 = unbounded)", range=(0, 10000)),
    # LEDs and calls.
    ParamSpec("led_pattern", "imprinting", "name of the LED pattern (for the record)"),
    ParamSpec("led_red", 1.0, "LED colour, red", range=(0.0, 1.0)),
    ParamSpec("led_green", 0.0, "LED colour, green", range=(0.0, 1.0)),
    ParamSpec("led_blue", 0.0, "LED colour, blue", range=(0.0, 1.0)),
    ParamSpec("led_intensity", 1.0, "LED intensity", range=(0.0, 1.0)),
    ParamSpec("led_blink_period_s", 0.0, "LED blink period (0 = steady)", range=(0.0, 10.0)),
    ParamSpec("call_sound", "maternal", "sound the robot calls with"),
    ParamSpec("call_volume", 0.8, "call volume", range=(0.0, 1.0)),
    ParamSpec("call_duration_s", 0.3, "length of one call", range=(0.01, 10.0)),
    ParamSpec("call_rate_hz", 1.0, "calls per second while calling", range=(0.0, 10.0)),
    # Safety.
    ParamSpec("pose_timeout_s", 0.5, "the robot stops when its pose is older than this", range=(0.05, 5.0)),
    ParamSpec("tracking_timeout_s", 0.5, "the robot stops when the tracking is older than this",
              range=(0.05, 5.0)),
    ParamSpec("future_stamp_tolerance_s", FUTURE_TOLERANCE_S, "a perception message (pose, tracking, proximity, "
              "call) stamped further ahead of this node's clock, or further before the last one, is refused: DDS "
              "latency plus the clock skew between two machines", range=(0.0, 5.0)),
    ParamSpec("chick_stop_distance_m", 0.005, "the robot stops advancing when a chick is this close in front (IR)",
              range=(0.0, 0.25)),
    ParamSpec("chick_slow_distance_m", 0.02, "the robot slows down when a chick is this close in front (IR)",
              range=(0.0, 0.25)),
    ParamSpec("max_linear_mps", 0.2, "speed cap", range=(0.0, 0.3)),
    ParamSpec("max_angular_radps", 2.0, "turn-rate cap", range=(0.0, 3.0)),
    ParamSpec("max_linear_accel_mps2", 0.3, "acceleration cap", range=(0.01, 2.0)),
    ParamSpec("max_angular_accel_radps2", 4.0, "angular acceleration cap", range=(0.1, 20.0)),
]


# Service requests: bounds on what a request may carry (anyone on the DDS domain can call the services).
MAX_REQUEST_TEXT = 200        # a name or a parameter value
MAX_REQUEST_SETTINGS = 50
MAX_NOTE_CHARS = 2000         # an operator note or a stop reason, kept in the events
EXPERIMENT_NAME = re.compile(r"[A-Za-z0-9_-]{1,100}")

TRACE_COLUMNS = ["time_s", "robot_x_m", "robot_y_m", "robot_heading_rad", "group_x_m", "group_y_m", "group_count",
                 "group_dispersion_m", "robot_group_distance_m", "phase", "active_primitive", "trial", "linear_mps",
                 "angular_radps", "safety_reason"]


def _rules(values) -> str | None:
    if values["chick_slow_distance_m"] < values["chick_stop_distance_m"]:
        return (f"chick_slow_distance_m ({values['chick_slow_distance_m']}) must not be below "
                f"chick_stop_distance_m ({values['chick_stop_distance_m']})")
    if not values["group_near_m"] < values["wait_distance_m"] <= values["fetch_distance_m"]:
        return (f"need group_near_m ({values['group_near_m']}) < wait_distance_m ({values['wait_distance_m']}) "
                f"<= fetch_distance_m ({values['fetch_distance_m']})")
    return None


def experiment_path(value: str) -> Path:
    return named_config_file(value, "poulbot_behavior", "experiments", __file__)


def _with_experiment_defaults(experiment: Experiment) -> list[ParamSpec]:
    """The table, with the experiment's values as defaults and its own new parameters added."""
    specs = []
    for spec in PARAMETERS[1:]:
        if spec.name in experiment.extra_parameters:
            raise ParameterError(f"{experiment.source}: '{spec.name}' is a behaviour-node parameter: give only its "
                                 f"value under parameters:")
        if spec.name not in experiment.parameters:
            specs.append(spec)
            continue
        value = experiment.parameters[spec.name]
        if isinstance(spec.default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not type(spec.default):
            raise ParameterError(f"{experiment.source}: parameters.{spec.name} must be a "
                                 f"{type(spec.default).__name__} (e.g. {spec.default!r}), got {value!r}")
        try:
            specs.append(dataclasses.replace(spec, default=value))
        except ValueError:
            raise ParameterError(f"{experiment.source}: parameters.{spec.name} = {value!r} is outside the node's "
                                 f"range {list(spec.range)}") from None
    for extra in experiment.extra_parameters.values():
        specs.append(ParamSpec(extra.name, extra.value, extra.description or f"parameter of {experiment.name}",
                               range=extra.range, choices=extra.choices))
    return specs


class BehaviorNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("behavior", self._experiment_table, validate=_rules, **node_kwargs)
        p, experiment = self.params.values, self.experiment
        self.robot_id = p["robot_id"]
        self.runner = self._runner(experiment)
        self.session_id = ""
        self.emergency_stop = False
        self.paused = False
        self.observation = Observation()
        self.pose_stamp = self.group_stamp = None  # the camera frames the newest pose and group answered
        # The freshness of each stamped input the safety layer and the primitives read (message_time: the age is
        # the time since the last accepted message on this node's clock, whatever the stamps say).
        self.pose_time = StampedInput("vision/robots")
        self.tracking_time = StampedInput("tracking/group")
        self.proximity_time = StampedInput(f"{self.robot_id}/proximity")
        self.distress_time = StampedInput("audio/calls")
        self.last_tick_s = None
        self.last_leds = self.last_call = None
        self.signal_subscribers = (0, 0)
        self.autostart_pending = p["autostart"]
        self.trace = None
        if p["trace_csv"]:
            self.trace_file = open(p["trace_csv"], "w", newline="")
            self.trace = csv.writer(self.trace_file)
            self.trace.writerow(TRACE_COLUMNS)

        self.cmd_pub = self.create_publisher(Twist, f"{self.robot_id}/cmd_vel", command_qos())
        self.leds_pub = self.create_publisher(LedPattern, f"{self.robot_id}/leds", state_qos())
        self.call_pub = self.create_publisher(SoundCall, f"{self.robot_id}/call", state_qos())
        self.status_pub = self.create_publisher(BehaviorStatus, "behavior/status", state_qos())
        self.event_pub = self.create_publisher(ExperimentEvent, "experiment/events", event_qos())
        self.create_subscription(RobotDetectionArray, "vision/robots", self._on_robots, sensor_qos())
        self.create_subscription(GroupState, "tracking/group", self._on_group, state_qos())
        self.create_subscription(TrackedChickArray, "tracking/chicks", self._on_chicks, state_qos())
        self.create_subscription(Proximity, f"{self.robot_id}/proximity", self._on_proximity, state_qos())
        self.create_subscription(RobotState, f"{self.robot_id}/state", self._on_state, state_qos())
        # Localised chick calls (poulbot_audio), for the distress_reaction primitive.
        self.create_subscription(ChickCall, "audio/calls", self._on_call, state_qos())
        self.create_service(SetBool, "behavior/emergency_stop", self._on_emergency_stop)
        self.create_service(SetBool, "behavior/pause", self._on_pause)
        self.create_service(SetBehavior, "behavior/set_behavior", self._on_set_behavior)
        self.create_service(StartExperiment, "experiment/start", self._on_start)
        self.create_service(StopExperiment, "experiment/stop", self._on_stop)
        self.create_timer(1.0 / p["control_rate_hz"], self._tick)
        self.get_logger().info(f"{self.robot_id}: experiment '{experiment.name}' from {experiment.source}"
                               f"{'' if p['autostart'] else ' (waiting for experiment/start)'}")

    def _experiment_table(self) -> list[ParamSpec]:
        """The `experiment` parameter first: its file gives the table's defaults and its own parameters."""
        source = self.declare_parameter(EXPERIMENT.name, EXPERIMENT.default, EXPERIMENT.descriptor()).value
        try:
            self.experiment = Experiment.load(experiment_path(source))
        except ExperimentError as error:
            raise ParameterError(str(error)) from None
        return _with_experiment_defaults(self.experiment)

    def _runner(self, experiment: Experiment) -> ExperimentRunner:
        # The node's live values first; an experiment started later may bring values the node does not have.
        values = collections.ChainMap(self.params.values, experiment.parameters)
        return ExperimentRunner(experiment, values, seed=self.params.values["seed"])

    # --- inputs ----------------------------------------------------------------------------------------------
    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _refuse(self, kind: str, detail: str) -> None:
        health_of(self).refuse(kind, detail)

    def _fresh(self, stream: StampedInput, header) -> bool:
        """Whether this message's stamp is accepted (then it is `stream`'s latest); a refusal is counted."""
        stream.future_tolerance_s = self.params.values["future_stamp_tolerance_s"]
        stamp = stamp_seconds(header.stamp)
        refusal = stamp if isinstance(stamp, Refusal) else stream.accept(stamp, self._now_s())
        if refusal is not None:
            self._refuse(refusal.kind, refusal.detail)
            return False
        return True

    def _on_robots(self, message: RobotDetectionArray) -> None:
        try:
            pose = robot_pose(message, self.robot_id)
        except InputRefused as refused:
            return self._refuse(refused.kind, f"vision/robots: {refused.detail}")
        if pose is not None and self._fresh(self.pose_time, message.header):
            self.observation.pose, self.pose_stamp = pose, message.header.stamp
            if self.params.values["tick_on_pose"]:
                self._tick()

    def _on_group(self, message: GroupState) -> None:
        try:
            measures = group_measures(message, self.robot_id)
        except InputRefused as refused:
            return self._refuse(refused.kind, f"tracking/group: {refused.detail}")
        if self._fresh(self.tracking_time, message.header):
            o = self.observation
            o.group_count, o.group_centre_m, o.group_dispersion_m, o.robot_group_distance_m = measures
            self.group_stamp = message.header.stamp
            if self.params.values["tick_on_pose"]:
                self._tick()

    def _on_chicks(self, message: TrackedChickArray) -> None:
        positions, dropped = chick_positions(message)
        if dropped:
            self._refuse("bad tracking/chicks", f"tracking/chicks: {dropped} position(s) not finite or beyond "
                                                f"reach, dropped")
        self.observation.chick_positions_m = positions

    def _on_proximity(self, message: Proximity) -> None:
        try:
            arrays = proximity_arrays(message)
        except InputRefused as refused:
            return self._refuse(refused.kind, f"{self.robot_id}/proximity: {refused.detail}")
        if self._fresh(self.proximity_time, message.header):
            self.observation.ir_ranges_m, self.observation.ir_bearings_rad = arrays

    def _on_call(self, message: ChickCall) -> None:
        try:
            position = distress_call_position(message)
        except InputRefused as refused:
            return self._refuse(refused.kind, f"audio/calls: {refused.detail}")
        if position is not None and self._fresh(self.distress_time, message.header):
            self.observation.distress_call_m = position

    def _on_state(self, message: RobotState) -> None:
        self.observation.link_lost = message.link == RobotState.LINK_LOST

    # --- services --------------------------------------------------------------------------------------------
    def _on_emergency_stop(self, request, response):
        if request.data != self.emergency_stop:
            self.emergency_stop = bool(request.data)
            self._publish_event(EventKind.SAFETY_STOP if request.data else EventKind.INFO,
                                "emergency stop engaged" if request.data else "emergency stop released",
                                {"by": "service"})
        if self.emergency_stop:  # zero cmd_vel now, not at the next tick (up to 1 / control_rate_hz later)
            self._drain(self.runner.step(self.observation, 0.0, self.emergency_stop, self.paused))
        response.success = True
        response.message = "emergency stop " + ("engaged: motors held" if request.data else "released")
        return response

    def _on_pause(self, request, response):
        if request.data != self.paused:
            self.paused = bool(request.data)
            self._publish_event(EventKind.PAUSE if request.data else EventKind.RESUME,
                                "paused" if request.data else "resumed", {})
        response.success, response.message = True, "paused" if request.data else "running"
        return response

    def _refused(self, response, service: str, message: str):
        """Answer success=false with the reason, and count it."""
        self._refuse("service request refused", f"{service}: {message}")
        response.success, response.message = False, message
        return response

    def _ranges(self) -> dict[str, tuple[float, float]]:
        return {spec.name: spec.range for spec in self.params.specs if spec.range is not None}

    def _settings(self, parameters) -> dict:
        """The request's parameters as YAML scalars; ValueError naming the one that is not."""
        if len(parameters) > MAX_REQUEST_SETTINGS:
            raise ValueError(f"{len(parameters)} parameters: at most {MAX_REQUEST_SETTINGS}")
        settings = {}
        for kv in parameters:
            if kv.key in settings:
                raise ValueError(f"parameter '{kv.key}' given twice")
            if len(kv.value) > MAX_REQUEST_TEXT:
                raise ValueError(f"parameter '{kv.key}': a value is a YAML scalar of at most {MAX_REQUEST_TEXT} "
                                 f"characters")
            value = yaml.safe_load(kv.value)
            if not isinstance(value, (bool, int, float, str)):
                raise ValueError(f"parameter '{kv.key}' = {kv.value!r} is not a number, true/false or a text")
            settings[kv.key] = value
        return settings

    def _on_set_behavior(self, request, response):
        service = "behavior/set_behavior"
        if request.robot_id and request.robot_id != self.robot_id:
            return self._refused(response, service, f"this node drives {self.robot_id}, not "
                                                    f"{request.robot_id[:MAX_REQUEST_TEXT]}")
        if len(request.behavior) > MAX_REQUEST_TEXT:
            return self._refused(response, service, f"a behaviour name has at most {MAX_REQUEST_TEXT} characters")
        try:
            settings = self._settings(request.parameters)
            if request.behavior in self.runner.experiment.states and not settings:
                if not self.runner.running:
                    self._start()
                self.runner.jump(request.behavior)
            elif request.behavior in PRIMITIVES:
                self._switch(Experiment.single(request.behavior, settings, self._ranges()))
            else:
                raise ExperimentError(f"unknown behaviour '{request.behavior}': a state of "
                                      f"{self.runner.experiment.name} ({', '.join(self.runner.experiment.states)}) "
                                      f"or a primitive ({', '.join(PRIMITIVES)}, with parameters)")
        except (ExperimentError, yaml.YAMLError, TypeError, ValueError) as error:
            return self._refused(response, service, str(error))
        self._drain(self.runner.step(self.observation, 0.0, self.emergency_stop, self.paused))
        response.success, response.message = True, f"{self.robot_id}: {request.behavior}"
        return response

    def _on_start(self, request, response):
        service = "experiment/start"
        trials = self._ranges()["trials"]
        if not trials[0] <= request.trials <= trials[1]:
            return self._refused(response, service, f"trials = {request.trials} is outside the range of the "
                                                    f"'trials' parameter [{trials[0]}, {trials[1]}] (0 = the "
                                                    f"file's own count)")
        if len(request.operator_note) > MAX_NOTE_CHARS:
            return self._refused(response, service, f"operator_note has {len(request.operator_note)} characters: "
                                                    f"at most {MAX_NOTE_CHARS}")
        name = request.experiment
        if name and Path(name).suffix not in (".yaml", ".yml") and not EXPERIMENT_NAME.fullmatch(name):
            # Only experiment files: a name in config/experiments/, or a path ending in .yaml (not any file).
            return self._refused(response, service, f"experiment {name[:MAX_REQUEST_TEXT]!r}: give the name of one "
                                                    f"in poulbot_behavior's config/experiments/ (letters, digits, "
                                                    f"_ and -) or the path of a .yaml file")
        try:
            experiment = Experiment.load(experiment_path(name)) if name else self.experiment
            if request.trials > 0:
                experiment = dataclasses.replace(experiment, settings={**experiment.settings,
                                                                       "trials": int(request.trials)})
            self._switch(experiment, request.operator_note)
        except ExperimentError as error:
            return self._refused(response, service, str(error))
        response.success, response.session_id = True, self.session_id
        response.message = f"started {experiment.name} ({self.session_id})"
        return response

    def _on_stop(self, request, response):
        if not self.runner.running:
            response.success, response.message = False, "no experiment is running"
            return response
        if len(request.reason) > MAX_NOTE_CHARS:
            return self._refused(response, "experiment/stop", f"reason has {len(request.reason)} characters: at "
                                                              f"most {MAX_NOTE_CHARS}")
        self.runner.stop(request.reason or "stopped by the operator")
        self._drain(self.runner.step(self.observation, 0.0, self.emergency_stop, self.paused))
        response.success, response.message = True, f"stopped {self.runner.experiment.name}"
        return response

    def _switch(self, experiment: Experiment, note: str = "") -> None:
        runner = self._runner(experiment)
        if self.runner.running:
            self.runner.stop(f"replaced by {experiment.name}")
            self._drain(self.runner.step(self.observation, 0.0, self.emergency_stop, self.paused))
        self.runner = runner
        self._start(note)

    def _start(self, note: str = "") -> None:
        self.session_id = f"{datetime.now(timezone.utc):%Y-%m-%dT%H-%M-%S}_{self.runner.experiment.name}"
        self.runner.start()
        if note:
            self.runner.note(f"operator note: {note}", note=note)

    # --- the tick --------------------------------------------------------------------------------------------
    def _tick(self) -> None:
        now_s = self._now_s()
        dt_s = 0.0 if self.last_tick_s is None else min(max(now_s - self.last_tick_s, 0.0), 1.0)
        self.last_tick_s = now_s
        if self.autostart_pending:
            self.autostart_pending = False
            self._start()
        o = self.observation
        o.time_s = now_s
        o.pose_age_s = self.pose_time.age_s(now_s)
        o.tracking_age_s = self.tracking_time.age_s(now_s)
        o.proximity_age_s = self.proximity_time.age_s(now_s)
        o.distress_call_age_s = self.distress_time.age_s(now_s)
        self._drain(self.runner.step(o, dt_s, self.emergency_stop, self.paused))

    def _drain(self, decision) -> None:
        stamp = self.get_clock().now().to_msg()
        self.cmd_pub.publish(twist(decision.linear_mps, decision.angular_radps))
        if decision.leds is not None:
            self.last_leds = decision.leds
            self.leds_pub.publish(led_message(decision.leds, stamp))
        for call in decision.calls:
            self.last_call = call
            self.call_pub.publish(call_message(call, stamp))
        # A robot (or simulator) that joins late gets what it should be showing and playing.
        subscribers = (self.leds_pub.get_subscription_count(), self.call_pub.get_subscription_count())
        if subscribers[0] > self.signal_subscribers[0] and self.last_leds is not None and decision.leds is None:
            self.leds_pub.publish(led_message(self.last_leds, stamp))
        if (subscribers[1] > self.signal_subscribers[1] and self.last_call is not None and self.last_call.play
                and not decision.calls):
            self.call_pub.publish(call_message(self.last_call, stamp))
        self.signal_subscribers = subscribers
        for event in decision.events:
            self._publish_event(event.kind, event.description, event.data)
        self.status_pub.publish(status_message(decision.status, self.robot_id, stamp,
                                              decision_input_stamp(self.pose_stamp, self.group_stamp)))
        if self.trace is not None:
            self._trace(decision)

    def _trace(self, decision) -> None:
        o, s = self.observation, decision.status
        pose = o.pose if o.pose is not None else (math.nan, math.nan, math.nan)
        self.trace.writerow([f"{o.time_s:.3f}", *(f"{v:.4f}" for v in pose),
                             *(f"{v:.4f}" for v in o.group_centre_m), o.group_count, f"{o.group_dispersion_m:.4f}",
                             f"{o.robot_group_distance_m:.4f}", s.phase, s.active_primitive, s.trial,
                             f"{decision.linear_mps:.4f}", f"{decision.angular_radps:.4f}", s.safety_reason])

    def _publish_event(self, kind: EventKind, description: str, data: dict) -> None:
        trial = int(data.get("trial", self.runner.trial))
        self.event_pub.publish(event_message(kind, description, data, self.get_clock().now().to_msg(),
                                             self.get_fully_qualified_name(), self.robot_id, self.session_id,
                                             self.runner.experiment.name, trial))
        if kind != EventKind.CALL:
            self.get_logger().info(f"{self.robot_id}: {description}")

    def close(self) -> None:
        """Leave the robot stopped and silent."""
        if self.trace is not None:
            self.trace_file.close()
        try:
            self.cmd_pub.publish(twist(0.0, 0.0))
            if self.last_call is not None and self.last_call.play:
                self.call_pub.publish(call_message(dataclasses.replace(self.last_call, play=False),
                                                   self.get_clock().now().to_msg()))
        except Exception:  # noqa: BLE001 - the context may already be shut down by the signal
            pass


main = main_for(BehaviorNode)
