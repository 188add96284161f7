"""The image_compressor node over DDS: raw frames in, `camera/image_raw/compressed` out as image_transport's
compressed plugin writes it (same header, "bgr8; png compressed bgr8"); a malformed frame is dropped and counted
and the node goes on; a bad setting is refused with its range."""
from __future__ import annotations

import subprocess

import numpy as np
import pytest

from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph


def test_frames_come_out_compressed_with_their_stamps_and_a_bad_frame_is_dropped(tmp_path):
    from sensor_msgs.msg import CompressedImage, Image

    from poulbot.tooling.qos import sensor_qos
    from poulbot.tooling.ros_messages import image_message
    from poulbot.tooling.stamps import stamp_from_ns, stamp_to_ns
    from poulbot.vision.image_compression import decode

    rng = np.random.default_rng(4)
    frames = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(3)]
    received = []
    command = ["poulbot", "run", "poulbot_vision", "image_compressor", "--ros-args", "-p", "format:=png"]
    with ros_node("compressor_peer") as ros, process(command, tmp_path / "compressor.log") as node:
        ros.node.create_subscription(CompressedImage, "camera/image_raw/compressed", received.append, sensor_qos())
        publisher = ros.node.create_publisher(Image, "camera/image_raw", sensor_qos())
        ros.spin_until(lambda: publisher.get_subscription_count() > 0, 30.0, "the compressor's subscription")
        ros.spin_until(lambda: ros.node.count_publishers("camera/image_raw/compressed") > 0, 30.0, "its publisher")
        broken = image_message(frames[0], stamp_from_ns(5), "camera")
        broken.data = bytes(broken.data[:100])  # shorter than height x step
        sent = [(image_message(frame, stamp_from_ns(1_000_000_000 * (i + 1)), "camera")) for i, frame in
                enumerate(frames)]

        def resend():  # best effort: keep offering until each frame came back once
            stamps = {stamp_to_ns(m.header.stamp) for m in received}
            for message in [broken, *sent]:
                if stamp_to_ns(message.header.stamp) not in stamps:
                    publisher.publish(message)
            return stamps >= {stamp_to_ns(m.header.stamp) for m in sent}

        ros.spin_until(resend, 30.0, "every frame back compressed")
        assert node.poll() is None
    by_stamp = {stamp_to_ns(m.header.stamp): m for m in received}
    assert 5 not in by_stamp  # the broken frame was dropped
    for message, frame in zip(sent, frames):
        out = by_stamp[stamp_to_ns(message.header.stamp)]
        assert out.format == "bgr8; png compressed bgr8" and out.header.frame_id == "camera"
        assert np.array_equal(decode(bytes(out.data)), frame)
    assert "frame dropped (1 so far)" in (tmp_path / "compressor.log").read_text()


def test_a_bad_quality_is_refused_with_its_range():
    done = subprocess.run(["poulbot", "run", "poulbot_vision", "image_compressor", "--ros-args", "-p",
                           "jpeg_quality:=0"], capture_output=True, text=True, timeout=60)
    assert done.returncode != 0 and "jpeg_quality out of range. Min: 1, Max: 100" in done.stderr, \
        done.stderr
