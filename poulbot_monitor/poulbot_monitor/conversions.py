"""Messages <-> core types for the monitor nodes (the SwisTrack stream and the web monitor)."""
from __future__ import annotations

import math

from poulbot_msgs.msg import (BehaviorStatus, ExperimentEvent, GroupState, LedPattern, RobotDetection,
                              RobotDetectionArray, RobotState, TrackedChick, TrackedChickArray)
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue

from poulbot import geometry
from poulbot.monitor.nmea import ROBOT_PARTICLE_ID_BASE, Particle, record_sentence
from poulbot.monitor.web_control import ParameterInfo
from poulbot.monitor.web_state import BehaviorView, ChickView, EventView, GroupView, rgb_hex
from poulbot.tooling.stamps import stamp_to_s  # noqa: F401 - the nodes take it from here too


# --- web monitor: what the page shows ---------------------------------------------------------------------------
CHICK_STATUS = {TrackedChick.STATUS_TENTATIVE: "tentative", TrackedChick.STATUS_CONFIRMED: "confirmed",
                TrackedChick.STATUS_COASTING: "coasting", TrackedChick.STATUS_LOST: "lost"}
LINK = {RobotState.LINK_UNKNOWN: "unknown", RobotState.LINK_CONNECTED: "connected", RobotState.LINK_LOST: "lost",
        RobotState.LINK_SIMULATED: "simulated"}
# ExperimentEvent's TYPE_* constants by value, as lower-case kinds ("session_start", "pause", ...).
EVENT_KINDS = {getattr(ExperimentEvent, name): name[len("TYPE_"):].lower()
               for name in dir(ExperimentEvent) if name.startswith("TYPE_")}


def chick_views(message: TrackedChickArray) -> list[ChickView]:
    """The tracks the page draws: every track but the lost ones (kept for the record only)."""
    return [ChickView(int(c.id), float(c.pose.pose.position.x), float(c.pose.pose.position.y),
                      CHICK_STATUS.get(c.status, "confirmed"))
            for c in message.chicks if c.status != TrackedChick.STATUS_LOST]


def robot_poses(message: RobotDetectionArray) -> list[tuple[str, tuple[float, float, float] | None]]:
    """(robot_id, (x, y, heading) or None when its markers gave no pose) for each robot of a frame."""
    poses = []
    for robot in message.robots:
        pose = None
        if robot.status == RobotDetection.STATUS_OK:
            q = robot.pose.pose.orientation
            pose = (robot.pose.pose.position.x, robot.pose.pose.position.y,
                    geometry.quaternion_to_yaw(q.x, q.y, q.z, q.w))
        poses.append((robot.robot_id, pose))
    return poses


def group_view(message: GroupState) -> GroupView:
    return GroupView(int(message.count), float(message.centre.x), float(message.centre.y),
                     float(message.dispersion_m), float(message.max_distance_to_centre_m))


def behavior_view(message: BehaviorStatus) -> BehaviorView:
    return BehaviorView(message.robot_id, message.experiment, message.phase, message.active_primitive,
                        int(message.trial), int(message.trials_total), bool(message.running),
                        bool(message.safety_stop), message.safety_reason, float(message.robot_group_distance_m))


def event_view(message: ExperimentEvent) -> EventView:
    return EventView(stamp_to_s(message.header.stamp), EVENT_KINDS.get(message.type, f"type_{message.type}"),
                     message.description, message.robot_id, int(message.trial))


def robot_state_fields(message: RobotState) -> dict:
    """RobotView fields from a RobotState (battery values only when the robot knows them)."""
    fields = {"link": LINK.get(message.link, "unknown"), "behavior": message.behavior,
              "motors_enabled": bool(message.motors_enabled)}
    if math.isfinite(message.battery_voltage_v):
        fields["battery_voltage_v"] = float(message.battery_voltage_v)
    if math.isfinite(message.battery_percentage):
        fields["battery_fraction"] = float(message.battery_percentage)
    return fields


def battery_fields(message) -> dict:
    """RobotView fields from a sensor_msgs/BatteryState."""
    fields = {}
    if math.isfinite(message.voltage):
        fields["battery_voltage_v"] = float(message.voltage)
    if math.isfinite(message.percentage):
        fields["battery_fraction"] = float(message.percentage)
    return fields


def led_fields(message: LedPattern) -> dict:
    return {"led_colors": [rgb_hex(c.r, c.g, c.b) for c in message.colors], "led_intensity": float(message.intensity),
            "led_blink_period_s": float(message.blink_period_s), "led_pattern": message.pattern_name}


# --- web monitor: the behaviour node's parameters ---------------------------------------------------------------
PARAMETER_TYPES = {ParameterType.PARAMETER_BOOL: "bool", ParameterType.PARAMETER_INTEGER: "integer",
                   ParameterType.PARAMETER_DOUBLE: "double", ParameterType.PARAMETER_STRING: "string",
                   ParameterType.PARAMETER_BYTE_ARRAY: "byte_array", ParameterType.PARAMETER_BOOL_ARRAY: "bool_array",
                   ParameterType.PARAMETER_INTEGER_ARRAY: "integer_array",
                   ParameterType.PARAMETER_DOUBLE_ARRAY: "double_array",
                   ParameterType.PARAMETER_STRING_ARRAY: "string_array"}


def parameter_python_value(value: ParameterValue):
    kind = PARAMETER_TYPES.get(value.type)
    if kind is None:
        return None
    field = {"bool": "bool_value", "integer": "integer_value", "double": "double_value",
             "string": "string_value"}.get(kind, f"{kind}_value")
    python = getattr(value, field)
    return python if kind in ("bool", "integer", "double", "string") else list(python)


