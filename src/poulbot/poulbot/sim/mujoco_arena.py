"""The MuJoCo arena: a 3 x 3 m black floor with 60 cm walls, marXbot-sized robots and chicks, and an
overhead camera, standing in for the lab.

Bodies move in the floor plane only (x, y and yaw joints driven by velocity actuators), so that contacts
between robots, chicks and walls are physical while the simulation stays fast. Each robot:
- a bumper body 17 cm across and 16 cm high (the marXbot base with the PoulBot top board);
- three coloured markers on the top board (front, rear-left, rear-right: an asymmetric triangle that gives
  the heading), a colour set per robot;
- three rings of 24 LEDs round the top of the body, coloured from `<robot>/leds`, visible to the camera;
- 24 infrared rangefinders round the base, 3 cm above the floor, reading up to `ir_range_m`;
- a differential-drive command path with the real robot's limits (poulbot.robot.body, poulbot.sim.diff_drive);
- a battery (poulbot.sim.battery).
Chicks are white-yellow capsule bodies with a head, each of its own size and colour when the scenario's
`chicks.appearance` says so (poulbot.sim.appearance; same mass, so that they move alike). Their behaviour is
poulbot.sim.chick_model, which sees each robot's position, whether it calls, and whether it shows the imprinting
pattern.

`MujocoArena.step_frame()` advances one camera period; `render()` gives the camera's BGR image (through the
scenario's imaging: light, motion blur over the exposure, noise, compression; poulbot.sim.imaging).
Everything is deterministic for a scenario's seed and the same sequence of commands.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from poulbot.robot.body import (  # noqa: F401  (IR_RANGE_M, ROBOT_RADIUS_M re-exported for the sim node, tests)
    IR_HEIGHT_M,
    IR_RANGE_M,
    IR_SENSOR_COUNT,
    LED_RING_COUNT,
    LEDS_PER_RING,
    MARKER_HEIGHT_M,
    MARKER_OFFSETS_M,
    ROBOT_BODY_HEIGHT_M,
    ROBOT_RADIUS_M,
)
from poulbot.sim.appearance import YELLOW_DOWN_RGB, ChickLooks, chick_looks
from poulbot.sim.battery import Battery
from poulbot.sim.camera_model import ImageEffects
from poulbot.sim.chick_model import ChickModel, RobotCues
from poulbot.sim.diff_drive import DiffDriveBase
from poulbot.sim.ground_truth import GroundTruth
from poulbot.sim.scenario import RobotSpec, Scenario
from poulbot.tooling.stamps import seconds_to_ns

LED_RING_HEIGHTS_M = (0.155, 0.13, 0.105)
# The rays start inside the bumper (the sensor's own body is ignored by MuJoCo's rangefinder), so that a body
# pressed against a wall cannot put the ray's origin inside the wall; ranges are then counted from the surface.
IR_SITE_RADIUS_M = 0.07
CHICK_BODY_RADIUS_M = 0.025
CHICK_BODY_HALF_LENGTH_M = 0.015
CHICK_HEIGHT_M = 0.06  # top of the head
CHICK_FEATURE_HEIGHT_M = 0.04  # what the camera sees of a chick's back (DESIGN.md)
CHICK_COLOUR = YELLOW_DOWN_RGB


def _fmt(values) -> str:
    return " ".join(f"{v:.6g}" for v in np.ravel(values))


def build_mjcf(scenario: Scenario, looks: ChickLooks | None = None) -> str:
    """The MJCF model of a scenario's arena (its chicks' sizes and colours drawn from its appearance unless
    given)."""
    if looks is None:
        looks = chick_looks(scenario.appearance, scenario.chick_count, scenario.seed)
    parts, actuators, sensors = [_mjcf_world(scenario)], [], []
    for robot in scenario.robots:
        body, robot_actuators, robot_sensors = _mjcf_robot(robot)
        parts.append(body)
        actuators += robot_actuators
        sensors += robot_sensors
    for index in range(scenario.chick_count):
        body, chick_actuators = _mjcf_chick(f"chick_{index:02d}", looks.length_scale[index], looks.rgb[index])
        parts.append(body)
        actuators += chick_actuators
    parts.append("  </worldbody>\n  <actuator>\n" + "".join(actuators) + "  </actuator>\n")
    if sensors:
        parts.append("  <sensor>\n" + "".join(sensors) + "  </sensor>\n")
    parts.append("</mujoco>\n")
    return "".join(parts)


def _mjcf_world(scenario: Scenario) -> str:
    """The model's head up to the bodies: options, rendering, defaults, light, floor, walls and the camera."""
    size, wall_h = scenario.arena.size_m, scenario.arena.wall_height_m
    cam = scenario.camera
    t = 0.05  # wall thickness
    return f"""<mujoco model="poulbot_arena_{scenario.name}">
  <compiler angle="radian"/>
  <option timestep="{scenario.time_step_s:.6g}" gravity="0 0 -9.81" integrator="implicitfast"/>
  <visual>
    <global offwidth="{cam.width_px}" offheight="{cam.height_px}"/>
    <quality offsamples="0" shadowsize="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.3 0.3 0.3" specular="0 0 0"/>
  </visual>
  <default>
    <geom contype="1" conaffinity="1" friction="0.6 0.005 0.0001" solref="0.01 1"/>
    <default class="deco"><geom contype="0" conaffinity="0" mass="0"/></default>
  </default>
  <worldbody>
    <light directional="true" pos="{size / 2} {size / 2} 4" dir="0 0 -1" castshadow="false" diffuse="0.6 0.6 0.6"/>
    <geom name="floor" type="plane" pos="{size / 2} {size / 2} 0" size="{size / 2 + 0.5} {size / 2 + 0.5} 0.1"
          rgba="0.04 0.04 0.04 1" contype="0" conaffinity="0"/>
    <geom name="wall_south" type="box" pos="{size / 2} {-t} {wall_h / 2}" size="{size / 2 + 2 * t} {t} {wall_h / 2}"
          rgba="0.55 0.55 0.55 1"/>
    <geom name="wall_north" type="box" pos="{size / 2} {size + t} {wall_h / 2}"
          size="{size / 2 + 2 * t} {t} {wall_h / 2}" rgba="0.55 0.55 0.55 1"/>
    <geom name="wall_west" type="box" pos="{-t} {size / 2} {wall_h / 2}" size="{t} {size / 2} {wall_h / 2}"
          rgba="0.5 0.5 0.5 1"/>
    <geom name="wall_east" type="box" pos="{size + t} {size / 2} {wall_h / 2}" size="{t} {size / 2} {wall_h / 2}"
          rgba="0.5 0.5 0.5 1"/>
    <camera name="overhead" pos="{_fmt(cam.position_m)}" xyaxes="1 0 0 0 1 0" fovy="{cam.fovy_deg:.6g}"/>
"""


