"""mujoco_sim: the MuJoCo arena (poulbot.sim.mujoco_arena) as a node, standing in for the robots and the
camera. It owns time: /clock follows the physics, and every output is stamped in sim time, so the graph runs
on `use_sim_time`. With `real_time_factor` 0 it runs as fast as it can; otherwise it is locked to that many
times real time.

Per robot (in the robot's namespace): subscribes `cmd_vel`, `leds`, `call`; publishes `proximity`, `battery`,
`state`. Globally: `camera/image_raw` (bgr8), `camera/camera_info`, `sim/ground_truth` at the camera rate.

Commands are checked as the real robot's bridge checks them (poulbot.robot.commands): a NaN/inf speed is refused
and the robot stopped, finite speeds are clamped to the limits; an LED pattern or call with a field out of its
range is refused whole. Each refusal is counted by kind (health_of(node): logged once per kind, /diagnostics)."""
from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import numpy as np
from geometry_msgs.msg import Twist
from poulbot_msgs.msg import BehaviorStatus, GroundTruthAgentArray, LedPattern, Proximity, RobotState, SoundCall
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import BatteryState, CameraInfo, Image

from poulbot.robot.commands import CommandError, check_call, check_twist
from poulbot.robot.led_patterns import pattern_from_message
from poulbot.sim.mujoco_arena import IR_RANGE_M, MujocoArena
from poulbot.sim.presets import PRESETS
from poulbot.sim.scenario import ScenarioError, load_scenario
from poulbot.tooling.config_files import named_config_file
from poulbot.tooling.node_health import health_of
from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import command_qos, sensor_qos, state_qos
from poulbot.tooling.ros_params import ParamSpec, ParameterError, ParameterNode
from poulbot_sim.conversions import (battery_message, call_duration_s, camera_info_message, ground_truth_message,
                                     image_message, proximity_message, robot_state_message,
                                     stamp_from_ns)

PARAMETERS = [
    ParamSpec("scenario", "group_test", "scenario YAML: a path, or the name of one in poulbot_sim's "
              "config/scenarios/", read_only=True),
    ParamSpec("preset", "", "simulator preset: easy, lab or hard (poulbot.sim.presets); empty = "
              "$POULBOT_SIM_PRESET or the scenario's", choices=("", *PRESETS), read_only=True),
    ParamSpec("seed", -1, "random seed (-1 = the scenario's)", range=(-1, 2**31 - 1), read_only=True),
    ParamSpec("chick_count", -1, "number of chicks (-1 = the scenario's)", range=(-1, 200), read_only=True),
    ParamSpec("real_time_factor", 1.0, "sim seconds per wall second; 0 = as fast as possible", range=(0.0, 100.0)),
    ParamSpec("publish_images", True, "render and publish camera/image_raw (off: physics and sensors only)",
              read_only=True),
    ParamSpec("camera_width_px", 0, "image width (0 = the scenario's, 1032 by default)", range=(0, 8192),
              read_only=True),
    ParamSpec("camera_height_px", 0, "image height (0 = the scenario's, 778 by default)", range=(0, 8192),
              read_only=True),
    ParamSpec("camera_rate_hz", 0.0, "frame rate in sim time (0 = the scenario's, 10 by default)",
              range=(0.0, 120.0), read_only=True),
    ParamSpec("camera_height_m", 0.0, "camera height above the floor (0 = the scenario's)", range=(0.0, 20.0),
              read_only=True),
    ParamSpec("camera_fovy_deg", 0.0, "vertical field of view of the lens (0 = the scenario's)",
              range=(0.0, 170.0), read_only=True),
    ParamSpec("camera_distortion", [0.0, 0.0, 0.0, 0.0, 0.0], "plumb_bob lens distortion k1 k2 p1 p2 k3 "
              "(all 0 = the scenario's)", read_only=True),
    ParamSpec("image_noise_sigma", -1.0, "Gaussian image noise in grey levels (-1 = the scenario's)",
              range=(-1.0, 100.0), read_only=True),
    ParamSpec("image_blur_sigma_px", -1.0, "Gaussian blur in pixels (-1 = the scenario's)", range=(-1.0, 20.0),
              read_only=True),
    ParamSpec("max_linear_mps", 0.3, "robots' maximum linear speed", range=(0.0, 0.5)),
    ParamSpec("max_angular_radps", 3.0, "robots' maximum angular speed", range=(0.0, 10.0)),
    ParamSpec("max_linear_accel_mps2", 0.5, "robots' maximum linear acceleration", range=(0.01, 5.0)),
    ParamSpec("command_timeout_s", 0.5, "a robot stops when no cmd_vel arrived for this long (sim time)",
              range=(0.05, 5.0)),
    ParamSpec("snapshot_period_s", 0.0, "write a PNG of the camera image every this many sim seconds (0 = never)",
              range=(0.0, 3600.0)),
    ParamSpec("snapshot_dir", "", "folder of the snapshots; empty = frames/ in the run folder ($POULBOT_RUN_DIR) "
              "or the current directory", read_only=True),
    ParamSpec("state_rate_hz", 10.0, "rate of proximity, battery and state, in sim time", range=(1.0, 100.0),
              read_only=True),
]
LIMIT_PARAMETERS = ("max_linear_mps", "max_angular_radps", "max_linear_accel_mps2", "command_timeout_s")


