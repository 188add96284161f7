"""Messages <-> core types for the behaviour nodes."""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Twist
from diagnostic_msgs.msg import KeyValue
from poulbot_msgs.msg import (BehaviorStatus, ExperimentEvent, GroupState, LedPattern, Proximity, RobotDetection,
                              RobotDetectionArray, SoundCall, TrackedChick, TrackedChickArray)
from std_msgs.msg import ColorRGBA

from poulbot.behavior import inputs
from poulbot.behavior.types import EventKind


def robot_pose(message: RobotDetectionArray, robot_id: str) -> np.ndarray | None:
    """(x, y, heading) of `robot_id` if its markers gave a pose in this frame, else None; InputRefused
    (poulbot.behavior.inputs) if that pose is not a usable one."""
    for robot in message.robots:
        if robot.robot_id == robot_id and robot.status == RobotDetection.STATUS_OK:
            position, q = robot.pose.pose.position, robot.pose.pose.orientation
            return inputs.pose(position.x, position.y, q.x, q.y, q.z, q.w, robot_id)
    return None


def twist(linear_mps: float, angular_radps: float) -> Twist:
    message = Twist()
    message.linear.x = float(linear_mps)
    message.angular.z = float(angular_radps)
    return message


# --- behaviour node: perception in, LEDs / calls / status / events out --------------------------------------
def group_measures(message: GroupState, robot_id: str) -> tuple[int, np.ndarray, float, float]:
    """(count, centre (2,), dispersion, robot-group distance) of a GroupState; the distance is this robot's
    entry, NaN if the frame did not see it. InputRefused if a value is not usable."""
    return inputs.group(message.count, message.centre.x, message.centre.y, message.dispersion_m,
                        message.robot_ids, message.robot_group_distance_m, robot_id)


def chick_positions(message: TrackedChickArray) -> tuple[np.ndarray, int]:
    """(N, 2) positions of the confirmed and coasting tracks, and how many were dropped as not positions."""
    kept = (TrackedChick.STATUS_CONFIRMED, TrackedChick.STATUS_COASTING)
    return inputs.chick_positions([(c.pose.pose.position.x, c.pose.pose.position.y) for c in message.chicks
                                   if c.status in kept])


def proximity_arrays(message: Proximity) -> tuple[np.ndarray, np.ndarray]:
    """(24,) ranges (+inf = nothing) and (24,) bearings of a Proximity message; InputRefused if unusable."""
    return inputs.proximity(message.ranges_m, message.bearings_rad)


def led_message(leds, stamp) -> LedPattern:
    """A LedPattern from a poulbot.behavior.types.LedCommand: one colour on all 72 LEDs, or its `pattern` (a
    poulbot.robot.led_patterns.LedPatternSpec: colours, per-ring rotation and blink, its intensity scaled by the
    command's)."""
    pattern = leds.pattern
    if pattern is None:
        r, g, b = (float(c) for c in leds.rgb)
        message = LedPattern(pattern_name=leds.pattern_name, intensity=float(leds.intensity),
                             blink_period_s=float(leds.blink_period_s),
                             colors=[ColorRGBA(r=r, g=g, b=b, a=1.0) for _ in range(LedPattern.RING_COUNT *
                                                                                     LedPattern.LEDS_PER_RING)])
    else:
        blinks = [float(period) for period in pattern.blink_period_s]
        message = LedPattern(pattern_name=leds.pattern_name, intensity=float(leds.intensity * pattern.intensity),
                             blink_period_s=blinks[0] if len(set(blinks)) == 1 else 0.0,  # (for a reader of one)
                             ring_blink_period_s=blinks,
                             ring_rotation_rps=[float(rps) for rps in pattern.rotation_rps],
                             colors=[ColorRGBA(r=float(r), g=float(g), b=float(b), a=1.0)
                                     for r, g, b in pattern.colours.reshape(-1, 3)])
    message.header.stamp = stamp
    return message


def call_message(call, stamp) -> SoundCall:
    """A SoundCall from a poulbot.behavior.types.CallCommand."""
    message = SoundCall(action=SoundCall.ACTION_PLAY if call.play else SoundCall.ACTION_STOP,
                        sound_name=call.sound_name, duration_s=float(call.duration_s),
                        repetition_rate_hz=float(call.repetition_rate_hz), repetitions=int(call.repetitions),
                        volume=float(call.volume))
    message.header.stamp = stamp
    return message


def decision_input_stamp(pose_stamp, group_stamp):
    """The camera frame a decision fully reflects: the older of the robot pose's and the tracker's group state's
    stamps (both answer camera frames), so that frame -> command latency runs through the tracker; either alone
    when the other has not come yet, None before both."""
    stamps = [s for s in (pose_stamp, group_stamp) if s is not None]
    return min(stamps, key=lambda s: (s.sec, s.nanosec)) if stamps else None


def status_message(status, robot_id: str, stamp, input_stamp) -> BehaviorStatus:
    """A BehaviorStatus from a poulbot.behavior.runner.Status."""
    message = BehaviorStatus(robot_id=robot_id, experiment=status.experiment, phase=status.phase,
                             active_primitive=status.active_primitive, trial=int(status.trial),
                             trials_total=int(status.trials_total), phase_elapsed_s=float(status.phase_elapsed_s),
                             robot_group_distance_m=float(status.robot_group_distance_m),
                             group_dispersion_m=float(status.group_dispersion_m),
                             thresholds_crossed=list(status.thresholds_crossed), running=bool(status.running),
                             safety_stop=bool(status.safety_stop), safety_reason=status.safety_reason)
    message.header.stamp = stamp
    if input_stamp is not None:
        message.input_stamp = input_stamp
    return message