def _mjcf_robot(robot: RobotSpec) -> tuple[str, list[str], list[str]]:
    """A robot's body (bumper, top board, markers, LEDs, IR sites), its three actuators and its IR sensors."""
    name = robot.robot_id
    x, y = robot.start_m
    body = [f"""    <body name="{name}" pos="{x:.6g} {y:.6g} 0">
      <joint name="{name}_x" type="slide" axis="1 0 0" damping="0.5"/>
      <joint name="{name}_y" type="slide" axis="0 1 0" damping="0.5"/>
      <joint name="{name}_yaw" type="hinge" axis="0 0 1" damping="0.05" ref="0"/>
      <geom name="{name}_bumper" type="cylinder" size="{ROBOT_RADIUS_M} {ROBOT_BODY_HEIGHT_M / 2 - 0.0025}"
            pos="0 0 {ROBOT_BODY_HEIGHT_M / 2 + 0.0025}" mass="1.6" rgba="0.85 0.85 0.88 1"/>
      <geom name="{name}_top" class="deco" type="cylinder" size="{ROBOT_RADIUS_M - 0.004} 0.002"
            pos="0 0 {ROBOT_BODY_HEIGHT_M + 0.001}" rgba="0.12 0.12 0.14 1"/>
"""]
    for index, ((mx, my), colour) in enumerate(zip(MARKER_OFFSETS_M, robot.marker_colours)):
        body.append(f'      <geom name="{name}_marker{index}" class="deco" type="cylinder" size="0.018 0.002" '
                    f'pos="{mx:.6g} {my:.6g} {MARKER_HEIGHT_M - 0.002:.6g}" rgba="{_fmt(colour)} 1"/>\n')
    body += _mjcf_leds(name)
    sites, sensors = _mjcf_infrared(name)
    body += sites
    body.append("    </body>\n")
    actuators = [f'    <velocity name="{name}_vx" joint="{name}_x" kv="200" ctrlrange="-1 1" forcerange="-60 60"/>\n',
                 f'    <velocity name="{name}_vy" joint="{name}_y" kv="200" ctrlrange="-1 1" forcerange="-60 60"/>\n',
                 f'    <velocity name="{name}_wz" joint="{name}_yaw" kv="2" ctrlrange="-10 10" forcerange="-5 5"/>\n']
    return "".join(body), actuators, sensors


