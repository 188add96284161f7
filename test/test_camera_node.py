"""The camera node, run as its own process and observed from this one over DDS: a source that disappears and
comes back is reported (log, LINK_LOST, LINK_RESTORED) and resumes; a recording made by the node replays with
the same frames, stamps and timing; a calibration file becomes camera_info."""
from __future__ import annotations

import subprocess
import time

import cv2
import numpy as np
import pytest
import yaml

from poulbot.tooling.stamps import stamp_to_ns
from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph

WIDTH, HEIGHT = 64, 48


def noise_frame(index: int) -> np.ndarray:
    return np.random.default_rng(index).integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8)


def write_frames(folder, count: int):
    folder.mkdir(parents=True)
    for index in range(count):
        assert cv2.imwrite(str(folder / f"frame_{index:03d}.png"), noise_frame(index))
    return folder


def camera(*parameters: str) -> list[str]:
    command = ["poulbot", "run", "poulbot_vision", "camera", "--ros-args"]
    for parameter in parameters:
        command += ["-p", parameter]
    return command


class CameraObserver:
    """Images (with their arrival time), camera_info and experiment events, kept in lists."""

    def __init__(self, ros):
        from poulbot_msgs.msg import ExperimentEvent
        from sensor_msgs.msg import CameraInfo, Image

        from poulbot.tooling.qos import event_qos, sensor_qos

        self.ros = ros
        self.images, self.arrivals, self.infos, self.events = [], [], [], []
        ros.node.create_subscription(Image, "camera/image_raw", self._on_image, sensor_qos(depth=50))
        ros.node.create_subscription(CameraInfo, "camera/camera_info", self.infos.append, sensor_qos(depth=50))
        ros.node.create_subscription(ExperimentEvent, "experiment/events", self.events.append, event_qos())

    def _on_image(self, message) -> None:
        self.arrivals.append(time.monotonic())
        self.images.append(message)

    @staticmethod
    def stamp_ns(message) -> int:
        return stamp_to_ns(message.header.stamp)

    @staticmethod
    def pixels(message) -> np.ndarray:
        assert (message.encoding, message.step) == ("bgr8", message.width * 3)
        return np.frombuffer(bytes(message.data), np.uint8).reshape(message.height, message.width, 3)

    def event(self, kind):
        return next((e for e in self.events if e.type == kind), None)


def test_a_source_that_disappears_and_comes_back_is_reported_and_resumes(tmp_path):
    from poulbot_msgs.msg import ExperimentEvent

    from poulbot.vision.video_recorder import read_recording

    folder = write_frames(tmp_path / "frames", 5)
    away = tmp_path / "frames_away"
    log = tmp_path / "camera.log"
    command = camera(f"source:={folder}", "rate_mode:=fixed", "rate_hz:=20.0", "loop:=true",
                     "reconnect_initial_s:=0.1", "reconnect_max_s:=0.4", f"record_path:={tmp_path / 'rec.avi'}")
    with process(command, log) as node, ros_node("camera_observer") as ros:
        cam = CameraObserver(ros)
        ros.spin_until(lambda: len(cam.images) >= 5, 30.0, f"five images (log {log})")
        info = cam.infos[-1]  # no calibration file: the image size, K all zero
        assert (info.width, info.height) == (WIDTH, HEIGHT) and not any(info.k) and not any(info.p)

        folder.rename(away)
        lost = ros.spin_until(lambda: cam.event(ExperimentEvent.TYPE_LINK_LOST), 30.0, "a LINK_LOST event")
        assert lost.source == "/camera" and str(folder) in lost.description, lost.description
        assert {kv.key: kv.value for kv in lost.data}["source"] == str(folder)
        ros.spin_until(lambda: "camera lost" in log.read_text(), 30.0, "the loss in the log")
        ros.spin_until(lambda: "still lost after 2 tries" in log.read_text(), 30.0, "retries in the log")
        frames_while_lost = len(cam.images)

        away.rename(folder)
        restored = ros.spin_until(lambda: cam.event(ExperimentEvent.TYPE_LINK_RESTORED), 30.0,
                                  "a LINK_RESTORED event")
        assert "restored" in restored.description
        assert float({kv.key: kv.value for kv in restored.data}["downtime_s"]) > 0.2
        ros.spin_until(lambda: len(cam.images) >= frames_while_lost + 5, 30.0, "images after the recovery")
        ros.spin_until(lambda: "camera restored after" in log.read_text(), 30.0, "the recovery in the log")
        assert [e.type for e in cam.events] == [ExperimentEvent.TYPE_LINK_LOST, ExperimentEvent.TYPE_LINK_RESTORED]
        assert log.read_text().count("no calibration_file") == 1  # warned once
        assert node.poll() is None
    # Every published frame is in the recording: the folder continued after the last image delivered (no
    # repeat, no skip) and the stamps show the outage as one gap.
    recorded = list(read_recording(tmp_path / "rec.avi"))
    indices = [next(i for i in range(5) if np.array_equal(image, noise_frame(i))) for image, _ in recorded]
    assert all((b - a) % 5 == 1 for a, b in zip(indices, indices[1:])), indices
    gaps = np.diff([stamp for _, stamp in recorded]) * 1e-9
    assert (gaps > 0.2).sum() == 1, gaps  # the outage; the rate itself is the camera bench's to measure


