"""video_recorder: records an image topic (default `camera/image_raw`, e.g. the simulator's camera) to a video
file and its timestamps sidecar (poulbot.vision.video_recorder), one frame per message, with the message's
header stamp (sim time in a simulated experiment). The camera node replays the recording in "recorded" mode
with those stamps and that timing. (The camera node records what it publishes by itself: `record_path`.)"""
from __future__ import annotations

import os
from pathlib import Path

from rclpy.node import Node
from sensor_msgs.msg import Image

from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import sensor_qos
from poulbot.tooling.ros_params import ParamSpec, ParameterError, ParameterNode
from poulbot.vision.video_recorder import CODECS, RecorderError, VideoRecorder, free_path
from poulbot_vision.conversions import image_to_bgr, stamp_to_ns

PARAMETERS = [
    ParamSpec("topic", "camera/image_raw", "image topic to record (bgr8, rgb8, bgra8, rgba8, mono8, mono16)",
              read_only=True),
    ParamSpec("record_path", "camera.avi", "video file (.avi or .mkv), with its sidecar <name>.timestamps.csv; a "
              "relative path is in the run folder ($POULBOT_RUN_DIR) or the current directory; an existing "
              "recording gets a _1, _2... suffix rather than being overwritten", read_only=True),
    ParamSpec("codec", "HFYU", "HFYU: lossless and fast (default); FFV1: lossless, smaller, slow; MJPG: lossy, "
              "small", choices=tuple(CODECS), read_only=True),
    ParamSpec("fps", 10.0, "frame rate written in the container (the sidecar holds the real timing)",
              range=(0.1, 240.0), read_only=True),
]


class VideoRecorderNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("video_recorder", PARAMETERS, **node_kwargs)
        p = self.params.values
        path = Path(p["record_path"]).expanduser()
        if not path.is_absolute():
            path = Path(os.environ.get("POULBOT_RUN_DIR", ".")) / path
        try:
            self.recorder = VideoRecorder(free_path(path), p["codec"], fps=p["fps"])
        except RecorderError as error:
            raise ParameterError(f"record_path: {error}") from None
        self.failed = False
        self.skipped = 0
        self.create_subscription(Image, p["topic"], self._on_image, sensor_qos(depth=10))
        self.get_logger().info(f"recording {self.resolve_topic_name(p['topic'])} to {self.recorder.path} "
                               f"({p['codec']})")

    def _on_image(self, message: Image) -> None:
        if self.failed:
            return
        try:
            image = image_to_bgr(message)
        except ValueError as error:
            self.skipped += 1
            if self.skipped == 1:
                self.get_logger().error(f"frame not recorded: {error}")
            return
        try:
            self.recorder.write(image, stamp_to_ns(message.header.stamp))
        except RecorderError as error:
            self.failed = True
            self.get_logger().error(f"recording stopped: {error}")

    def close(self) -> None:
        self.recorder.close()
        print(f"[video_recorder] recorded {self.recorder.frame_count} frames to {self.recorder.path}"
              f"{f', skipped {self.skipped}' if self.skipped else ''}", flush=True)


main = main_for(VideoRecorderNode)
