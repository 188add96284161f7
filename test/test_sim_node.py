"""The MuJoCo arena node, run as its own process and observed from this one over DDS: the camera publishes
at its rate in sim time with the true intrinsics; the robot moves as commanded and stops on a command
timeout; its IR ranges fall as it faces a wall; its battery drains; the chick classes behave differently."""
from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from poulbot.tooling.stamps import stamp_to_s
from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph


def write_scenario(path, **chicks):
    path.write_text(yaml.safe_dump({"scenario": {
        "name": "node_test", "seed": 3,
        "robots": [{"id": "poulbot1", "x_m": 1.2, "y_m": 1.5, "heading_rad": 0.0}],
        "chicks": {"count": 0, **chicks}}}))
    return path


class SimObserver:
    """Subscriptions to everything the sim publishes, kept in lists, and a cmd_vel publisher."""

    def __init__(self, ros):
        from geometry_msgs.msg import Twist
        from poulbot_msgs.msg import GroundTruthAgentArray, Proximity, RobotState
        from sensor_msgs.msg import BatteryState, CameraInfo, Image

        from poulbot.tooling.qos import command_qos, sensor_qos, state_qos

        self.ros = ros
        self.images, self.infos, self.truth, self.proximity, self.battery, self.states = [], [], [], [], [], []
        node = ros.node
        node.create_subscription(Image, "camera/image_raw", self.images.append, sensor_qos())
        node.create_subscription(CameraInfo, "camera/camera_info", self.infos.append, sensor_qos())
        node.create_subscription(GroundTruthAgentArray, "sim/ground_truth", self.truth.append, state_qos(100))
        node.create_subscription(Proximity, "poulbot1/proximity", self.proximity.append, state_qos(100))
        node.create_subscription(BatteryState, "poulbot1/battery", self.battery.append, state_qos(100))
        node.create_subscription(RobotState, "poulbot1/state", self.states.append, state_qos(100))
        self.cmd = node.create_publisher(Twist, "poulbot1/cmd_vel", command_qos())
        self._twist = Twist

    @staticmethod
    def sim_time(message) -> float:
        return stamp_to_s(message.header.stamp)

    def robot(self, truth_message):
        return next(a for a in truth_message.agents if a.name == "poulbot1")

    def now(self) -> float:
        return self.sim_time(self.truth[-1]) if self.truth else 0.0

    def drive(self, linear: float, angular: float, sim_seconds: float, timeout_s: float = 60.0) -> list:
        """Send the command repeatedly until `sim_seconds` of sim time passed; the ground truth meanwhile."""
        twist = self._twist()
        twist.linear.x, twist.angular.z = linear, angular
        self.ros.spin_until(lambda: self.truth, timeout_s, "ground truth")
        start, first = self.now(), len(self.truth)

        def sent_and_done():
            self.cmd.publish(twist)
            return self.now() >= start + sim_seconds

        self.ros.spin_until(sent_and_done, timeout_s, f"{sim_seconds} s of sim time driving ({linear}, {angular})")
        return self.truth[first:]