def test_a_recording_replays_with_its_frames_stamps_and_timing(tmp_path):
    from poulbot.vision.video_recorder import read_recording, read_sidecar

    count = 12
    folder = write_frames(tmp_path / "frames", count)
    recording = tmp_path / "camera.avi"
    # 1. Record: the folder at 25 Hz, recorded by the camera node itself and, independently, by video_recorder.
    with ros_node("record_observer") as ros:
        cam = CameraObserver(ros)
        with process(["poulbot", "run", "poulbot_vision", "video_recorder", "--ros-args", "-p",
                      f"record_path:={tmp_path / 'topic.avi'}"], tmp_path / "video_recorder.log"), \
                process(camera(f"source:={folder}", "rate_mode:=fixed", "rate_hz:=25.0",
                               f"record_path:={recording}", "wait_for_subscribers:=2", "shutdown_at_end:=true"),
                        tmp_path / "record.log") as node:
            ros.spin_until(lambda: node.poll() is not None, 30.0, f"the end of the folder (log {tmp_path})")
            assert node.returncode == 0
            ros.spin_until(lambda: len(read_sidecar(tmp_path / "topic.timestamps.csv")) == count
                           if (tmp_path / "topic.timestamps.csv").exists() else False, 30.0,
                           "video_recorder's frames")
        original = {cam.stamp_ns(m): cam.pixels(m).copy() for m in cam.images}
    sidecar = read_sidecar(tmp_path / "camera.timestamps.csv")
    assert len(sidecar) == count and sorted(original) == sidecar.stamp_ns.tolist()
    assert np.median(np.diff(sidecar.stamp_ns)) * 1e-9 == pytest.approx(0.04, abs=0.005)
    recorded = list(read_recording(recording))
    for index, (image, stamp) in enumerate(recorded):  # lossless: bit for bit
        np.testing.assert_array_equal(image, noise_frame(index))
        np.testing.assert_array_equal(image, original[stamp])
    assert [s for _, s in read_recording(tmp_path / "topic.avi")] == sidecar.stamp_ns.tolist()

    # 2. Replay in "recorded" mode: the same frames, the same stamps, the same intervals.
    with ros_node("replay_observer") as ros:
        cam = CameraObserver(ros)
        with process(camera(f"source:={recording}", "rate_mode:=recorded", "wait_for_subscribers:=1",
                            "shutdown_at_end:=true"), tmp_path / "replay.log") as node:
            ros.spin_until(lambda: node.poll() is not None, 30.0, f"the end of the replay (log {tmp_path})")
            assert node.returncode == 0
            ros.spin_until(lambda: len(cam.images) == count, 5.0, "every replayed frame")
    stamps = np.array([cam.stamp_ns(m) for m in cam.images])
    assert stamps.tolist() == sidecar.stamp_ns.tolist()  # exactly, to the nanosecond
    for message in cam.images:
        np.testing.assert_array_equal(cam.pixels(message), original[cam.stamp_ns(message)])
    assert_timing_follows_stamps(cam.arrivals, stamps)


