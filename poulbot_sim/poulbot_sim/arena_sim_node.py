"""arena_sim: the kinematic arena (poulbot.sim.kinematic_arena) as a node. It owns time: it publishes /clock,
so that the rest of the graph runs on sim time (use_sim_time), as fast as `real_time_factor` allows.

cmd_vel is checked as the real robot's bridge checks it (poulbot.robot.commands): a NaN/inf speed is refused
(counted by health_of(node), logged once) and the robot stopped; finite speeds are clamped to the limits."""
from __future__ import annotations

import math

from geometry_msgs.msg import Twist
from poulbot_msgs.msg import GroundTruthAgentArray, RobotState
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from poulbot.robot.body import (COMMAND_TIMEOUT_S, MAX_ANGULAR_RADPS, MAX_LINEAR_ACCEL_MPS2, MAX_LINEAR_MPS,
                                DiffDriveLimits)
from poulbot.robot.commands import CommandError, check_twist
from poulbot.sim.battery import Battery
from poulbot.sim.diff_drive import DiffDriveBase
from poulbot.sim.kinematic_arena import KinematicArena
from poulbot.tooling.node_health import health_of
from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import command_qos, state_qos
from poulbot.tooling.ros_params import ParamSpec, ParameterNode
from poulbot.tooling.stamps import split_ns
from poulbot_sim.conversions import ground_truth_message, robot_state_message

PARAMETERS = [
    ParamSpec("robot_id", "poulbot1", "namespace of the simulated robot", read_only=True),
    ParamSpec("chick_count", 8, "number of chicks", range=(0, 60), read_only=True),
    ParamSpec("seed", 0, "random seed of the population and of the chicks' motion", range=(0, 2**31 - 1),
              read_only=True),
    ParamSpec("time_step_s", 0.02, "simulation step", range=(0.001, 0.1), read_only=True),
    ParamSpec("real_time_factor", 1.0, "sim seconds per wall second (the sim steps on a wall timer)",
              range=(0.1, 20.0)),
    ParamSpec("publish_rate_hz", 10.0, "rate of ground truth and robot state, in sim time", range=(1.0, 100.0)),
    ParamSpec("max_linear_mps", MAX_LINEAR_MPS, "robot's maximum linear speed", range=(0.0, 0.5)),
    ParamSpec("max_angular_radps", MAX_ANGULAR_RADPS, "robot's maximum angular speed", range=(0.0, 10.0)),
    ParamSpec("max_linear_accel_mps2", MAX_LINEAR_ACCEL_MPS2, "robot's maximum linear acceleration", range=(0.01, 5.0)),
    ParamSpec("command_timeout_s", COMMAND_TIMEOUT_S,
              "the robot stops when no cmd_vel arrived for this long (sim time)", range=(0.05, 5.0)),
    ParamSpec("robot_start_x_m", 0.3, "robot's initial x", range=(0.1, 2.9), read_only=True),
    ParamSpec("robot_start_y_m", 0.3, "robot's initial y", range=(0.1, 2.9), read_only=True),
    ParamSpec("robot_start_heading_rad", math.pi / 4, "robot's initial heading", range=(-math.pi, math.pi),
              read_only=True),
]


class ArenaSimNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("arena_sim", PARAMETERS, **node_kwargs)
        p = self.params.values
        limits = DiffDriveLimits(max_linear_mps=p["max_linear_mps"], max_angular_radps=p["max_angular_radps"],
                                 max_linear_accel_mps2=p["max_linear_accel_mps2"],
                                 command_timeout_s=p["command_timeout_s"])
        robot = DiffDriveBase(limits=limits)
        robot.pose[:] = [p["robot_start_x_m"], p["robot_start_y_m"], p["robot_start_heading_rad"]]
        self.sim = KinematicArena(chick_count=p["chick_count"], seed=p["seed"], robot=robot)
        self.robot_id = p["robot_id"]
        self.battery = Battery()
        self.step_count = 0
        self.sim_time_ns = 0
        self.next_publish_ns = 0
        self.behavior = ""

        self.clock_pub = self.create_publisher(Clock, "/clock", 10)
        self.truth_pub = self.create_publisher(GroundTruthAgentArray, "sim/ground_truth", state_qos())
        self.state_pub = self.create_publisher(RobotState, f"{self.robot_id}/state", state_qos())
        self.create_subscription(Twist, f"{self.robot_id}/cmd_vel", self._on_cmd_vel, command_qos())
        self.add_post_set_parameters_callback(lambda _params: self._apply_limits())
        self.timer = self.create_timer(p["time_step_s"] / p["real_time_factor"], self._step)
        self.get_logger().info(f"kinematic arena: {p['chick_count']} chicks, seed {p['seed']}, "
                               f"x{p['real_time_factor']:g} real time")

    def _apply_limits(self) -> None:
        p, limits = self.params.values, self.sim.robot.limits
        limits.max_linear_mps, limits.max_angular_radps = p["max_linear_mps"], p["max_angular_radps"]
        limits.max_linear_accel_mps2, limits.command_timeout_s = p["max_linear_accel_mps2"], p["command_timeout_s"]
        self.timer.timer_period_ns = int(p["time_step_s"] / p["real_time_factor"] * 1e9)
        self.timer.reset()

    def _on_cmd_vel(self, message: Twist) -> None:
        limits = self.sim.robot.limits
        try:
            linear, angular = check_twist(message.linear.x, message.angular.z, limits.max_linear_mps,
                                          limits.max_angular_radps)
        except CommandError as error:
            health_of(self).refuse(error.kind, f"{self.robot_id}: {error}")
            linear = angular = 0.0  # unreadable: stop rather than let the previous command run on
        self.sim.robot.command(linear, angular)

    def _step(self) -> None:
        step_ns = round(self.params.values["time_step_s"] * 1e9)
        self.sim.step(step_ns * 1e-9)
        self.battery.drain(step_ns * 1e-9, self.sim.robot.velocity[0] / max(self.sim.robot.limits.max_linear_mps, 1e-9))
        self.step_count += 1
        # Sim time as an integer count of nanoseconds: a float would drift and could round to a second's end.
        self.sim_time_ns += step_ns
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = split_ns(self.sim_time_ns)
        self.clock_pub.publish(clock)
        if self.sim_time_ns >= self.next_publish_ns:
            self.next_publish_ns += round(1e9 / self.params.values["publish_rate_hz"])
            self.truth_pub.publish(ground_truth_message(self.sim.ground_truth(self.robot_id, self.step_count),
                                                        clock.clock))
            robot = self.sim.robot
            self.state_pub.publish(robot_state_message(self.robot_id, clock.clock, self.battery, robot.velocity[0],
                                                       robot.velocity[1], not robot.timed_out, "", self.behavior))


main = main_for(ArenaSimNode)