def _scenario_path(value: str) -> Path:
    return named_config_file(value, "poulbot_sim", "scenarios", __file__)


class MujocoSimNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("mujoco_sim", PARAMETERS, **node_kwargs)
        p = self.params.values
        try:
            scenario = load_scenario(_scenario_path(p["scenario"]), preset=p["preset"] or None)
            scenario = self._override(scenario, p)
        except ScenarioError as error:
            raise ParameterError(str(error)) from None
        self.arena = MujocoArena(scenario, render=p["publish_images"])
        self.scenario = scenario
        self._apply_limits()
        self.add_post_set_parameters_callback(lambda _params: self._apply_limits())

        self.clock_pub = self.create_publisher(Clock, "/clock", 10)
        self.image_pub = self.create_publisher(Image, "camera/image_raw", sensor_qos())
        self.info_pub = self.create_publisher(CameraInfo, "camera/camera_info", sensor_qos())
        self.truth_pub = self.create_publisher(GroundTruthAgentArray, "sim/ground_truth", state_qos())
        self.robot_pubs = {}
        self.behaviors = {}  # robot id -> (active primitive, safety stop) from behavior/status, for <robot>/state
        self.create_subscription(BehaviorStatus, "behavior/status", self._on_behavior_status, state_qos())
        for robot_id in self.arena.robots:
            self.robot_pubs[robot_id] = (
                self.create_publisher(Proximity, f"{robot_id}/proximity", state_qos()),
                self.create_publisher(BatteryState, f"{robot_id}/battery", state_qos()),
                self.create_publisher(RobotState, f"{robot_id}/state", state_qos()))
            self.create_subscription(Twist, f"{robot_id}/cmd_vel", lambda m, r=robot_id: self._on_cmd_vel(r, m),
                                     command_qos())
            self.create_subscription(LedPattern, f"{robot_id}/leds",
                                     lambda m, r=robot_id: self._on_leds(r, m), state_qos())
            self.create_subscription(SoundCall, f"{robot_id}/call",
                                     lambda m, r=robot_id: self._on_call(r, m), state_qos())
        self.state_period_ns = int(round(1e9 / p["state_rate_hz"]))
        self.next_state_ns = 0
        self.frames_published = 0
        self.next_snapshot_ns = 0
        self._wall_start = time.monotonic()
        self._sim_start_ns = 0
        self._rate_in_use = None
        # Short wall timer: each tick runs the physics up to where the real-time lock allows (or one frame
        # when running as fast as possible), then returns so that commands are handled between frames.
        self.timer = self.create_timer(0.002, self._tick)
        cam = scenario.camera
        self.get_logger().info(
            f"scenario '{scenario.name}' (preset {scenario.preset}): {len(scenario.robots)} robot(s), "
            f"{scenario.chick_count} chicks, seed {scenario.seed}; camera {cam.width_px}x{cam.height_px} at "
            f"{cam.rate_hz:g} Hz"
            f"{'' if p['publish_images'] else ' (not rendered)'}; real-time factor "
            f"{p['real_time_factor'] or 'as fast as possible'}")

    @staticmethod
    def _override(scenario, p):
        camera_changes = {key: p[param] for key, param in (
            ("width_px", "camera_width_px"), ("height_px", "camera_height_px"), ("rate_hz", "camera_rate_hz"),
            ("height_m", "camera_height_m"), ("fovy_deg", "camera_fovy_deg")) if p[param] > 0}
        if any(abs(c) > 0 for c in p["camera_distortion"]):
            if len(p["camera_distortion"]) != 5:
                raise ScenarioError(f"camera_distortion needs 5 values (k1 k2 p1 p2 k3), got {p['camera_distortion']}")
            camera_changes["distortion"] = tuple(p["camera_distortion"])
        if p["image_noise_sigma"] >= 0:
            camera_changes["noise_sigma"] = p["image_noise_sigma"]
        if p["image_blur_sigma_px"] >= 0:
            camera_changes["blur_sigma_px"] = p["image_blur_sigma_px"]
        try:
            camera = dataclasses.replace(scenario.camera, **camera_changes)
        except ValueError as error:
            raise ScenarioError(str(error)) from None
        changes = {"camera": camera}
        if p["seed"] >= 0:
            changes["seed"] = p["seed"]
        if p["chick_count"] >= 0:
            changes["chick_count"], changes["chick_classes"] = p["chick_count"], None
        return dataclasses.replace(scenario, **changes)

    def _apply_limits(self) -> None:
        for robot in self.arena.robots.values():
            for name in LIMIT_PARAMETERS:
                setattr(robot.drive.limits, name, self.params.values[name])

    def _on_behavior_status(self, message: BehaviorStatus) -> None:
        if message.robot_id in self.arena.robots:
            self.behaviors[message.robot_id] = (message.active_primitive, message.safety_stop)

    def _refuse(self, robot_id: str, error: CommandError) -> None:
        health_of(self).refuse(error.kind, f"{robot_id}: {error}")

    def _on_cmd_vel(self, robot_id: str, message: Twist) -> None:
        limits = self.arena.robots[robot_id].drive.limits
        try:
            linear, angular = check_twist(message.linear.x, message.angular.z, limits.max_linear_mps,
                                          limits.max_angular_radps)
        except CommandError as error:
            self._refuse(robot_id, error)
            linear = angular = 0.0  # unreadable: stop rather than let the previous command run on
        self.arena.set_command(robot_id, linear, angular)

    def _on_leds(self, robot_id: str, message: LedPattern) -> None:
        try:
            pattern = pattern_from_message(message)  # (checked as the bridge checks it)
        except CommandError as error:
            self._refuse(robot_id, error)
            return
        self.arena.set_led_pattern(robot_id, pattern)

    def _on_call(self, robot_id: str, message: SoundCall) -> None:
        try:
            play = check_call(message)
        except CommandError as error:
            self._refuse(robot_id, error)
            return
        if play:
            self.arena.play_call(robot_id, call_duration_s(message), message.sound_name)
        else:
            self.arena.stop_call(robot_id)

    def _tick(self) -> None:
        factor = self.params.values["real_time_factor"]
        if factor != self._rate_in_use:  # (re)anchor the real-time lock when the factor changes
            self._rate_in_use, self._wall_start, self._sim_start_ns = factor, time.monotonic(), self.arena.time_ns
        if factor > 0:
            allowed_ns = self._sim_start_ns + (time.monotonic() - self._wall_start) * factor * 1e9
            frame_ns = 1e9 / self.scenario.camera.rate_hz
            if self.arena.time_ns + frame_ns > allowed_ns:
                return
        self._frame()

    def _frame(self) -> None:
        arena = self.arena
        for _ in range(self.scenario.steps_per_frame // self.scenario.steps_per_control):
            arena.step_control()
            stamp = stamp_from_ns(arena.time_ns)
            self.clock_pub.publish(Clock(clock=stamp))
            if arena.time_ns >= self.next_state_ns:
                self.next_state_ns += self.state_period_ns
                self._publish_robot_state(stamp)
        arena.frame_count += 1
        stamp = stamp_from_ns(arena.time_ns)
        if self.params.values["publish_images"]:
            image = arena.render()
            self.image_pub.publish(image_message(image, stamp))
            self.info_pub.publish(camera_info_message(self.scenario.camera, stamp))
            self._maybe_snapshot(image)
        self.truth_pub.publish(ground_truth_message(arena.ground_truth(), stamp))
        self.frames_published += 1

    def _maybe_snapshot(self, image) -> None:
        period_s = self.params.values["snapshot_period_s"]
        if period_s <= 0 or self.arena.time_ns < self.next_snapshot_ns:
            return
        import cv2

        self.next_snapshot_ns = self.arena.time_ns + int(period_s * 1e9)
        folder = Path(self.params.values["snapshot_dir"] or Path(os.environ.get("POULBOT_RUN_DIR", ".")) / "frames")
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"frame_{self.arena.time_ns / 1e9:09.3f}s.png"
        if not cv2.imwrite(str(path), image):
            self.get_logger().warning(f"could not write snapshot {path}")

    def _publish_robot_state(self, stamp) -> None:
        ranges = self.arena.proximity()
        velocities = self.arena.robot_velocities()
        poses = self.arena.robot_poses()
        for index, (robot_id, robot) in enumerate(self.arena.robots.items()):
            proximity_pub, battery_pub, state_pub = self.robot_pubs[robot_id]
            proximity_pub.publish(proximity_message(robot_id, stamp, ranges[index], IR_RANGE_M))
            battery_pub.publish(battery_message(robot_id, stamp, robot.battery))
            heading = poses[index, 2]
            linear = float(velocities[index, 0] * np.cos(heading) + velocities[index, 1] * np.sin(heading))
            behavior, safety_stop = self.behaviors.get(robot_id, ("", False))
            state_pub.publish(robot_state_message(robot_id, stamp, robot.battery, linear, float(velocities[index, 2]),
                                                  not robot.drive.timed_out and not robot.battery.empty
                                                  and not safety_stop, robot.pattern_name, behavior))

    def close(self) -> None:
        self.arena.close()


main = main_for(MujocoSimNode)