def assert_timing_follows_stamps(arrivals, stamps_ns) -> None:
    """The replay waits for each frame's time: relative to the first frame, none arrived much before its stamp
    says. The allowance (25 ms) is for the first frame's own delivery delay, which shifts every later frame
    "early" by as much (CI measured 1.3 ms on a loaded machine); a replay that did not wait, or ran even 10 %
    fast, would deliver the last frame hundreds of ms (or over 40 ms) early. Lateness is not judged: a loaded
    machine delivers late, and the replay's timing error is the record bench's figure, not a test's."""
    arrival_s = np.asarray(arrivals) - arrivals[0]
    stamp_s = (np.asarray(stamps_ns) - stamps_ns[0]) * 1e-9
    assert stamp_s[-1] > 0.4, "the recording must span long enough for a pacing error to show"
    early_ms = (stamp_s - arrival_s) * 1e3
    assert early_ms.max() < 25.0, np.round(early_ms, 2)


def test_a_replay_follows_irregular_recorded_timing(tmp_path):
    """A recording whose frames came at uneven intervals (a camera that dropped frames, a busy recorder)
    replays with those intervals, not at a fixed rate."""
    from poulbot.vision.video_recorder import VideoRecorder

    intervals_ms = [30, 85, 40, 150, 20, 60, 110, 35, 45]
    stamps = (1_800_000_000_000_000_000 + np.cumsum([0] + intervals_ms) * 1_000_000).tolist()
    with VideoRecorder(tmp_path / "uneven.mkv", "FFV1") as recorder:
        for index, stamp in enumerate(stamps):
            recorder.write(noise_frame(index), stamp)
    with ros_node("uneven_observer") as ros:
        cam = CameraObserver(ros)
        with process(camera(f"source:={tmp_path / 'uneven.mkv'}", "wait_for_subscribers:=1",
                            "shutdown_at_end:=true"), tmp_path / "replay.log") as node:
            ros.spin_until(lambda: node.poll() is not None, 30.0, f"the end of the replay (log {tmp_path})")
            assert node.returncode == 0
            ros.spin_until(lambda: len(cam.images) == len(stamps), 5.0, "every replayed frame")
    assert [cam.stamp_ns(m) for m in cam.images] == stamps
    for index, message in enumerate(cam.images):
        np.testing.assert_array_equal(cam.pixels(message), noise_frame(index))
    assert_timing_follows_stamps(cam.arrivals, stamps)


