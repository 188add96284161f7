"""detector: finds the robots (three colour markers each) and the animals' foreground in every camera frame,
in arena coordinates, from the camera's calibration file.

The foreground is the chicks' colour (`foreground_mode: colour`, the default) or whatever differs from a
background model (`background`: poulbot.vision.foreground, with the same settings as `poulbot track`). With a
median or running background, or an automatic contrast or threshold, the node first collects
`background_frames` frames (it says so in its log and in /diagnostics) and publishes vision/foreground from
the next one on; vision/robots is published from the first frame.

Subscribes `camera/image_raw` and `camera/camera_info`; publishes `vision/robots`, `vision/foreground`, and
`vision/debug_image` (overlays, only when `publish_debug_image` is on). A frame it cannot use (an unknown
encoding, a size other than the calibration's, empty or short data) and a camera_info with NaN are dropped,
logged and counted; the counts go to /diagnostics once a second."""
from __future__ import annotations

import dataclasses

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from poulbot_msgs.msg import Foreground, RobotDetectionArray
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from poulbot.robot.body import MARKER_COLOUR_SETS, MARKER_HEIGHT_M
from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import sensor_qos, state_qos
from poulbot.tooling.ros_params import ParamSpec, ParameterError, ParameterNode
from poulbot.tooling.stamps import stamp_to_s
from poulbot.vision.camera_info_yaml import CalibrationFileError, read_arena_geometry
from poulbot.vision.foreground import (FOREGROUND_PARAMETERS, FOREGROUND_SETTING_NAMES, foreground_from_settings,
                                       settings_problem)
from poulbot.vision.robot_markers import STATUS_OK, RobotMarkerDetector, RobotModel
from poulbot_vision.conversions import (camera_info_problem, foreground_message, image_message, image_to_bgr,
                                        robot_detection_message)

DEFAULT_COLOURS = [float(v) for colour_set in MARKER_COLOUR_SETS for colour in colour_set for v in colour]

PARAMETERS = [
    ParamSpec("calibration_file", "", "camera calibration (camera_info YAML with arena_to_camera), required",
              read_only=True),
    ParamSpec("robot_ids", ["poulbot1"], "robots to look for, in order of their colour sets", read_only=True),
    ParamSpec("marker_colours", DEFAULT_COLOURS, "RGB 0..1 of each robot's front, rear-left and rear-right "
              "markers: 9 values per robot", read_only=True),
    ParamSpec("marker_height_m", MARKER_HEIGHT_M, "markers' height above the floor", range=(0.0, 1.0)),
    ParamSpec("min_marker_colourfulness", 110, "colour subtraction threshold for markers, max-min of RGB",
              range=(1, 255)),
    ParamSpec("hue_tolerance_deg", 28.0, "largest hue difference between a spot and a marker colour",
              range=(1.0, 90.0)),
    ParamSpec("max_fit_residual_m", 0.012, "largest RMS residual of a robot's three-marker fit",
              range=(0.001, 0.1)),
    ParamSpec("publish_debug_image", False, "publish vision/debug_image with overlays"),
] + FOREGROUND_PARAMETERS
# Foreground settings taken by the running detector as they are; a change of any other rebuilds it (and, in
# background mode, collects its frames again).
LIVE_SETTINGS = frozenset({"min_brightness", "min_yellowness", "max_colourfulness", "robot_mask_radius_m",
                           "min_blob_fraction", "min_blob_pixels", "animal_pixels"})


def foreground_settings(values) -> dict:
    return {name: values[name] for name in FOREGROUND_SETTING_NAMES}


def _validate(values, size_px: tuple[int, int] | None = None) -> str | None:
    if len(values["marker_colours"]) < 9 * len(values["robot_ids"]):
        return (f"marker_colours has {len(values['marker_colours'])} values: 9 are needed per robot "
                f"({len(values['robot_ids'])} robots)")
    if not values["robot_ids"]:
        return "robot_ids is empty: name at least one robot"
    return settings_problem(foreground_settings(values), *(size_px or (None, None)))


class DetectorNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        self.geometry = None  # the table's rule reads the image size from it: none until the calibration is read
        super().__init__("detector", PARAMETERS, validate=lambda values: _validate(values, self._size_px()),
                         **node_kwargs)
        p = self.params.values
        if not p["calibration_file"]:
            raise ParameterError("parameter 'calibration_file' is required: a camera_info YAML with the "
                                 "arena_to_camera pose (write one with `poulbot calibrate`)")
        try:
            geometry = read_arena_geometry(p["calibration_file"])
        except CalibrationFileError as error:
            raise ParameterError(str(error)) from None
        self.geometry = geometry
        problem = _validate(p, self._size_px())
        if problem:
            raise ParameterError(f"{self.get_fully_qualified_name()}: {problem}")
        colours = np.asarray(p["marker_colours"], dtype=float)
        self.robots = RobotMarkerDetector(geometry, [
            RobotModel(robot_id, colours[9 * i:9 * i + 9].reshape(3, 3), marker_height_m=p["marker_height_m"])
            for i, robot_id in enumerate(p["robot_ids"])])
        self.foreground = None
        self._built_from: dict | None = None
        self._retune(None)
        self.add_post_set_parameters_callback(self._retune)
        self.frame_number = 0
        self.dropped: dict[str, int] = {}
        self.robots_pub = self.create_publisher(RobotDetectionArray, "vision/robots", sensor_qos())
        self.foreground_pub = self.create_publisher(Foreground, "vision/foreground", sensor_qos())
        self.debug_pub = self.create_publisher(Image, "vision/debug_image", sensor_qos())
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", state_qos())
        self.create_subscription(Image, "camera/image_raw", self._on_image, sensor_qos())
        self.create_subscription(CameraInfo, "camera/camera_info", self._on_camera_info, sensor_qos())
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(f"detecting {', '.join(p['robot_ids'])} and the {p['foreground_mode']} foreground "
                               f"in {geometry.width_px}x{geometry.height_px} frames")

    def _size_px(self) -> tuple[int, int] | None:
        return None if self.geometry is None else (self.geometry.width_px, self.geometry.height_px)

    def _retune(self, _parameters) -> None:
        p = self.params.values
        self._retune_foreground(foreground_settings(p))
        for model_index, model in enumerate(self.robots.robots):
            if model.marker_height_m != p["marker_height_m"]:
                self.robots.robots[model_index] = dataclasses.replace(model, marker_height_m=p["marker_height_m"])
        self.robots.min_colourfulness = p["min_marker_colourfulness"]
        self.robots.hue_tolerance_deg = p["hue_tolerance_deg"]
        self.robots.max_residual_m = p["max_fit_residual_m"]

    def _retune_foreground(self, settings: dict) -> None:
        """Rebuild the detector when a setting it is built from changes (the floor maps, the region of interest,
        the background model); set the others on it. A new threshold (not 0) needs no new background."""
        structural = {k: v for k, v in settings.items() if k not in LIVE_SETTINGS | {"threshold"}}
        # Back to an automatic threshold: it is chosen from new frames.
        to_automatic = settings["threshold"] == 0 and self.foreground is not None and \
            self.foreground.min_difference is not None
        if self._built_from != structural or to_automatic:
            try:
                self.foreground = foreground_from_settings(settings, self.geometry)
            except ValueError as error:  # checked when set; a background file removed since then
                if self.foreground is None:
                    raise ParameterError(str(error)) from None
                self.get_logger().error(f"foreground settings not applied, the previous ones go on: {error}")
                return
            self._built_from = structural
            if not self.foreground.fitted:
                self.get_logger().info(
                    f"background mode ({settings['background_source']} background, contrast "
                    f"{settings['contrast']}, threshold {settings['threshold'] or 'automatic'}): collecting the "
                    f"first {self.foreground.frames_to_fit} frames before publishing vision/foreground")
        fg = self.foreground
        fg.min_brightness, fg.min_yellowness = settings["min_brightness"], settings["min_yellowness"]
        fg.max_colourfulness, fg.robot_mask_radius_m = settings["max_colourfulness"], settings["robot_mask_radius_m"]
        fg.min_blob_fraction, fg.min_blob_pixels = settings["min_blob_fraction"], float(settings["min_blob_pixels"])
        fg.set_animal_pixels(settings["animal_pixels"] or None)
        if settings["threshold"]:
            fg.min_difference = fg.threshold_ = settings["threshold"]

    def _drop(self, reason: str, detail: str) -> None:
        count = self.dropped.get(reason, 0) + 1
        self.dropped[reason] = count
        if count == 1 or count % 100 == 0:
            self.get_logger().warning(f"dropped a frame ({reason}): {detail}; {count} so far for this reason, "
                                      f"{sum(self.dropped.values())} in all")

    def _on_camera_info(self, message: CameraInfo) -> None:
        problem = camera_info_problem(message)
        if problem:
            self._drop("bad camera_info", problem)

    def _on_image(self, message: Image) -> None:
        if len(message.data) == 0:
            return self._drop("empty image", f"{message.width}x{message.height} {message.encoding} with no data")
        if (message.width, message.height) != (self.geometry.width_px, self.geometry.height_px):
            return self._drop("wrong size", f"{message.width}x{message.height}, calibrated for "
                                            f"{self.geometry.width_px}x{self.geometry.height_px}")
        try:
            image = image_to_bgr(message)
        except ValueError as error:
            return self._drop("bad image", str(error))
        results = self.robots.detect(image)
        poses = np.array([r.pose for r in results if r.status == STATUS_OK]).reshape(-1, 3)
        header = message.header
        header.frame_id = "arena"
        self.robots_pub.publish(robot_detection_message(results, header, self.frame_number,
                                                        self.params.values["marker_height_m"]))
        if not self.foreground.fitted:
            self._fit_foreground(image)
            self.frame_number += 1
            return
        time_s = stamp_to_s(header.stamp)
        foreground = self.foreground.detect(image, poses, time_s=time_s)
        self.foreground_pub.publish(foreground_message(foreground, header, self.frame_number,
                                                       self.params.values["chick_height_m"],
                                                       self.params.values["bin_size_m"]))
        if self.params.values["publish_debug_image"]:
            self.debug_pub.publish(image_message(self._overlay(image, results, foreground), message.header.stamp,
                                                 "camera_optical_frame"))
        self.frame_number += 1

    def _fit_foreground(self, image) -> None:
        if not self.foreground.partial_fit(image):
            return
        fg = self.foreground
        chosen = f"contrast {fg.contrast_}" + (" (auto)" if fg.contrast == "auto" else "")
        chosen += f", threshold {fg.threshold_}" + (" (Otsu)" if fg.min_difference is None else "")
        self.get_logger().info(f"background ready ({fg.background_source}): {chosen}; publishing vision/foreground")

    def _foreground_state(self) -> str:
        fg = self.foreground
        if fg.mode != "background":
            return "colour"
        if not fg.fitted:
            return f"collecting background frames: {len(fg.frames_collected)} of {fg.frames_to_fit}"
        return f"background ({fg.background_source}), contrast {fg.contrast_}, threshold {fg.threshold_}"

    def _overlay(self, image, results, foreground):
        import cv2

        debug = image.copy()
        f = self.foreground.downsample
        debug[np.kron(foreground.mask, np.ones((f, f), np.uint8))[:debug.shape[0], :debug.shape[1]] > 0] = (255, 0, 255)
        for result in results:
            if result.status == STATUS_OK:
                u, v = result.centre_px
                tip = self.geometry.project(np.array([[result.pose[0] + 0.12 * np.cos(result.pose[2]),
                                                       result.pose[1] + 0.12 * np.sin(result.pose[2]), MARKER_HEIGHT_M]]))[0]
                cv2.arrowedLine(debug, (int(u), int(v)), (int(tip[0]), int(tip[1])), (0, 255, 255), 2)
                cv2.putText(debug, result.robot_id, (int(u) + 12, int(v)), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                            (255, 255, 255), 1)
        for blob in foreground.blobs:
            cv2.circle(debug, (int(blob.u_px), int(blob.v_px)), 3, (0, 255, 0), -1)
        return debug

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus(level=DiagnosticStatus.WARN if self.dropped else DiagnosticStatus.OK,
                                  name=f"{self.get_fully_qualified_name()}: frames",
                                  message=f"{self.frame_number} processed, {sum(self.dropped.values())} dropped",
                                  values=[KeyValue(key="processed", value=str(self.frame_number)),
                                          KeyValue(key="foreground", value=self._foreground_state())] +
                                         [KeyValue(key=f"dropped: {k}", value=str(v)) for k, v in self.dropped.items()])
        diagnostics = DiagnosticArray(status=[status])
        diagnostics.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics_pub.publish(diagnostics)


main = main_for(DetectorNode)
