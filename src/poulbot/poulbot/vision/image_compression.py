"""Camera images compressed for a link between computers: `sensor_msgs/CompressedImage` as ROS's
image_transport "compressed" plugin writes it (topic `<image>/compressed`, format "bgr8; jpeg compressed bgr8"),
so that a remote viewer or recorder need not take 2.4 MB raw frames over the network. OpenCV does the coding."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FORMATS = ("jpeg", "png")


class CompressionError(ValueError):
    pass


@dataclass(frozen=True)
class ImageCompression:
    """`format` jpeg (lossy, small) or png (lossless); `jpeg_quality` 1-100; `png_level` 0-9 (higher: smaller,
    slower)."""

    format: str = "jpeg"
    jpeg_quality: int = 90
    png_level: int = 1

    def __post_init__(self) -> None:
        if self.format not in FORMATS:
            raise CompressionError(f"format {self.format!r} is not one of {', '.join(FORMATS)}")
        if not 1 <= self.jpeg_quality <= 100:
            raise CompressionError(f"jpeg_quality {self.jpeg_quality} is outside 1..100")
        if not 0 <= self.png_level <= 9:
            raise CompressionError(f"png_level {self.png_level} is outside 0..9")

    @property
    def format_string(self) -> str:
        """CompressedImage.format as image_transport's compressed plugin writes it for a bgr8 image."""
        return f"bgr8; {self.format} compressed bgr8"

    def encode(self, image_bgr: np.ndarray) -> bytes:
        import cv2

        if self.format == "jpeg":
            ok, data = cv2.imencode(".jpg", image_bgr, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        else:
            ok, data = cv2.imencode(".png", image_bgr, [cv2.IMWRITE_PNG_COMPRESSION, self.png_level])
        if not ok:
            raise CompressionError(f"OpenCV could not encode a {image_bgr.shape} image as {self.format}")
        return data.tobytes()


def decode(data: bytes) -> np.ndarray:
    """A CompressedImage's data (jpeg or png) as a BGR uint8 array."""
    import cv2

    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise CompressionError(f"{len(data)} bytes are not a JPEG or PNG image")
    return image