def test_calibration_file_becomes_camera_info(tmp_path):
    folder = write_frames(tmp_path / "frames", 2)
    k = [70.5, 0.0, 31.7, 0.0, 71.25, 23.6, 0.0, 0.0, 1.0]
    d = [-0.21, 0.05, 0.001, -0.002, 0.0]
    r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    p = [69.0, 0.0, 31.5, 0.0, 0.0, 70.0, 23.5, 0.0, 0.0, 0.0, 1.0, 0.0]
    calibration = tmp_path / "overhead.yaml"
    calibration.write_text(yaml.safe_dump({
        "image_width": WIDTH, "image_height": HEIGHT, "camera_name": "overhead",
        "camera_matrix": {"rows": 3, "cols": 3, "data": k}, "distortion_model": "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 5, "data": d},
        "rectification_matrix": {"rows": 3, "cols": 3, "data": r},
        "projection_matrix": {"rows": 3, "cols": 4, "data": p}}))
    command = camera(f"source:={folder}", "rate_mode:=fixed", "rate_hz:=10.0", "loop:=true",
                     f"calibration_file:={calibration}", "frame_id:=overhead_optical")
    with process(command, tmp_path / "camera.log"), ros_node("info_observer") as ros:
        cam = CameraObserver(ros)
        ros.spin_until(lambda: cam.infos and cam.images, 30.0, "camera_info and an image")
        info = cam.infos[-1]
        assert (info.width, info.height, info.distortion_model) == (WIDTH, HEIGHT, "plumb_bob")
        np.testing.assert_allclose(info.k, k)
        np.testing.assert_allclose(info.d, d)
        np.testing.assert_allclose(info.r, r)
        np.testing.assert_allclose(info.p, p)
        assert info.header.frame_id == "overhead_optical" == cam.images[-1].header.frame_id
        image = ros.spin_until(lambda: next((m for m in cam.images if m.header.stamp == info.header.stamp), None),
                               5.0, "the image of that camera_info")
        assert (image.width, image.height) == (WIDTH, HEIGHT)
    assert "no calibration_file" not in (tmp_path / "camera.log").read_text()

    # A calibration file that is not one stops the node at start-up with the reason (exit code 2).
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"image_width": WIDTH, "image_height": HEIGHT,
                                   "camera_matrix": {"rows": 3, "cols": 3, "data": [1.0, 2.0]}}))
    result = subprocess.run(camera(f"source:={folder}", f"calibration_file:={bad}"), capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "camera_matrix" in result.stderr and "needs 9 values" in result.stderr, result.stderr


def test_a_video_with_a_corrupt_middle_plays_on_and_its_bad_frames_are_counted(tmp_path):
    """Issue 21: OpenCV alone stops at the damage (41 of 100 frames here, the rest lost without a word); the node
    skips the frames that do not decode, plays the rest, says how many it skipped and counts them in
    /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray

    from poulbot.tooling.qos import state_qos
    from poulbot.vision.video_recorder import VideoRecorder

    video = tmp_path / "run.avi"
    with VideoRecorder(video, "MJPG", 25.0) as recorder:
        for index in range(100):
            recorder.write(noise_frame(index) // 4 + index, index)  # compressible: MJPG frames of a few KiB
    recorder.sidecar.unlink()
    data = bytearray(video.read_bytes())
    half = len(data) // 40
    data[len(data) // 2 - half:len(data) // 2 + half] = np.random.default_rng(3).integers(0, 256, 2 * half,
                                                                                         np.uint8).tobytes()
    video.write_bytes(bytes(data))
    log = tmp_path / "camera.log"
    with ros_node("bad_frames_observer") as ros:
        cam = CameraObserver(ros)
        diagnostics = []
        ros.node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, state_qos())
        with process(camera(f"source:={video}", "rate_mode:=fixed", "rate_hz:=100.0", "wait_for_subscribers:=1",
                            "shutdown_at_end:=true"), log) as node:
            ros.spin_until(lambda: node.poll() is not None, 60.0, f"the end of the video (log {log})")
            assert node.returncode == 0, log.read_text()
        ros.spin_until(lambda: len(cam.images) >= 90, 5.0, "the frames after the damage too")
        counted = [int(kv.value) for array in diagnostics for status in array.status for kv in status.values
                   if kv.key == "bad video frame"]
    text = log.read_text()
    assert "Traceback" not in text
    skipped = 100 - len(cam.images)
    assert 0 < skipped <= 10
    assert f"end of video file {video}: {len(cam.images)} frames published; {skipped} bad frame" in text, text
    assert "refused (bad video frame)" in text
    assert counted and max(counted) == skipped, counted


def test_an_unreadable_file_with_shutdown_at_end_ends_the_node_with_exit_2(tmp_path):
    """Issue 21: it was retried for ever. A live camera that is lost is still retried (the test above)."""
    broken = tmp_path / "broken.avi"
    broken.write_bytes(b"not a video" * 1000)
    result = subprocess.run(camera(f"source:={broken}", "shutdown_at_end:=true", "reconnect_initial_s:=0.05",
                                   "reconnect_max_s:=0.1"), capture_output=True, text=True, timeout=60)
    output = result.stdout + result.stderr
    assert result.returncode == 2, output
    assert f"cannot open video file {broken} (not a video OpenCV can read?): shutting down" in output, output
    assert "Traceback" not in output and "still lost" not in output
