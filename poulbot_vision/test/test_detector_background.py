"""The detector node in background mode: its parameters come from the shared foreground settings table (the
params file sets each to its default), and, in its own process over DDS, it collects its first frames before
it publishes the foreground of dark animals on a textured floor, refuses bad live values with the reason, and
refuses to start on a background file that is not there."""
from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

CONFIG_FILE = Path(__file__).resolve().parents[1] / "config" / "detector.yaml"
WIDTH, HEIGHT = 160, 120
ANIMALS = [(10, 20), (60, 60), (110, 90)]


def test_the_params_file_sets_every_parameter_to_its_default_and_the_foreground_table_is_shared():
    from poulbot.vision.foreground import FOREGROUND_PARAMETERS
    from poulbot_vision.detector_node import PARAMETERS

    values = yaml.safe_load(CONFIG_FILE.read_text())["/**"]["ros__parameters"]
    assert set(values) == {spec.name for spec in PARAMETERS}
    for spec in PARAMETERS:
        assert values[spec.name] == spec.default, (spec.name, values[spec.name], spec.default)
    agreed = {"foreground_mode", "contrast", "background_source", "background_file", "background_frames",
              "background_time_s", "threshold", "roi_px", "min_blob_fraction", "min_blob_pixels"}
    assert agreed <= {spec.name for spec in FOREGROUND_PARAMETERS} <= {spec.name for spec in PARAMETERS}


@pytest.fixture
def pixel_calibration(tmp_path):
    """A camera looking straight down, one pixel one unit on the floor, as a calibration file."""
    from poulbot.vision.camera_geometry import CameraGeometry
    from poulbot.vision.camera_info_yaml import write_calibration

    k = np.array([[2.0, 0.0, WIDTH / 2 - 0.5], [0.0, 2.0, HEIGHT / 2 - 0.5], [0, 0, 1]])
    geometry = CameraGeometry.looking_down(k, np.zeros(5), (WIDTH / 2, HEIGHT / 2, 2.0), WIDTH, HEIGHT)
    return write_calibration(tmp_path / "pixel_camera.yaml", geometry, camera_name="pixel_camera")


def frame(k: int) -> np.ndarray:
    """BGR frame k: a textured floor, three dark 10 x 10 animals moving right, a little noise."""
    rng = np.random.default_rng(k)
    floor = np.random.default_rng(0).integers(90, 190, (HEIGHT // 8, WIDTH // 8)).repeat(8, 0).repeat(8, 1)
    grey = floor.astype(float)
    for x, y in ANIMALS:
        x = (x + 9 * k) % (WIDTH - 10)
        grey[y:y + 10, x:x + 10] = 15
    grey = np.clip(grey + rng.normal(0, 2, grey.shape), 0, 255).astype(np.uint8)
    return np.repeat(grey[:, :, None], 3, axis=2)


BACKGROUND_ARGUMENTS = ["-p", "foreground_mode:=background", "-p", "background_frames:=6", "-p",
                        "arena_size_m:=200.0", "-p", "chick_height_m:=0.0", "-p", "downsample:=1", "-p",
                        "bin_size_m:=1.0", "-p", "robot_mask_radius_m:=0.0"]


@pytest.mark.graph
def test_a_background_detector_collects_its_frames_then_publishes_the_animals(tmp_path, pixel_calibration):
    from diagnostic_msgs.msg import DiagnosticArray
    from poulbot_msgs.msg import Foreground, RobotDetectionArray
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Image

    from poulbot.tooling.qos import sensor_qos, state_qos
    from test.helpers.ros_testing import process, ros_node

    log = tmp_path / "detector.log"
    command = ["poulbot", "run", "poulbot_vision", "detector", "--ros-args", "-p",
               f"calibration_file:={pixel_calibration}", *BACKGROUND_ARGUMENTS]
    with process(command, log), ros_node("background_frame_sender") as ros:
        images = ros.node.create_publisher(Image, "camera/image_raw", sensor_qos())
        foregrounds, robots, diagnostics = [], [], []
        ros.node.create_subscription(Foreground, "vision/foreground", foregrounds.append, sensor_qos(depth=50))
        ros.node.create_subscription(RobotDetectionArray, "vision/robots", robots.append, sensor_qos(depth=50))
        ros.node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, state_qos())
        ros.spin_until(lambda: images.get_subscription_count(), 30.0, "the detector's image subscription")
        sent = [0]

        def send_until(condition):
            def step():
                message = Image(width=WIDTH, height=HEIGHT, encoding="bgr8", step=WIDTH * 3)
                message.data = frame(sent[0]).tobytes()
                message.header.stamp.sec = sent[0]
                images.publish(message)
                sent[0] += 1
                ros.executor.spin_once(timeout_sec=0.1)
                return condition()
            return step

        ros.spin_until(send_until(lambda: len(foregrounds) >= 3), 60.0,
                       f"3 foreground messages after the background frames (log in {log})")
        # Robots from the first frame on; the foreground only once 6 frames are in.
        assert min(m.frame_number for m in robots) < 6 <= min(m.frame_number for m in foregrounds)
        assert all(len(m.blobs) == 3 for m in foregrounds[-2:]), [len(m.blobs) for m in foregrounds]

        def foreground_state():
            states = [{kv.key: kv.value for kv in status.values}.get("foreground", "") for message in diagnostics
                      for status in message.status if status.name == "/detector: frames"]
            return states[-1] if states else ""

        ros.spin_until(send_until(lambda: "contrast dark" in foreground_state()), 30.0,
                       "the chosen contrast in /diagnostics")

        setter = ros.node.create_client(SetParameters, "/detector/set_parameters")
        ros.spin_until(setter.service_is_ready, 30.0, "the detector's parameter service")

        def set_parameter(name, value):
            answer = setter.call_async(SetParameters.Request(
                parameters=[Parameter(name, value=value).to_parameter_msg()]))
            ros.spin_until(answer.done, 30.0, f"the answer to {name} := {value}")
            return answer.result().results[0]

        refused = set_parameter("contrast", "sideways")
        assert not refused.successful and "not one of dark, bright, either, auto" in refused.reason
        refused = set_parameter("roi_px", [0, 0, 500, 100])
        assert not refused.successful and f"inside the {WIDTH}x{HEIGHT} image" in refused.reason
        # A threshold given live is taken at once (no new background): the foreground goes on.
        assert set_parameter("threshold", 40).successful
        before = len(foregrounds)
        ros.spin_until(send_until(lambda: len(foregrounds) > before), 30.0, "a foreground after the new threshold")
        assert len(foregrounds[-1].blobs) == 3
    text = log.read_text()
    # Once: the live threshold did not start a new background.
    assert text.count("collecting the first 6 frames before publishing vision/foreground") == 1, text
    assert "background ready (median): contrast dark (auto), threshold" in text, text


@pytest.mark.graph
def test_a_missing_background_file_stops_the_node_with_what_to_do(tmp_path, pixel_calibration):
    missing = tmp_path / "empty_scene.png"
    result = subprocess.run(["poulbot", "run", "poulbot_vision", "detector", "--ros-args", "-p",
                             f"calibration_file:={pixel_calibration}", *BACKGROUND_ARGUMENTS, "-p",
                             "background_source:=file", "-p", f"background_file:={missing}"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert f"background_file '{missing}' does not exist" in result.stderr