def test_camera_robot_motion_ir_and_battery(tmp_path):
    scenario = write_scenario(tmp_path / "scenario.yaml")
    command = ["poulbot", "run", "poulbot_sim", "mujoco_sim", "--ros-args", "-p", f"scenario:={scenario}",
               "-p", "real_time_factor:=2.0"]
    with process(command, tmp_path / "sim.log"), ros_node("sim_observer") as ros:
        sim = SimObserver(ros)
        ros.spin_until(lambda: len(sim.images) >= 6 and len(sim.infos) >= 6, 60.0,
                       f"six camera frames (log {tmp_path / 'sim.log'})")

        # Camera: size, encoding, rate in sim time, true intrinsics.
        image, info = sim.images[-1], sim.infos[-1]
        assert (image.width, image.height, image.encoding, image.step) == (1032, 778, "bgr8", 1032 * 3)
        assert len(image.data) == 1032 * 778 * 3
        periods = np.diff([sim.sim_time(m) for m in sim.images[-6:]])
        np.testing.assert_allclose(periods, 0.1, atol=1e-6)
        focal = 389.0 / math.tan(math.radians(64.0) / 2)
        np.testing.assert_allclose(info.k, [focal, 0, 515.5, 0, focal, 388.5, 0, 0, 1], rtol=1e-9)
        assert (info.width, info.height, info.distortion_model) == (1032, 778, "plumb_bob")
        assert info.header.stamp == image.header.stamp and image.header.frame_id == "camera_optical_frame"
        # The black floor dominates the image, and the robot's red front marker is where the true pose and
        # the published intrinsics put it (projected here with a plain pinhole model).
        pixels = np.frombuffer(bytes(image.data), np.uint8).reshape(778, 1032, 3).astype(int)
        assert np.median(pixels) < 40
        truth = ros.spin_until(lambda: next((m for m in sim.truth if m.header.stamp == image.header.stamp), None),
                               10.0, "the ground truth of the frame")
        robot = sim.robot(truth)
        front = np.array([robot.x_m + 0.045 * math.cos(robot.heading_rad),
                          robot.y_m + 0.045 * math.sin(robot.heading_rad), 0.165])
        rotation, camera = np.diag([1.0, -1.0, -1.0]), np.array([1.5, 1.5, 2.6])
        point = np.array(info.k).reshape(3, 3) @ (rotation @ (front - camera))
        expected = point[:2] / point[2]
        blue, green, red = pixels[..., 0], pixels[..., 1], pixels[..., 2]
        rows, cols = np.nonzero((red > 150) & (green < 80) & (blue < 80))
        assert len(rows) > 20
        assert math.hypot(cols.mean() - expected[0], rows.mean() - expected[1]) < 1.5

        # Straight at 8 cm/s: measured over the steady part, within 5 %.
        truth = sim.drive(0.08, 0.0, 3.0)
        steady = [m for m in truth if sim.sim_time(m) >= sim.sim_time(truth[0]) + 1.0]
        (x0, y0, t0), (x1, y1, t1) = [(sim.robot(m).x_m, sim.robot(m).y_m, sim.sim_time(m)) for m in (steady[0], steady[-1])]
        speed = math.hypot(x1 - x0, y1 - y0) / (t1 - t0)
        assert speed == pytest.approx(0.08, rel=0.05), f"measured {speed:.4f} m/s"

        # Turning on the spot at 0.5 rad/s.
        truth = sim.drive(0.0, 0.5, 3.0)
        steady = [m for m in truth if sim.sim_time(m) >= sim.sim_time(truth[0]) + 1.0]
        headings = np.unwrap([sim.robot(m).heading_rad for m in steady])
        rate = (headings[-1] - headings[0]) / (sim.sim_time(steady[-1]) - sim.sim_time(steady[0]))
        assert rate == pytest.approx(0.5, rel=0.05), f"measured {rate:.4f} rad/s"

        # Commands stop: the robot stops by itself after the 0.5 s command timeout (plus braking). The stop is
        # timed from the simulator's own report (motors disabled), not from the test's view of the last command:
        # under load the last command reaches the simulator later than the test's latest ground truth shows.
        truth = sim.drive(0.2, 0.0, 2.0)
        states_before = len(sim.states)
        disabled = ros.spin_until(lambda: next((m for m in sim.states[states_before:] if not m.motors_enabled), None),
                                  30.0, "the simulator disabling the motors after the command timeout")
        stopped_at = stamp_to_s(disabled.header.stamp)
        ros.spin_until(lambda: sim.now() > stopped_at + 1.5, 30.0, "1.5 s of sim time after the stop")
        after = [m for m in sim.truth if sim.sim_time(m) > stopped_at + 0.5]  # braking done
        moving = [math.hypot(sim.robot(m).vx_mps, sim.robot(m).vy_mps) for m in after]
        assert max(moving) < 0.005, f"still moving {max(moving):.3f} m/s after the command timeout"
        assert sim.states[-1].motors_enabled is False

        # Facing the east wall (heading ~0 after turning back), drive at it: the front IR ranges fall.
        heading = sim.robot(sim.truth[-1]).heading_rad
        sim.drive(0.0, -1.0 if math.sin(heading) > 0 else 1.0, 0.1)
        turn_left = math.atan2(math.sin(-heading), math.cos(-heading))
        sim.drive(0.0, math.copysign(0.5, turn_left), abs(turn_left) / 0.5)
        readings_from = len(sim.proximity)
        sim.drive(0.25, 0.0, 12.0)
        front = np.array([p.ranges_m[0] for p in sim.proximity[readings_from:]])
        seen = front[np.isfinite(front)]
        assert len(seen) >= 3, f"the wall never came into IR range: {front}"
        assert seen[-1] < 0.05 and np.all(np.diff(seen) <= 1e-3), f"front range did not fall: {seen}"
        assert sim.proximity[-1].ranges_m[12] == math.inf  # nothing behind

        # The battery drained, and the state says so.
        levels = [b.percentage for b in sim.battery]
        assert levels[-1] < levels[0] <= 1.0
        assert sim.states[-1].battery_percentage == pytest.approx(levels[-1], abs=1e-3)
        assert sim.battery[-1].voltage > 3.3