def parameter_info(descriptor, value: ParameterValue) -> ParameterInfo:
    """A ParameterInfo from a rcl_interfaces ParameterDescriptor and the parameter's current value."""
    kind = PARAMETER_TYPES.get(value.type, PARAMETER_TYPES.get(descriptor.type, "not_set"))
    span, step = None, 0.0
    if descriptor.floating_point_range:
        r = descriptor.floating_point_range[0]
        span, step = (r.from_value, r.to_value), r.step
    elif descriptor.integer_range:
        r = descriptor.integer_range[0]
        span, step = (r.from_value, r.to_value), r.step
    return ParameterInfo(descriptor.name, kind, parameter_python_value(value), descriptor.description,
                         bool(descriptor.read_only), span, float(step), descriptor.additional_constraints)


def parameter_message(name: str, kind: str, value) -> Parameter:
    """A rcl_interfaces Parameter of one of the panel's types (bool, integer, double, string)."""
    types = {"bool": (ParameterType.PARAMETER_BOOL, "bool_value"),
             "integer": (ParameterType.PARAMETER_INTEGER, "integer_value"),
             "double": (ParameterType.PARAMETER_DOUBLE, "double_value"),
             "string": (ParameterType.PARAMETER_STRING, "string_value")}
    type_id, field = types[kind]
    parameter_value = ParameterValue(type=type_id)
    setattr(parameter_value, field, value)
    return Parameter(name=name, value=parameter_value)


# --- SwisTrack stream: NMEA sentences ----------------------------------------------------------------------------
STREAMED_CHICKS = (TrackedChick.STATUS_CONFIRMED, TrackedChick.STATUS_COASTING)


def chick_particles(message: TrackedChickArray) -> list[Particle]:
    """A $PARTICLE per confirmed or coasting track (tentative ones may vanish, lost ones are not predicted)."""
    particles = []
    for c in message.chicks:
        if c.status in STREAMED_CHICKS:
            q = c.pose.pose.orientation
            particles.append(Particle(int(c.id), float(c.u_px), float(c.v_px),
                                      geometry.quaternion_to_yaw(q.x, q.y, q.z, q.w), float(c.pose.pose.position.x),
                                      float(c.pose.pose.position.y), float(c.area_m2)))
    return particles


def robot_particles(message: RobotDetectionArray, numbers: dict[str, int]) -> tuple[list[Particle], dict[int, str]]:
    """A $PARTICLE per robot with a pose, its id ROBOT_PARTICLE_ID_BASE + its rank of first sight (`numbers` is
    updated), and particle id -> robot name for $ROBOTID."""
    particles, names = [], {}
    for robot in message.robots:
        if robot.status != RobotDetection.STATUS_OK:
            continue
        number = ROBOT_PARTICLE_ID_BASE + numbers.setdefault(robot.robot_id, len(numbers))
        q = robot.pose.pose.orientation
        particles.append(Particle(number, float(robot.u_px), float(robot.v_px),
                                  geometry.quaternion_to_yaw(q.x, q.y, q.z, q.w), float(robot.pose.pose.position.x),
                                  float(robot.pose.pose.position.y)))
        names[number] = robot.robot_id
    return particles, names


def robot_sentence(message: RobotState) -> bytes:
    return record_sentence("ROBOT", stamp_s=stamp_to_s(message.header.stamp), robot_id=message.robot_id,
                           link=LINK.get(message.link, "unknown"), behavior=message.behavior,
                           battery_voltage_v=float(message.battery_voltage_v),
                           battery_fraction=float(message.battery_percentage),
                           linear_velocity_mps=float(message.linear_velocity_mps),
                           angular_velocity_radps=float(message.angular_velocity_radps),
                           motors_enabled=bool(message.motors_enabled), led_pattern=message.led_pattern)


def behavior_sentence(message: BehaviorStatus) -> bytes:
    return record_sentence("BEHAVIOR", stamp_s=stamp_to_s(message.header.stamp), robot_id=message.robot_id,
                           experiment=message.experiment, phase=message.phase,
                           active_primitive=message.active_primitive, trial=int(message.trial),
                           trials_total=int(message.trials_total), running=bool(message.running),
                           safety_stop=bool(message.safety_stop), safety_reason=message.safety_reason,
                           robot_group_distance_m=float(message.robot_group_distance_m),
                           group_dispersion_m=float(message.group_dispersion_m))


def group_sentence(message: GroupState) -> bytes:
    pairs = [v for robot, distance in zip(message.robot_ids, message.robot_group_distance_m)
             for v in (robot, float(distance))]
    return record_sentence("GROUP", pairs, stamp_s=stamp_to_s(message.header.stamp), count=int(message.count),
                           centre_x_m=float(message.centre.x), centre_y_m=float(message.centre.y),
                           dispersion_m=float(message.dispersion_m),
                           max_distance_to_centre_m=float(message.max_distance_to_centre_m))


def event_sentence(message: ExperimentEvent) -> bytes:
    return record_sentence("EVENT", [f"{kv.key}={kv.value}" for kv in message.data],
                           stamp_s=stamp_to_s(message.header.stamp),
                           type=EVENT_KINDS.get(message.type, f"type_{message.type}"), source=message.source,
                           session_id=message.session_id, experiment=message.experiment, trial=int(message.trial),
                           robot_id=message.robot_id, description=message.description)