def _mjcf_leds(name: str) -> list[str]:
    """The robot's LED rings: dark boxes round the top of the body, coloured at run time."""
    leds = []
    for ring, height in enumerate(LED_RING_HEIGHTS_M):
        for led in range(LEDS_PER_RING):
            angle = 2 * np.pi * led / LEDS_PER_RING
            px, py = (ROBOT_RADIUS_M + 0.002) * np.cos(angle), (ROBOT_RADIUS_M + 0.002) * np.sin(angle)
            leds.append(f'      <geom name="{name}_led{ring}_{led}" class="deco" type="box" '
                        f'size="0.004 0.009 0.006" pos="{px:.6g} {py:.6g} {height}" '
                        f'euler="0 0 {angle:.6g}" rgba="0.1 0.1 0.1 1"/>\n')
    return leds


def _mjcf_infrared(name: str) -> tuple[list[str], list[str]]:
    """The robot's IR ring: a site per sensor (inside the bumper, see IR_SITE_RADIUS_M) and its rangefinder."""
    sites, sensors = [], []
    for sensor in range(IR_SENSOR_COUNT):
        angle = 2 * np.pi * sensor / IR_SENSOR_COUNT
        c, s = np.cos(angle), np.sin(angle)
        sites.append(f'      <site name="{name}_ir{sensor}" pos="{IR_SITE_RADIUS_M * c:.6g} '
                     f'{IR_SITE_RADIUS_M * s:.6g} {IR_HEIGHT_M}" zaxis="{c:.6g} {s:.6g} 0" size="0.002" group="4"/>\n')
        sensors.append(f'    <rangefinder name="{name}_ir{sensor}" site="{name}_ir{sensor}" '
                       f'cutoff="{IR_RANGE_M + ROBOT_RADIUS_M}"/>\n')
    return sites, sensors


