"""Message helpers that every package's conversions share: stamps (from tooling/stamps.py), BGR images.
Message types are imported inside the functions, so that the core library imports without ROS."""
from __future__ import annotations

import numpy as np

# The stamp conversions live in tooling/stamps.py; the packages' conversions import them from here too.
from poulbot.tooling.stamps import stamp_from_ns, stamp_to_ns  # noqa: F401


def image_message(bgr: np.ndarray, stamp, frame_id: str = "camera_optical_frame"):
    """sensor_msgs/Image (bgr8) of a (H, W, 3) uint8 BGR array."""
    from sensor_msgs.msg import Image

    height, width = bgr.shape[:2]
    message = Image(height=height, width=width, encoding="bgr8", is_bigendian=0, step=width * 3)
    message.data = np.ascontiguousarray(bgr).tobytes()
    message.header.stamp = stamp
    message.header.frame_id = frame_id
    return message
