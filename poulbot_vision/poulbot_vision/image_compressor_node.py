"""image_compressor: publishes `<topic>/compressed` (sensor_msgs/CompressedImage, as image_transport's compressed
plugin names and formats it) beside a raw image topic, for a viewer or a recorder on another computer: a raw
1032x778 frame is 2.4 MB (193 Mbit/s at 10 Hz), a JPEG of the arena a small fraction of it. Run it on the camera's
computer, next to the camera."""
from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import CompressedImage, Image

from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import sensor_qos
from poulbot.tooling.ros_params import ParamSpec, ParameterNode
from poulbot.vision.image_compression import FORMATS, CompressionError, ImageCompression
from poulbot_vision.conversions import image_to_bgr

PARAMETERS = [
    ParamSpec("topic", "camera/image_raw", "raw image topic to compress; the output is <topic>/compressed",
              read_only=True),
    ParamSpec("format", "jpeg", "jpeg: lossy and small; png: lossless", choices=FORMATS),
    ParamSpec("jpeg_quality", 90, "JPEG quality (higher: better and larger)", range=(1, 100)),
    ParamSpec("png_level", 1, "PNG compression level (higher: smaller and slower)", range=(0, 9)),
]


class ImageCompressorNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("image_compressor", PARAMETERS, **node_kwargs)
        topic = self.params.values["topic"]
        self.dropped = 0
        self.publisher = self.create_publisher(CompressedImage, f"{topic}/compressed", sensor_qos())
        self.create_subscription(Image, topic, self._on_image, sensor_qos())
        self.get_logger().info(f"compressing {self.resolve_topic_name(topic)} to "
                               f"{self.resolve_topic_name(topic + '/compressed')}")

    def _settings(self) -> ImageCompression:
        p = self.params.values
        return ImageCompression(p["format"], p["jpeg_quality"], p["png_level"])

    def _on_image(self, message: Image) -> None:
        settings = self._settings()
        try:
            data = settings.encode(image_to_bgr(message))
        except (ValueError, CompressionError) as error:
            self.dropped += 1  # a malformed frame is dropped and counted, the node goes on
            self.get_logger().warning(f"frame dropped ({self.dropped} so far): {error}", throttle_duration_sec=5.0)
            return
        self.publisher.publish(CompressedImage(header=message.header, format=settings.format_string, data=data))


main = main_for(ImageCompressorNode)