def _mjcf_chick(name: str, scale: float = 1.0, rgb=CHICK_COLOUR) -> tuple[str, list[str]]:
    """A chick's body (a capsule and a head, lengths times `scale`) on planar joints, and its three actuators."""
    hl, r, head, height = (CHICK_BODY_HALF_LENGTH_M * scale, CHICK_BODY_RADIUS_M * scale, 0.016 * scale,
                           CHICK_HEIGHT_M * scale)
    body = f"""    <body name="{name}" pos="0 0 0">
      <joint name="{name}_x" type="slide" axis="1 0 0" damping="0.05"/>
      <joint name="{name}_y" type="slide" axis="0 1 0" damping="0.05"/>
      <joint name="{name}_yaw" type="hinge" axis="0 0 1" damping="0.0005"/>
      <geom name="{name}_body" type="capsule" fromto="{-hl} 0 {r + 0.001} {hl} 0 {r + 0.001}" size="{r}"
            mass="0.05" rgba="{_fmt(rgb)} 1"/>
      <geom name="{name}_head" class="deco" type="sphere" size="{head:.6g}" pos="{hl + 0.012 * scale} 0 {height - head}"
            rgba="{_fmt(rgb)} 1"/>
    </body>
"""
    actuators = [f'    <velocity name="{name}_vx" joint="{name}_x" kv="3" ctrlrange="-1 1" forcerange="-0.6 0.6"/>\n',
                 f'    <velocity name="{name}_vy" joint="{name}_y" kv="3" ctrlrange="-1 1" forcerange="-0.6 0.6"/>\n',
                 f'    <velocity name="{name}_wz" joint="{name}_yaw" kv="0.002" ctrlrange="-15 15" '
                 'forcerange="-0.05 0.05"/>\n']
    return body, actuators


@dataclass
class RobotSound:
    """What the robot's speaker is doing: calling until `until_s` (inf = until stopped)."""

    until_s: float = -1.0
    sound_name: str = ""

    def calling(self, now_s: float) -> bool:
        return now_s < self.until_s


@dataclass
class SimRobot:
    spec: RobotSpec
    drive: DiffDriveBase
    battery: Battery = field(default_factory=Battery)
    sound: RobotSound = field(default_factory=RobotSound)
    led_rgb: np.ndarray = field(default_factory=lambda: np.zeros((LED_RING_COUNT * LEDS_PER_RING, 3)))
    led_intensity: float = 0.0
    pattern_name: str = ""
    led_pattern: Any = None  # a moving poulbot.robot.led_patterns.LedPatternSpec, shown at every control step


