"""The detector node in its own process: fed by the simulator, its robot poses match the ground truth; fed
bad frames, it logs and counts each one and keeps running."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph


@pytest.fixture
def calibration(tmp_path):
    """The simulated camera's true calibration (what `poulbot calibrate` estimates)."""
    from poulbot.sim.camera_model import CameraConfig
    from poulbot.vision.camera_info_yaml import write_calibration

    return write_calibration(tmp_path / "calibration.yaml", CameraConfig().geometry())


def test_robot_poses_from_simulated_frames_match_the_ground_truth(tmp_path, calibration):
    from poulbot_msgs.msg import Foreground, GroundTruthAgentArray, RobotDetection, RobotDetectionArray

    from poulbot.tooling.qos import sensor_qos, state_qos

    sim = ["poulbot run poulbot_sim mujoco_sim --ros-args -p scenario:=group_test -p real_time_factor:=1.0".split(),
           ["poulbot", "run", "poulbot_vision", "detector", "--ros-args", "-p", f"calibration_file:={calibration}"]]
    detections, truths, foregrounds = {}, {}, []
    stamp = lambda m: m.header.stamp.sec * 10**9 + m.header.stamp.nanosec  # noqa: E731
    with process(sim[0], tmp_path / "sim.log"), process(sim[1], tmp_path / "detector.log"), \
            ros_node("detector_observer") as ros:
        ros.node.create_subscription(RobotDetectionArray, "vision/robots",
                                     lambda m: detections.setdefault(stamp(m), m), sensor_qos(depth=50))
        ros.node.create_subscription(GroundTruthAgentArray, "sim/ground_truth",
                                     lambda m: truths.setdefault(stamp(m), m), state_qos(depth=100))
        ros.node.create_subscription(Foreground, "vision/foreground", foregrounds.append, sensor_qos(depth=50))
        ros.spin_until(lambda: len(set(detections) & set(truths)) >= 20, 60.0,
                       f"20 detected frames (logs in {tmp_path}; {len(detections)} detections, "
                       f"{len(truths)} truths)")
    errors = []
    for key in sorted(set(detections) & set(truths)):
        robot = next(r for r in detections[key].robots if r.robot_id == "poulbot1")
        truth = next(a for a in truths[key].agents if a.name == "poulbot1")
        assert robot.status == RobotDetection.STATUS_OK
        errors.append(math.hypot(robot.pose.pose.position.x - truth.x_m, robot.pose.pose.position.y - truth.y_m))
    assert np.mean(errors) < 0.002, f"mean error {np.mean(errors) * 1000:.2f} mm"
    last = foregrounds[-1]
    assert last.header.frame_id == "arena" and len(last.x_m) == len(last.weight) > 50
    assert 1 <= len(last.blobs) <= 8  # 8 chicks, some touching


def test_bad_frames_are_logged_counted_and_survived(tmp_path, calibration):
    from diagnostic_msgs.msg import DiagnosticArray
    from poulbot_msgs.msg import RobotDetectionArray
    from sensor_msgs.msg import CameraInfo, Image

    from poulbot.sim.camera_model import CameraConfig
    from poulbot.sim.scenario import Scenario
    from poulbot.sim.mujoco_arena import MujocoArena
    from poulbot.tooling.qos import sensor_qos, state_qos

    good = MujocoArena(Scenario(chick_count=2)).render()
    log = tmp_path / "detector.log"
    command = ["poulbot", "run", "poulbot_vision", "detector", "--ros-args", "-p", f"calibration_file:={calibration}"]
    with process(command, log), ros_node("bad_frame_sender") as ros:
        images = ros.node.create_publisher(Image, "camera/image_raw", sensor_qos())
        infos = ros.node.create_publisher(CameraInfo, "camera/camera_info", sensor_qos())
        detections, diagnostics = [], []
        ros.node.create_subscription(RobotDetectionArray, "vision/robots", detections.append, sensor_qos())
        ros.node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, state_qos())
        ros.spin_until(lambda: images.get_subscription_count() and infos.get_subscription_count(), 30.0,
                       "the detector's subscriptions")

        def frame(width=1032, height=778, encoding="bgr8", data=None):
            message = Image(width=width, height=height, encoding=encoding, step=width * 3)
            message.data = good.tobytes() if data is None else data
            return message

        bad = [frame(encoding="yuv999"), frame(width=640, height=480, data=bytes(640 * 480 * 3)),
               frame(data=b""), frame(data=bytes(1000))]
        nan_info = CameraInfo(width=1032, height=778, k=[math.nan] * 9)
        reasons = ("bad image", "wrong size", "empty image", "bad camera_info")

        def counted():
            # Best-effort delivery: send the whole set again until the node has seen (and counted) each.
            infos.publish(nan_info)
            for message in bad:
                images.publish(message)
            images.publish(frame())
            ros.executor.spin_once(timeout_sec=0.2)
            if not diagnostics or not detections:
                return False
            values = {kv.key: kv.value for kv in diagnostics[-1].status[0].values}
            return values if all(f"dropped: {r}" in values for r in reasons) else False

        values = ros.spin_until(counted, 30.0, "each bad frame counted in /diagnostics, and a detection")
        assert detections[-1].robots[0].status == 0

        # Live tuning: the debug image turns on, and a new downsampling rebuilds the floor maps.
        from poulbot_msgs.msg import Foreground
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        debug, foregrounds = [], []
        ros.node.create_subscription(Image, "vision/debug_image", debug.append, sensor_qos())
        ros.node.create_subscription(Foreground, "vision/foreground", foregrounds.append, sensor_qos())
        setter = ros.node.create_client(SetParameters, "/detector/set_parameters")
        ros.spin_until(setter.service_is_ready, 30.0, "the detector's parameter service")
        answer = setter.call_async(SetParameters.Request(parameters=[
            Parameter("publish_debug_image", value=True).to_parameter_msg(),
            Parameter("downsample", value=1).to_parameter_msg()]))
        ros.spin_until(answer.done, 30.0, "the parameters' answer")
        assert all(r.successful for r in answer.result().results), answer.result().results

        def tuned():
            images.publish(frame())
            ros.executor.spin_once(timeout_sec=0.2)
            return debug and foregrounds

        ros.spin_until(tuned, 30.0, "a debug image and a foreground after tuning")
        assert (debug[-1].width, debug[-1].height, debug[-1].encoding) == (1032, 778, "bgr8")
        assert foregrounds[-1].foreground_pixel_count > 0
    text = log.read_text()
    for reason in reasons:
        assert re.search(rf"dropped a frame \({reason}\)", text), f"no log line for {reason}:\n{text}"
        assert int(values[f"dropped: {reason}"]) >= 1
    # The first frame of each kind is logged with what is wrong with it (best effort: for "bad image", either
    # the unknown encoding or the data too short for the size may arrive first).
    assert re.search(r"\(bad image\): (image encoding 'yuv999' is not one of|image 1032x778 bgr8: step .* 1000)",
                     text), text
    assert "640x480, calibrated for 1032x778" in text
    assert int(values["processed"]) >= 1


def test_a_missing_calibration_stops_the_node_with_what_to_do(tmp_path):
    import subprocess

    result = subprocess.run(["poulbot", "run", "poulbot_vision", "detector"], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2
    assert "'calibration_file' is required" in result.stderr and "poulbot calibrate" in result.stderr