# Every kind the runner and the node emit (EventKind) -> ExperimentEvent type; safety_clear is an info event.
EVENT_TYPES = {EventKind.SESSION_START: ExperimentEvent.TYPE_SESSION_START,
               EventKind.SESSION_END: ExperimentEvent.TYPE_SESSION_END,
               EventKind.TRIAL_START: ExperimentEvent.TYPE_TRIAL_START, EventKind.TRIAL_END: ExperimentEvent.TYPE_TRIAL_END,
               EventKind.BEHAVIOR_CHANGE: ExperimentEvent.TYPE_BEHAVIOR_CHANGE,
               EventKind.THRESHOLD_CROSSED: ExperimentEvent.TYPE_THRESHOLD_CROSSED,
               EventKind.SAFETY_STOP: ExperimentEvent.TYPE_SAFETY_STOP, EventKind.SAFETY_CLEAR: ExperimentEvent.TYPE_INFO,
               EventKind.CALL: ExperimentEvent.TYPE_CALL, EventKind.INFO: ExperimentEvent.TYPE_INFO,
               EventKind.PAUSE: ExperimentEvent.TYPE_PAUSE, EventKind.RESUME: ExperimentEvent.TYPE_RESUME}


def event_message(kind: EventKind, description: str, data: dict, stamp, source: str, robot_id: str, session_id: str,
                  experiment: str, trial: int) -> ExperimentEvent:
    message = ExperimentEvent(type=EVENT_TYPES[kind], source=source, session_id=session_id, experiment=experiment,
                              trial=int(trial), robot_id=robot_id, description=description,
                              data=[KeyValue(key="kind", value=str(kind))]
                              + [KeyValue(key=str(k), value=str(v)) for k, v in data.items()])
    message.header.stamp = stamp
    return message


# --- robot bridge node: the robot's ASEBA events <-> the simulator's topic interface --------------------------
# (imported here so that this section stays in one block of the shared file)
from poulbot_msgs.msg import RobotState  # noqa: E402
from sensor_msgs.msg import BatteryState  # noqa: E402

NAN = float("nan")


def bridge_battery_message(robot_id: str, stamp, voltage_v: float, fraction: float) -> BatteryState:
    """What the robot reports of its battery; the rest is unknown (NaN), as BatteryState asks."""
    message = BatteryState(voltage=float(voltage_v), percentage=float(fraction), present=True, current=NAN,
                           charge=NAN, capacity=NAN, design_capacity=NAN, temperature=NAN,
                           power_supply_status=BatteryState.POWER_SUPPLY_STATUS_DISCHARGING,
                           power_supply_health=BatteryState.POWER_SUPPLY_HEALTH_UNKNOWN,
                           power_supply_technology=BatteryState.POWER_SUPPLY_TECHNOLOGY_LION, location=robot_id)
    message.header.stamp = stamp
    message.header.frame_id = f"{robot_id}/base_link"
    return message


def bridge_proximity_message(robot_id: str, stamp, ranges_m, range_max_m: float) -> Proximity:
    """24 ranges in sensor order (sensor 0 forward, counter-clockwise); beyond range_max_m is +inf."""
    ranges = np.asarray(ranges_m, dtype=np.float32)
    ranges = np.where((ranges < 0) | (ranges >= range_max_m), np.float32(np.inf), ranges)
    count = Proximity.SENSOR_COUNT
    message = Proximity(ranges_m=ranges, bearings_rad=(2 * np.pi * np.arange(count) / count).astype(np.float32),
                        range_min_m=0.0, range_max_m=float(range_max_m))
    message.header.stamp = stamp
    message.header.frame_id = f"{robot_id}/base_link"
    return message


def bridge_state_message(robot_id: str, stamp, link: int, behavior: str, voltage_v: float, fraction: float,
                         linear_mps: float, angular_radps: float, motors_enabled: bool,
                         led_pattern: str) -> RobotState:
    message = RobotState(robot_id=robot_id, link=int(link), behavior=behavior, battery_voltage_v=float(voltage_v),
                         battery_percentage=float(fraction), linear_velocity_mps=float(linear_mps),
                         angular_velocity_radps=float(angular_radps), motors_enabled=bool(motors_enabled),
                         led_pattern=led_pattern)
    message.header.stamp = stamp
    message.header.frame_id = f"{robot_id}/base_link"
    return message


def led_ring_values(message: LedPattern) -> list[list[float]]:
    """Per ring, the 72 values r0, g0, b0, r1, ... in 0..1 with the pattern's intensity applied."""
    intensity = min(max(float(message.intensity), 0.0), 1.0)
    rgb = np.clip(np.array([(c.r, c.g, c.b) for c in message.colors], dtype=float), 0.0, 1.0) * intensity
    per_ring = LedPattern.LEDS_PER_RING
    return [rgb[ring * per_ring:(ring + 1) * per_ring].ravel().tolist() for ring in range(LedPattern.RING_COUNT)]


def distress_call_position(message) -> np.ndarray | None:
    """(x, y) of a localised distress call (poulbot_msgs/ChickCall), else None (another type, or not localised);
    InputRefused if its position is not one."""
    from poulbot_msgs.msg import ChickCall

    if message.call_type != ChickCall.TYPE_DISTRESS:
        return None
    return inputs.call_position(message.position.x, message.position.y)
