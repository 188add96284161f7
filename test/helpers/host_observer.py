"""An observer on one of the two-hosts test's "hosts", in its own process (started with `ip netns exec`). It
writes one line per observation to --out, flushed at once, until SIGTERM:

- `--role camera_host`: `robot X_M Y_M` per simulator truth;
- `--role viewer --monitor URL`: `page CHICKS` per frame a remote web monitor pushes (no ROS: a browser's view);
- `--role control_host`: `robots STAMP_NS SOURCE_NS RECEIVED_NS` per `vision/robots` (the camera host detector's
  robot poses, stamped with their camera frame), `decision INPUT_STAMP_NS RECEIVED_NS` per behaviour status naming
  a camera frame, `tracks N` per `tracking/chicks`, `event TYPE` per experiment event.

SOURCE_NS and RECEIVED_NS are the middleware's own times of writing and of reception (the message info, on the
system clock, which both hosts share here), so they leave out this observer's own Python and executor delays:
RECEIVED - SOURCE of a detection is the link's one-way latency, and a decision's RECEIVED minus its frame's
detection SOURCE is detector output -> command across the link.

    ip netns exec NS python test/helpers/host_observer.py --role camera_host|control_host|viewer --out FILE
        [--monitor ws://HOST:PORT/ws]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))


def watch_monitor(url: str, write) -> None:
    """A remote viewer: read the monitor's WebSocket frames, retrying until the monitor is up."""
    from websockets.sync.client import connect

    while True:
        try:
            with connect(url, open_timeout=5) as page:
                while True:
                    message = json.loads(page.recv(timeout=30))
                    if message.get("type") == "frame":
                        write(f"page {len(message.get('chicks', []))}")
        except Exception:  # noqa: BLE001 - not up yet, or restarted: try again
            time.sleep(0.5)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--role", choices=["camera_host", "control_host", "viewer"], required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--robot", default="poulbot1")
    parser.add_argument("--monitor", default="", help="ws:// address of a remote web monitor to watch")
    args = parser.parse_args()

    import rclpy
    from poulbot.tooling.qos import event_qos, sensor_qos, state_qos
    from poulbot.tooling.stamps import stamp_to_ns

    from poulbot_msgs.msg import (
        BehaviorStatus,
        ExperimentEvent,
        GroundTruthAgentArray,
        RobotDetectionArray,
        TrackedChickArray,
    )
    from test.helpers.ros_testing import spin_until_stopped

    out = args.out.open("a", buffering=1)

    def write(line: str) -> None:
        out.write(line + "\n")

    if args.role == "viewer":
        watch_monitor(args.monitor, write)
        return

    rclpy.init()
    node = rclpy.create_node(f"observer_{args.role}")
    if args.role == "camera_host":
        def on_truth(message):
            robot = next((a for a in message.agents if a.kind == a.KIND_ROBOT), None)
            if robot is not None:
                write(f"robot {robot.x_m:.4f} {robot.y_m:.4f}")

        node.create_subscription(GroundTruthAgentArray, "sim/ground_truth", on_truth, state_qos(depth=50))
    else:
        def on_status(message, info):
            stamp = stamp_to_ns(message.input_stamp)
            if stamp:
                write(f"decision {stamp} {info['received_timestamp']}")

        def on_robots(message, info):
            write(f"robots {stamp_to_ns(message.header.stamp)} {info['source_timestamp']} "
                  f"{info['received_timestamp']}")

        node.create_subscription(RobotDetectionArray, "vision/robots", on_robots, sensor_qos())

        node.create_subscription(BehaviorStatus, "behavior/status", on_status, state_qos(depth=50))
        node.create_subscription(TrackedChickArray, "tracking/chicks", lambda m: write(f"tracks {len(m.chicks)}"),
                                 state_qos(depth=50))
        node.create_subscription(ExperimentEvent, "experiment/events", lambda m: write(f"event {m.type}"),
                                 event_qos())
    spin_until_stopped(node)


if __name__ == "__main__":
    main()
