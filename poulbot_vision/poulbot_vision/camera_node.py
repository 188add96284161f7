"""camera: publishes frames from a live camera, a video file or a folder of images (poulbot.vision.camera_source)
on `camera/image_raw` (bgr8) and `camera/camera_info` (from `calibration_file`), with the sensor-data QoS.

Rate: `rate_mode` "recorded" (the recording's own timing: its sidecar's stamps, else the file's fps; a folder of
images at `rate_hz`; a live camera at its own pace), "fixed" (`rate_hz`) or "fast". Stamps: the recorded stamps
when a recording with a sidecar plays in "recorded" mode (a replay reproduces the original stamps), else the
node clock's now() (sim time under `use_sim_time`).

A lost source (camera unplugged, file or folder removed, read error) is logged and reported on
`experiment/events` (TYPE_LINK_LOST, then TYPE_LINK_RESTORED); the node retries with exponential back-off
(`reconnect_initial_s` doubling up to `reconnect_max_s`) and resumes where the source was. A file or folder
with `shutdown_at_end` is not retried: if it cannot be read, the node says why and exits with code 2.

Bad frames (a video frame or an image that does not decode) are skipped, and a video goes on past damage in
its middle; each is refused through the node's health (kind "bad video frame": logged once, counted in
/diagnostics), and the end-of-source line says how many and which. With `record_path`,
every published frame goes to a video file and its timestamps sidecar (poulbot.vision.video_recorder).

Frames are read and paced in a capture thread of their own, so that a blocking read or a reconnection never
holds up the executor (parameter services); the executor only watches that thread."""
from __future__ import annotations

import os
import threading
from pathlib import Path

from poulbot_msgs.msg import ExperimentEvent
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from poulbot.tooling.node_health import health_of
from poulbot.tooling.node_runner import EXIT_CONFIGURATION_ERROR, main_for
from poulbot.tooling.qos import event_qos, sensor_qos
from poulbot.tooling.ros_params import ParamSpec, ParameterError, ParameterNode, not_above
from poulbot.vision.camera_info_yaml import CalibrationFileError, read_calibration
from poulbot.vision.camera_source import RATE_MODES, Pacer, ReconnectingSource, SourceError, source_from_spec
from poulbot.vision.video_recorder import CODECS, RecorderError, VideoRecorder, free_path
from poulbot_vision.conversions import camera_info_message, event_message, image_message, stamp_from_ns

