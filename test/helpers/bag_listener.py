"""The other process of the replay tests: subscribes to bag_graph_peer.py's topics (with their QoS classes)
and /clock, and appends one line per message to --output: `TOPIC SEQUENCE RECEIVE_NS`, where SEQUENCE is the
peer's sequence number (for /clock: the clock's time in ns) and RECEIVE_NS the DDS receive time (system clock,
as the recorder stamps messages)."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import rclpy

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from poulbot.tooling.qos import event_qos, sensor_qos, state_qos  # noqa: E402
from poulbot.tooling.stamps import stamp_to_ns  # noqa: E402
from test.helpers.bag_readers import sequence_number  # noqa: E402
from test.helpers.ros_testing import spin_until_stopped  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--output", type=Path, required=True)
    args = parser.parse_args()

    from poulbot_msgs.msg import ExperimentEvent, GroupState, TrackedChickArray
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Image

    rclpy.init()
    node = rclpy.create_node("bag_listener")
    output = args.output.open("a", buffering=1)

    def on_message(topic):
        def callback(message, info) -> None:
            received = info.get("received_timestamp", 0) or time.time_ns()
            if topic == "/clock":
                value = stamp_to_ns(message.clock)
            else:
                value = sequence_number(topic, message)
            output.write(f"{topic} {value} {received}\n")
        return callback

    for cls, topic, qos in ((Image, "/camera/image_raw", sensor_qos(50)),
                            (TrackedChickArray, "/tracking/chicks", state_qos(50)),
                            (GroupState, "/tracking/group", state_qos(50)),
                            (ExperimentEvent, "/experiment/events", event_qos()),
                            (Clock, "/clock", state_qos(100))):
        node.create_subscription(cls, topic, on_message(topic), qos)
    try:
        spin_until_stopped(node)
    finally:
        output.close()


if __name__ == "__main__":
    main()