class MujocoArena:
    """A scenario's arena in MuJoCo. Configure with a Scenario; `set_command`, `set_leds`, `play_call` are the
    robots' inputs; `step_frame` advances one camera period; `render`, `proximity`, `ground_truth` read it."""

    def __init__(self, scenario: Scenario, render: bool = True):
        if render:
            os.environ.setdefault("MUJOCO_GL", "egl")
        import mujoco

        self._mj = mujoco
        self.scenario = scenario
        self.chick_looks = chick_looks(scenario.appearance, scenario.chick_count, scenario.seed)
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(scenario, self.chick_looks))
        self.data = mujoco.MjData(self.model)
        self.time_s = 0.0
        self.step_count = 0
        self.frame_count = 0
        names = lambda kind, name: mujoco.mj_name2id(self.model, kind, name)  # noqa: E731
        joint = mujoco.mjtObj.mjOBJ_JOINT
        actuator = mujoco.mjtObj.mjOBJ_ACTUATOR
        geom = mujoco.mjtObj.mjOBJ_GEOM

        def addresses(prefix_names: list[str]):
            qpos = np.array([[self.model.jnt_qposadr[names(joint, f"{n}_{axis}")] for axis in ("x", "y", "yaw")]
                             for n in prefix_names], dtype=int).reshape(-1, 3)
            qvel = np.array([[self.model.jnt_dofadr[names(joint, f"{n}_{axis}")] for axis in ("x", "y", "yaw")]
                             for n in prefix_names], dtype=int).reshape(-1, 3)
            ctrl = np.array([[names(actuator, f"{n}_{axis}") for axis in ("vx", "vy", "wz")]
                             for n in prefix_names], dtype=int).reshape(-1, 3)
            return qpos, qvel, ctrl

        robot_names = [r.robot_id for r in scenario.robots]
        self.chick_names = [f"chick_{i:02d}" for i in range(scenario.chick_count)]
        self._robot_qpos, self._robot_qvel, self._robot_ctrl = addresses(robot_names)
        self._chick_qpos, self._chick_qvel, self._chick_ctrl = addresses(self.chick_names)
        self._led_geoms = np.array([[names(geom, f"{n}_led{ring}_{led}") for ring in range(LED_RING_COUNT)
                                     for led in range(LEDS_PER_RING)] for n in robot_names], dtype=int)
        self._ir_sensors = np.array([[self.model.sensor_adr[names(mujoco.mjtObj.mjOBJ_SENSOR, f"{n}_ir{k}")]
                                      for k in range(IR_SENSOR_COUNT)] for n in robot_names], dtype=int)

        self.robots: dict[str, SimRobot] = {}
        for index, spec in enumerate(scenario.robots):
            drive = DiffDriveBase(limits=scenario.limits,
                                  pose=np.array([*spec.start_m, spec.start_heading_rad], dtype=float))
            self.robots[spec.robot_id] = SimRobot(spec=spec, drive=drive)
            # Body placed at the start position by the body's pos; the yaw joint starts at the heading.
            self.data.qpos[self._robot_qpos[index, 2]] = spec.start_heading_rad
        self.chicks = ChickModel(scenario.chick_count, population=scenario.population, arena=scenario.arena,
                                 seed=scenario.seed, release_m=scenario.release_m,
                                 release_radius_m=scenario.release_radius_m,
                                 classes=None if scenario.chick_classes is None else np.array(scenario.chick_classes))
        start = self._clear_of_robots(self.chicks.initial_positions())
        rng = np.random.default_rng(scenario.seed + 7919)
        if scenario.chick_count:
            self.data.qpos[self._chick_qpos[:, 0]] = start[:, 0]
            self.data.qpos[self._chick_qpos[:, 1]] = start[:, 1]
            self.data.qpos[self._chick_qpos[:, 2]] = rng.uniform(-np.pi, np.pi, scenario.chick_count)
        mujoco.mj_forward(self.model, self.data)
        # mujoco.Renderer and MjData, made at the first render (mujoco has no type information)
        self._renderer: Any = None
        self._exposure_data: Any = None
        self._effects = ImageEffects(scenario.camera, seed=scenario.seed, imaging=scenario.imaging,
                                     arena_size_m=scenario.arena.size_m) if render else None

    def _clear_of_robots(self, positions: np.ndarray) -> np.ndarray:
        """Release positions moved radially out of any robot's body (a release disc may overlap a robot)."""
        largest = float(self.chick_looks.length_scale.max(initial=1.0))
        clearance = ROBOT_RADIUS_M + CHICK_BODY_RADIUS_M * largest + CHICK_BODY_HALF_LENGTH_M * largest + 0.01
        positions = positions.copy()
        for spec in self.scenario.robots:
            offset = positions - np.asarray(spec.start_m)
            distance = np.linalg.norm(offset, axis=1)
            inside = distance < clearance
            direction = np.where(distance[:, None] > 1e-9, offset / np.maximum(distance, 1e-9)[:, None], [1.0, 0.0])
            positions[inside] = np.asarray(spec.start_m) + direction[inside] * clearance
        return self.scenario.arena.clip(positions, CHICK_BODY_RADIUS_M * largest + CHICK_BODY_HALF_LENGTH_M * largest)

    # -- inputs ------------------------------------------------------------------------------------------
    def set_command(self, robot_id: str, linear_mps: float, angular_radps: float) -> None:
        self.robots[robot_id].drive.command(linear_mps, angular_radps)

    def set_leds(self, robot_id: str, rgb: np.ndarray, intensity: float, pattern_name: str = "") -> None:
        """`rgb`: (72, 3) in 0..1, ring after ring; `intensity` 0..1 scales them."""
        robot = self.robots[robot_id]
        robot.led_rgb = np.clip(np.asarray(rgb, dtype=float).reshape(LED_RING_COUNT * LEDS_PER_RING, 3), 0, 1)
        robot.led_intensity = float(np.clip(intensity, 0.0, 1.0))
        robot.pattern_name = pattern_name
        index = list(self.robots).index(robot_id)
        shown = 0.1 + 0.9 * robot.led_rgb * robot.led_intensity  # an unlit LED is dark grey, not black
        self.model.geom_rgba[self._led_geoms[index], :3] = shown
        robot.led_pattern = None  # (a static set replaces a moving pattern)

    def set_led_pattern(self, robot_id: str, pattern: Any) -> None:
        """A pattern (poulbot.robot.led_patterns.LedPatternSpec) shown turned and blinked at the arena's time."""
        self.set_leds(robot_id, pattern.colours_at(self.time_s), pattern.intensity, pattern.name)
        self.robots[robot_id].led_pattern = pattern if pattern.moving else None

    def _show_led_patterns(self) -> None:
        for robot_id, robot in self.robots.items():
            if robot.led_pattern is not None:
                self.set_led_pattern(robot_id, robot.led_pattern)

    def play_call(self, robot_id: str, duration_s: float, sound_name: str = "") -> None:
        """The robot calls for `duration_s` from now (inf = until `stop_call`)."""
        self.robots[robot_id].sound = RobotSound(until_s=self.time_s + duration_s, sound_name=sound_name)

    def stop_call(self, robot_id: str) -> None:
        self.robots[robot_id].sound = RobotSound()

    # -- state ---------------------------------------------------------------------------------------------
    def robot_poses(self) -> np.ndarray:
        """(M, 3) x, y, heading (in (-pi, pi]) of every robot."""
        poses = self.data.qpos[self._robot_qpos].copy() + np.array(
            [[*r.spec.start_m, 0.0] for r in self.robots.values()]).reshape(-1, 3)
        poses[:, 2] = np.arctan2(np.sin(poses[:, 2]), np.cos(poses[:, 2]))
        return poses

    def robot_velocities(self) -> np.ndarray:
        """(M, 3) world vx, vy and yaw rate of every robot."""
        return self.data.qvel[self._robot_qvel].copy()

    def chick_positions(self) -> np.ndarray:
        return self.data.qpos[self._chick_qpos[:, :2]].copy().reshape(-1, 2)

    def chick_headings(self) -> np.ndarray:
        yaw = self.data.qpos[self._chick_qpos[:, 2]]
        return np.arctan2(np.sin(yaw), np.cos(yaw))

    def chick_velocities(self) -> np.ndarray:
        return self.data.qvel[self._chick_qvel[:, :2]].copy().reshape(-1, 2)

    def proximity(self) -> np.ndarray:
        """(M, 24) IR ranges in metres, +inf when nothing is within range; sensor 0 forward, counter-clockwise."""
        raw = self.data.sensordata[self._ir_sensors]
        ranges = np.maximum(raw - (ROBOT_RADIUS_M - IR_SITE_RADIUS_M), 0.0)
        ranges[(raw < 0) | (ranges >= IR_RANGE_M)] = np.inf
        return ranges

    def chick_visibility(self) -> np.ndarray:
        """(N,) True where the camera's line of sight to the chick's back passes clear of every robot body."""
        chicks = self.chick_positions()
        if len(chicks) == 0 or not self.robots:
            return np.ones(len(chicks), dtype=bool)
        camera = self.scenario.camera.position_m
        # Along the ray from the chick's back to the camera, the part below the robots' top is where a robot
        # can hide it: from height CHICK_FEATURE_HEIGHT_M up to ROBOT_BODY_HEIGHT_M.
        rise = (ROBOT_BODY_HEIGHT_M - CHICK_FEATURE_HEIGHT_M) / (camera[2] - CHICK_FEATURE_HEIGHT_M)
        start = chicks
        end = chicks + (camera[:2] - chicks) * rise
        robots = self.robot_poses()[:, :2]
        segment = (end - start)[:, None, :]
        to_robot = robots[None, :, :] - start[:, None, :]
        length2 = np.maximum((segment**2).sum(-1), 1e-12)
        along = np.clip((to_robot * segment).sum(-1) / length2, 0.0, 1.0)
        closest = start[:, None, :] + along[..., None] * segment
        distance = np.linalg.norm(closest - robots[None, :, :], axis=-1)
        return ~np.any(distance < ROBOT_RADIUS_M, axis=1)

    def ground_truth(self) -> GroundTruth:
        count = self.scenario.chick_count
        return GroundTruth(
            time_ns=self.time_ns, step=self.step_count, robot_ids=list(self.robots),
            robot_poses=self.robot_poses(), robot_velocities=self.robot_velocities()[:, :2],
            chick_positions=self.chick_positions(), chick_headings=self.chick_headings(),
            chick_velocities=self.chick_velocities(), chick_classes=self.chicks.classes.copy(),
            chick_activities=self.chicks.activities(), chick_visible=self.chick_visibility(),
            chick_calling=np.zeros(count, dtype=bool))

    # -- stepping ------------------------------------------------------------------------------------------
    def _control(self, dt_s: float) -> None:
        poses = self.robot_poses()
        for index, robot in enumerate(self.robots.values()):
            linear, angular = robot.drive.shape(dt_s)
            heading = poses[index, 2]
            self.data.ctrl[self._robot_ctrl[index]] = [linear * np.cos(heading), linear * np.sin(heading), angular]
            robot.drive.pose = poses[index]
            robot.battery.drain(dt_s, linear / max(robot.drive.limits.max_linear_mps, 1e-9),
                                float(robot.led_rgb.mean() * robot.led_intensity), robot.sound.calling(self.time_s))
            if robot.battery.empty:
                robot.drive.command(0.0, 0.0)
        if self.scenario.chick_count:
            velocities = self.robot_velocities()
            cues = RobotCues(
                positions_m=poses[:, :2], velocities_mps=velocities[:, :2],
                calling=np.array([r.sound.calling(self.time_s) for r in self.robots.values()], dtype=bool),
                pattern_intensity=np.array([r.led_intensity if r.pattern_name == self.scenario.imprinting_pattern
                                            else 0.0 for r in self.robots.values()]))
            desired = self.chicks.update(dt_s, self.chick_positions(), self.chick_velocities(), cues)
            headings = self.chick_headings()
            speed = np.linalg.norm(desired, axis=1)
            target = np.where(speed > 0.02, np.arctan2(desired[:, 1], desired[:, 0]), headings)
            turn = np.arctan2(np.sin(target - headings), np.cos(target - headings))
            self.data.ctrl[self._chick_ctrl[:, 0]] = desired[:, 0]
            self.data.ctrl[self._chick_ctrl[:, 1]] = desired[:, 1]
            self.data.ctrl[self._chick_ctrl[:, 2]] = np.clip(6.0 * turn, -12.0, 12.0)

    def step_control(self) -> None:
        """Advance one control period (the chicks decide, the robots' commands are shaped, physics runs)."""
        steps = self.scenario.steps_per_control
        self._control(steps * self.scenario.time_step_s)
        self._mj.mj_step(self.model, self.data, nstep=steps)
        self.step_count += steps
        self.time_s = self.step_count * self.scenario.time_step_s
        self._show_led_patterns()

    def step_frame(self) -> None:
        """Advance one camera period."""
        for _ in range(self.scenario.steps_per_frame // self.scenario.steps_per_control):
            self.step_control()
        self.frame_count += 1

    @property
    def time_ns(self) -> int:
        return seconds_to_ns(self.step_count * self.scenario.time_step_s)

    def render(self) -> np.ndarray:
        """The overhead camera's BGR uint8 image (H, W, 3), with the configured imaging, distortion, blur and
        noise."""
        if self._effects is None:
            raise RuntimeError("this arena was built with render=False")
        if self._renderer is None:
            cam = self.scenario.camera
            self._renderer = self._mj.Renderer(self.model, cam.height_px, cam.width_px)
            # What a camera sees: no sensor rays, no sites.
            self._scene_option = self._mj.MjvOption()
            self._scene_option.flags[self._mj.mjtVisFlag.mjVIS_RANGEFINDER] = 0
            # No shadows, reflections, skybox or haze: the lab's diffuse lighting, and a third of the cost.
            for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_HAZE"):
                self._renderer.scene.flags[getattr(self._mj.mjtRndFlag, flag)] = 0
        if self.scenario.imaging.motion_blur:
            return self._effects.apply(self._render_exposure(), self.time_s)
        self._renderer.update_scene(self.data, camera="overhead", scene_option=self._scene_option)
        return self._effects.apply(self._renderer.render(), self.time_s)

    def _render_exposure(self) -> np.ndarray:
        """The ideal RGB render averaged over the exposure (float32): the scene drawn at evenly spaced instants
        of an exposure centred on now (so that ground truth stays at the blur's centre), each pose extrapolated
        from the current velocities in a scratch MjData, leaving the physics untouched. Every joint is a slide
        or a hinge, so qpos and qvel line up."""
        mj, imaging = self._mj, self.scenario.imaging
        if self._exposure_data is None:
            self._exposure_data = mj.MjData(self.model)
        scratch = self._exposure_data
        total = None
        for offset_s in np.linspace(-imaging.exposure_s / 2, imaging.exposure_s / 2, imaging.motion_blur_samples):
            scratch.qpos[:] = self.data.qpos + self.data.qvel * offset_s
            mj.mj_kinematics(self.model, scratch)
            mj.mj_camlight(self.model, scratch)
            self._renderer.update_scene(scratch, camera="overhead", scene_option=self._scene_option)
            frame = self._renderer.render()
            total = frame.astype(np.float32) if total is None else np.add(total, frame, out=total)
        assert total is not None  # motion_blur_samples >= 1
        total /= imaging.motion_blur_samples
        return total

    def render_labels(self) -> np.ndarray:
        """(H, W) int labels of what each pixel of the ideal (undistorted) render shows: -1 floor or nothing,
        0..N-1 chick index, 1000 + m robot m, 2000 a wall. Ground truth for the vision tests."""
        mj = self._mj
        if getattr(self, "_label_renderer", None) is None:
            cam = self.scenario.camera
            self._label_renderer = mj.Renderer(self.model, cam.height_px, cam.width_px)
            self._label_renderer.enable_segmentation_rendering()
            option = mj.MjvOption()
            option.flags[mj.mjtVisFlag.mjVIS_RANGEFINDER] = 0
            self._label_option = option
            body_of_geom = self.model.geom_bodyid
            lookup = np.full(self.model.ngeom, -1, dtype=int)
            bodies = {mj.mj_id2name(self.model, mj.mjtObj.mjOBJ_BODY, b): b for b in range(self.model.nbody)}
            for index, name in enumerate(self.chick_names):
                lookup[body_of_geom == bodies[name]] = index
            for index, robot_id in enumerate(self.robots):
                lookup[body_of_geom == bodies[robot_id]] = 1000 + index
            for wall in ("wall_south", "wall_north", "wall_west", "wall_east"):
                lookup[mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_GEOM, wall)] = 2000
            self._geom_labels = lookup
        self._label_renderer.update_scene(self.data, camera="overhead", scene_option=self._label_option)
        segmentation = self._label_renderer.render()
        geom_ids, object_types = segmentation[..., 0], segmentation[..., 1]
        labels = np.full(geom_ids.shape, -1, dtype=int)
        is_geom = (object_types == int(mj.mjtObj.mjOBJ_GEOM)) & (geom_ids >= 0)
        labels[is_geom] = self._geom_labels[geom_ids[is_geom]]
        return labels

    def close(self) -> None:
        if getattr(self, "_label_renderer", None) is not None:
            self._label_renderer.close()
            self._label_renderer = None
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
