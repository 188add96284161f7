"""A live multi-topic graph for the recorder's tests and benchmark, in its own process: camera images
(sensor_msgs/Image, bgr8, best effort) and tracks (poulbot_msgs/TrackedChickArray, reliable) at --rate Hz,
group state (GroupState, reliable) at the same rate, experiment events (ExperimentEvent, transient local) at
2 Hz. Each message carries its sequence number (image header.frame_id, frame_number, trial...).

It waits until every topic has --subscribers subscriptions, publishes for --duration s, writes the counts it
sent as JSON to --counts (atomically), then keeps running (a transient-local history stays available) until
SIGINT/SIGTERM. With --extra-topics, also a filled message of every other poulbot_msgs type and a CameraInfo,
each on /extra/<Type> at --rate Hz (the rest of the arena's traffic, for the benchmark).

    python test/helpers/bag_graph_peer.py --duration 3 --counts sent.json [--image-size 1032x778] [--rate 10]
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import rclpy

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from poulbot.tooling.qos import event_qos, sensor_qos, state_qos  # noqa: E402
from test.helpers.ros_testing import spin_until_stopped  # noqa: E402

TOPICS = {"/camera/image_raw": "sensor_msgs/msg/Image", "/tracking/chicks": "poulbot_msgs/msg/TrackedChickArray",
          "/tracking/group": "poulbot_msgs/msg/GroupState", "/experiment/events": "poulbot_msgs/msg/ExperimentEvent"}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, required=True)
    parser.add_argument("--counts", type=Path, required=True)
    parser.add_argument("--image-size", default="1032x778")
    parser.add_argument("--rate", type=float, default=10.0)
    parser.add_argument("--subscribers", type=int, default=1)
    parser.add_argument("--chicks", type=int, default=10)
    parser.add_argument("--extra-topics", action="store_true")
    args = parser.parse_args()
    width, height = (int(v) for v in args.image_size.split("x"))

    from diagnostic_msgs.msg import KeyValue
    from poulbot_msgs.msg import ExperimentEvent, GroupState, TrackedChick, TrackedChickArray
    from sensor_msgs.msg import Image

    rclpy.init()
    node = rclpy.create_node("bag_graph_peer")
    publishers = {
        "/camera/image_raw": node.create_publisher(Image, "/camera/image_raw", sensor_qos()),
        "/tracking/chicks": node.create_publisher(TrackedChickArray, "/tracking/chicks", state_qos()),
        "/tracking/group": node.create_publisher(GroupState, "/tracking/group", state_qos()),
        "/experiment/events": node.create_publisher(ExperimentEvent, "/experiment/events", event_qos()),
    }
    extra = []
    if args.extra_topics:
        from sensor_msgs.msg import CameraInfo
        from test.helpers.message_values import filled, interface_types

        for cls in [*interface_types("poulbot_msgs", "msg"), CameraInfo]:
            topic = f"/extra/{cls.__name__}"
            publishers[topic] = node.create_publisher(cls, topic, state_qos())
            extra.append((topic, filled(cls)))
    pixels = np.random.default_rng(1).integers(0, 255, (height, width, 3), dtype=np.uint8)
    image = Image(height=height, width=width, encoding="bgr8", is_bigendian=0, step=width * 3)
    image.data = pixels.tobytes()
    counts = {topic: 0 for topic in publishers}  # after the extra publishers: they are counted too
    state = {"started": None, "done": False}

    def stamp(header) -> None:
        header.stamp = node.get_clock().now().to_msg()

    def fast_tick() -> None:
        if state["done"] or state["started"] is None:
            return
        seq = counts["/camera/image_raw"]
        image.header.frame_id = str(seq)
        stamp(image.header)
        publishers["/camera/image_raw"].publish(image)
        tracks = TrackedChickArray(frame_number=seq)
        stamp(tracks.header)
        tracks.header.frame_id = "arena"
        for i in range(args.chicks):
            chick = TrackedChick(id=i, status=TrackedChick.STATUS_CONFIRMED, age_s=seq / args.rate,
                                 confidence=0.9, u_px=float(seq), v_px=float(i), area_m2=0.003)
            chick.pose.pose.position.x = 0.1 * i
            chick.pose.pose.position.y = 0.01 * seq
            tracks.chicks.append(chick)
        publishers["/tracking/chicks"].publish(tracks)
        group = GroupState(count=seq)
        stamp(group.header)
        publishers["/tracking/group"].publish(group)
        for topic, message in extra:
            publishers[topic].publish(message)
        for topic in ("/camera/image_raw", "/tracking/chicks", "/tracking/group", *(t for t, _m in extra)):
            counts[topic] += 1

    def event_tick() -> None:
        if state["done"] or state["started"] is None:
            return
        seq = counts["/experiment/events"]
        event = ExperimentEvent(type=ExperimentEvent.TYPE_INFO, source="bag_graph_peer", trial=seq,
                                description=f"event {seq}", data=[KeyValue(key="seq", value=str(seq))])
        stamp(event.header)
        publishers["/experiment/events"].publish(event)
        counts["/experiment/events"] += 1

    def supervise() -> None:
        if state["started"] is None:
            if all(p.get_subscription_count() >= args.subscribers for p in publishers.values()):
                state["started"] = time.monotonic()
                node.get_logger().info("subscribers matched: publishing")
            return
        if not state["done"] and time.monotonic() - state["started"] >= args.duration:
            state["done"] = True
            temporary = args.counts.with_suffix(".tmp")
            temporary.write_text(json.dumps(counts))
            os.replace(temporary, args.counts)
            node.get_logger().info(f"done: {counts}")

    node.create_timer(1.0 / args.rate, fast_tick)
    node.create_timer(0.5, event_tick)
    node.create_timer(0.02, supervise)
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt))
    spin_until_stopped(node)


if __name__ == "__main__":
    main()