# A subscriber the publisher has matched may not have matched it yet (its first frames would be lost): on a
# loaded machine 0.25 s was not always enough (a recorder missed the first 4 of 12 frames).
DISCOVERY_SETTLE_S = 1.0
PARAMETERS = [
    ParamSpec("source", "0", "where frames come from: a device index ('0'), a device path, a URL, a GStreamer "
              "pipeline (a string with ' ! '), a video file, or a folder of images; a prefix device:, url:, gst:, "
              "video: or folder: decides for a path that does not exist yet", read_only=True),
    ParamSpec("rate_mode", "recorded", "recorded: the recording's own timing (sidecar stamps, else the file's "
              "fps; a folder at rate_hz; a live camera at its own pace); fixed: rate_hz; fast: as fast as it reads",
              choices=RATE_MODES, read_only=True),
    ParamSpec("rate_hz", 10.0, "frame rate in 'fixed' mode, and of a folder of images in 'recorded' mode",
              range=(0.1, 240.0)),
    ParamSpec("loop", False, "start a video file or a folder again at its end", read_only=True),
    ParamSpec("shutdown_at_end", False, "stop the node (exit code 0) at the end of a file or folder that does not "
              "loop; one that cannot be read then ends it with exit code 2 instead of being retried", read_only=True),
    ParamSpec("wait_for_subscribers", 0, "start a file or folder only once this many subscribers listen to "
              "camera/image_raw (0 = at once), so that a replay loses no frame", range=(0, 100), read_only=True),
    ParamSpec("frame_id", "camera_optical_frame", "frame_id of the images and camera_info", read_only=True),
    ParamSpec("calibration_file", "", "camera_info YAML (ROS camera_calibration format, e.g. from the calibration "
              "tool); empty = a camera_info with the image size only and K all zero", read_only=True),
    ParamSpec("capture_width_px", 0, "image width to ask of a live camera (0 = its own)", range=(0, 8192),
              read_only=True),
    ParamSpec("capture_height_px", 0, "image height to ask of a live camera (0 = its own)", range=(0, 8192),
              read_only=True),
    ParamSpec("capture_fps", 0.0, "frame rate to ask of a live camera (0 = its own)", range=(0.0, 1000.0),
              read_only=True),
    ParamSpec("reconnect_initial_s", 0.5, "first wait before reopening a lost source; doubled after each failed "
              "try", range=(0.01, 60.0), read_only=True),
    ParamSpec("reconnect_max_s", 10.0, "longest wait between two tries to reopen a lost source",
              range=(0.01, 600.0), read_only=True),
    ParamSpec("record_path", "", "record the published frames to this video (.avi or .mkv) with a timestamps "
              "sidecar (<name>.timestamps.csv); empty = no recording; a relative path is in the run folder "
              "($POULBOT_RUN_DIR) or the current directory; an existing recording gets a _1, _2... suffix "
              "rather than being overwritten", read_only=True),
    ParamSpec("record_codec", "HFYU", "HFYU: lossless and fast (default); FFV1: lossless, smaller, slow; "
              "MJPG: lossy, small", choices=tuple(CODECS), read_only=True),
]


def _check(values) -> str | None:
    return not_above(values, "reconnect_initial_s", "reconnect_max_s")


def _resolve_record_path(value: str) -> Path:
    path = Path(value).expanduser()
    if not path.is_absolute():
        path = Path(os.environ.get("POULBOT_RUN_DIR", ".")) / path
    return free_path(path)


class CameraNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("camera", PARAMETERS, validate=_check, **node_kwargs)
        p = self.params.values
        try:
            self.source = source_from_spec(p["source"], loop=p["loop"], width_px=p["capture_width_px"],
                                           height_px=p["capture_height_px"], fps=p["capture_fps"])
        except ValueError as error:
            raise ParameterError(f"source: {error}") from None
        self.calibration = None
        if p["calibration_file"]:
            try:
                _geometry, self.calibration = read_calibration(p["calibration_file"])
            except CalibrationFileError as error:
                raise ParameterError(f"calibration_file: {error}") from None
        else:
            self.get_logger().warning("no calibration_file: camera/camera_info carries the image size only "
                                      "(K, R, P all zero)")
        self.recorder = None
        if p["record_path"]:
            path = _resolve_record_path(p["record_path"])
            try:
                self.recorder = VideoRecorder(path, p["record_codec"], fps=p["rate_hz"])
            except RecorderError as error:
                raise ParameterError(f"record_path: {error}") from None

        self.image_pub = self.create_publisher(Image, "camera/image_raw", sensor_qos())
        self.info_pub = self.create_publisher(CameraInfo, "camera/camera_info", sensor_qos())
        self.event_pub = self.create_publisher(ExperimentEvent, "experiment/events", event_qos())
        self.stop = threading.Event()
        self.reconnecting = ReconnectingSource(self.source, p["reconnect_initial_s"], p["reconnect_max_s"],
                                               on_lost=self._on_lost, on_restored=self._on_restored,
                                               on_retry=self._on_retry, stop=self.stop,
                                               retry=not (self.source.finite and p["shutdown_at_end"]))
        self.pacer = Pacer(p["rate_mode"], p["rate_hz"])
        self.frames_published = 0
        self._info = None  # the camera_info message, built at the first frame (its size)
        self._size_warned = False
        self._restored = False
        self.finished = False  # the source ended (no loop)
        self.failure: BaseException | None = None  # the capture thread died of it
        self.unreadable: SourceError | None = None  # a file or folder that cannot be read (not retried)
        self._bad_frames_refused = 0  # bad frames of the source already counted in the node's health
        self._thread = threading.Thread(target=self._run, name="camera_capture", daemon=True)
        # The executor watches the capture thread on a steady clock (sim time may not run).
        self.create_timer(0.05, self._watch, clock=Clock(clock_type=ClockType.STEADY_TIME))
        rate = f"fixed at {p['rate_hz']:g} Hz" if p["rate_mode"] == "fixed" else p["rate_mode"]
        recording = f", recording to {self.recorder.path} ({self.recorder.codec})" if self.recorder else ""
        self.get_logger().info(f"{self.source.description}, rate {rate}{', looping' if p['loop'] else ''}{recording}")
        if p["rate_mode"] == "recorded" and self.source.kind == "folder":
            self.get_logger().info(f"a folder of images has no timing of its own: published at {p['rate_hz']:g} Hz")
        self._thread.start()

    # Capture thread --------------------------------------------------------------------------------------------

    def _run(self) -> None:
        try:
            self._capture()
        except BaseException as error:  # noqa: BLE001 - handed to the executor thread, which fails the node
            if not self.stop.is_set():
                self.failure = error

    def _capture(self) -> None:
        wanted = self.params.values["wait_for_subscribers"]
        if wanted and self.source.finite:
            self.get_logger().info(f"waiting for {wanted} subscriber(s) of camera/image_raw")
            while self.image_pub.get_subscription_count() < wanted:
                if self.stop.wait(0.02):
                    return
            # The publisher has matched the subscribers; give their side of discovery a moment to match it too.
            if self.stop.wait(DISCOVERY_SETTLE_S):
                return
        while not self.stop.is_set():
            try:
                frame = self.reconnecting.read()
            except SourceError as error:  # retry=False: a file that should end the run cannot be read
                self.unreadable = error
                return
            if frame is None:
                break
            if self._restored:
                self._restored = False
                self.pacer.reset()  # the schedule restarts after an outage rather than catching up
            rate_hz = self.params.values["rate_hz"]
            self.pacer.rate_hz = rate_hz
            self.pacer.fallback_rate_hz = rate_hz if self.source.finite else None
            if not self.source.finite:  # a live camera sets the pace: thin its frames, never queue them
                camera_period_s = 1.0 / self.source.nominal_rate_hz if self.source.nominal_rate_hz else 0.0
                if not self.pacer.take(frame, camera_period_s):
                    continue
            elif not self.pacer.wait(frame, self.stop):
                break
            self._publish(frame)
        if not self.stop.is_set():
            cut = getattr(self.source, "truncated_at", None)
            bad = self.source.bad_frames_text()
            self.get_logger().info(f"end of {self.source.description}: {self.frames_published} frames published"
                                   f"{f' (the recording was cut: frames from {cut} on are missing)' if cut else ''}"
                                   f"{f'; {bad}' if bad else ''}")
            self.finished = True

    def _publish(self, frame) -> None:
        p = self.params.values
        if p["rate_mode"] == "recorded" and self.source.has_recorded_stamps and frame.timestamp_ns is not None:
            stamp_ns = frame.timestamp_ns
        else:
            stamp_ns = self.get_clock().now().nanoseconds
        stamp = stamp_from_ns(stamp_ns)
        height, width = frame.image.shape[:2]
        self.image_pub.publish(image_message(frame.image, stamp, p["frame_id"]))
        info = self._camera_info(width, height)
        info.header.stamp = stamp
        self.info_pub.publish(info)
        self.frames_published += 1
        if self.recorder is not None:
            try:
                self.recorder.write(frame.image, stamp_ns)
            except RecorderError as error:
                self.get_logger().error(f"recording stopped: {error}")
                self._event(ExperimentEvent.TYPE_ERROR, f"camera recording stopped: {error}",
                            path=self.recorder.path, frames=self.recorder.frame_count)
                self.recorder.close()
                self.recorder = None

    def _camera_info(self, width: int, height: int) -> CameraInfo:
        size_changed = self._info is not None and (self._info.width, self._info.height) != (width, height)
        if self._info is None or (self.calibration is None and size_changed):
            self._info = camera_info_message(self.calibration, width, height, stamp_from_ns(0),
                                             self.params.values["frame_id"])
        if (self._info.width, self._info.height) != (width, height) and not self._size_warned:
            self._size_warned = True
            self.get_logger().warning(f"frames are {width}x{height} but the calibration is for "
                                      f"{self._info.width}x{self._info.height}")
        return self._info

    # Link events (called from the capture thread) ------------------------------------------------------------

    def _event(self, kind: int, description: str, **data) -> None:
        self.event_pub.publish(event_message(kind, self.get_fully_qualified_name(), description,
                                             self.get_clock().now().to_msg(), data))

    def _on_lost(self, outage) -> None:
        wait_s = self.reconnecting.initial_backoff_s
        self.get_logger().warning(f"camera lost: {outage.error}; reconnecting (first try in {wait_s:g} s)")
        self._event(ExperimentEvent.TYPE_LINK_LOST, f"camera lost: {outage.error}",
                    source=self.params.values["source"], error=outage.error)

    def _on_retry(self, outage, error, next_wait_s) -> None:
        self.get_logger().info(f"camera still lost after {outage.attempts} tries ({error}); next in {next_wait_s:g} s")

    def _on_restored(self, outage) -> None:
        self._restored = True
        self.get_logger().info(f"camera restored after {outage.downtime_s:.2f} s ({outage.attempts} tries)")
        self._event(ExperimentEvent.TYPE_LINK_RESTORED, f"camera restored after {outage.downtime_s:.2f} s",
                    source=self.params.values["source"], downtime_s=f"{outage.downtime_s:.3f}",
                    attempts=outage.attempts)

    # Executor side -----------------------------------------------------------------------------------------

    def _count_bad_frames(self) -> None:
        """Each bad frame the source skipped, as a refusal (the executor's thread: health_of creates its
        /diagnostics publisher here)."""
        bad = self.source.bad_frames
        if bad > self._bad_frames_refused:
            health = health_of(self)
            for _ in range(bad - self._bad_frames_refused):
                health.refuse("bad video frame", f"{self.source.description}: {self.source.bad_frames_text()} "
                                                 f"so far")
            self._bad_frames_refused = bad

    def _watch(self) -> None:
        self._count_bad_frames()
        if self.unreadable is not None:
            # SystemExit passes the guarded executor (which keeps the node up on exceptions): the end is wanted.
            self.get_logger().error(f"{self.unreadable}: shutting down (shutdown_at_end: a file that cannot be read "
                                    f"is not retried); check the source parameter")
            raise SystemExit(EXIT_CONFIGURATION_ERROR)
        if self.failure is not None:
            self.get_logger().error(f"camera capture failed: {self.failure!r}")
            raise SystemExit(1)
        if self.finished and self.params.values["shutdown_at_end"]:
            if self._bad_frames_refused:  # the count goes out before the node does (it may have come at the end)
                from rclpy.duration import Duration

                health = health_of(self)
                health.publish()
                publisher = getattr(health, "_publisher", None)
                if publisher is not None:
                    publisher.wait_for_all_acked(Duration(seconds=1.0))
            self.get_logger().info("shutting down at the end of the source (shutdown_at_end)")
            self.finished = False
            raise SystemExit(0)  # run_nodes closes the nodes and the executor while the context is still valid

    def close(self) -> None:
        self.stop.set()
        self._thread.join(timeout=3.0)
        self.reconnecting.close()
        if self.recorder is not None:
            self.recorder.close()
            if self.recorder.frame_count:
                print(f"[camera] recorded {self.recorder.frame_count} frames to {self.recorder.path}", flush=True)


main = main_for(CameraNode)
