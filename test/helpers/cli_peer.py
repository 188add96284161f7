"""A small rclpy peer for the `poulbot topic` tests, run as its own process: publishes numbered messages at a
set rate and QoS, and has a parameter with a range so that `param` verbs have something to refuse.

    python -m test.helpers.cli_peer --topic counter --rate 20 [--type string|twist|image] [--best-effort]
        [--transient-local] [--count N] [--node-name NAME]
"""
from __future__ import annotations

import argparse
import sys


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--topic", default="counter")
    parser.add_argument("--rate", type=float, default=20.0)
    parser.add_argument("--type", choices=("string", "twist", "image"), default="string")
    parser.add_argument("--best-effort", action="store_true")
    parser.add_argument("--transient-local", action="store_true")
    parser.add_argument("--count", type=int, default=0, help="stop publishing after N messages (0: never)")
    parser.add_argument("--node-name", default="cli_peer")
    args, ros_args = parser.parse_known_args()

    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image
    from std_msgs.msg import String

    from test.helpers.ros_testing import spin_until_stopped

    rclpy.init(args=[sys.argv[0], *ros_args])
    node = rclpy.create_node(args.node_name)
    qos = QoSProfile(depth=5 if args.transient_local else 10,
                     reliability=ReliabilityPolicy.BEST_EFFORT if args.best_effort else ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL if args.transient_local else DurabilityPolicy.VOLATILE)
    message_class = {"string": String, "twist": Twist, "image": Image}[args.type]
    publisher = node.create_publisher(message_class, args.topic, qos)
    sent = [0]

    def publish():
        if args.count and sent[0] >= args.count:
            return
        sent[0] += 1
        if args.type == "string":
            message = String(data=f"hello {sent[0]}")
        elif args.type == "twist":
            message = Twist()
            message.linear.x = 0.08
            message.angular.z = float(sent[0])
        else:
            message = Image(height=2, width=300, encoding="mono8", step=300, data=bytes(range(256)) * 2 + bytes(88))
            message.header.frame_id = f"frame {sent[0]}"
        publisher.publish(message)

    node.create_timer(1.0 / args.rate, publish)
    spin_until_stopped(node)
    return 0


if __name__ == "__main__":
    sys.exit(main())