def test_imprinted_chicks_stay_far_closer_to_a_moving_robot_than_avoiders(tmp_path):
    from poulbot.behavior.random_walk import RandomWalk

    scenario = write_scenario(tmp_path / "scenario.yaml", classes=["imprinted"] * 5 + ["avoiding"] * 5,
                              release={"x_m": 1.5, "y_m": 1.5, "radius_m": 0.3})
    command = ["poulbot", "run", "poulbot_sim", "mujoco_sim", "--ros-args", "-p", f"scenario:={scenario}",
               "-p", "real_time_factor:=4.0", "-p", "publish_images:=false", "-p", "command_timeout_s:=2.0"]
    with process(command, tmp_path / "sim.log"), ros_node("class_observer") as ros:
        sim = SimObserver(ros)
        walk = RandomWalk(seed=5, speed_mps=0.12)
        ros.spin_until(lambda: sim.truth, 60.0, "ground truth")
        last = [sim.now()]

        def steer():
            robot = sim.robot(sim.truth[-1])
            twist = sim._twist()
            twist.linear.x, twist.angular.z = walk.update(np.array([robot.x_m, robot.y_m, robot.heading_rad]),
                                                          sim.now() - last[0])
            last[0] = sim.now()
            sim.cmd.publish(twist)
            return sim.now() > 60.0

        ros.spin_until(steer, 120.0, "60 s of sim time")
    distances = {1: [], 3: []}
    for message in sim.truth:
        if sim.sim_time(message) < 20.0:
            continue
        robot = sim.robot(message)
        for agent in message.agents:
            if agent.behavioral_class in distances:
                distances[agent.behavioral_class].append(math.hypot(agent.x_m - robot.x_m, agent.y_m - robot.y_m))
    imprinted, avoiding = np.mean(distances[1]), np.mean(distances[3])
    travelled = sum(math.hypot(sim.robot(b).x_m - sim.robot(a).x_m, sim.robot(b).y_m - sim.robot(a).y_m)
                    for a, b in zip(sim.truth, sim.truth[1:]))
    assert travelled > 3.0, f"the robot hardly moved ({travelled:.2f} m)"
    assert imprinted < 0.5 and avoiding > 2.5 * imprinted, \
        f"mean distance to the robot: imprinted {imprinted:.2f} m, avoiding {avoiding:.2f} m"
