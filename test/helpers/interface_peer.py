"""The other process of the interface round-trip test: publishes a filled message of every poulbot_msgs type
on /roundtrip/<Type> (again and again until stopped, so that late discovery loses nothing), and serves every
poulbot_msgs service on /roundtrip/<Service>, answering a filled response whose `message` (or first string
field) carries the SHA-256 of the request's serialized bytes."""
from __future__ import annotations

import sys
from pathlib import Path

import rclpy

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from test.helpers.message_values import filled, interface_types, request_digest  # noqa: E402
from test.helpers.ros_testing import spin_until_stopped  # noqa: E402
from poulbot.tooling.qos import state_qos  # noqa: E402


def first_string_field(cls) -> str:
    return next(name for name, kind in cls.get_fields_and_field_types().items() if kind.startswith("string"))


def main() -> None:
    rclpy.init()
    node = rclpy.create_node("interface_peer")
    publishers = [(node.create_publisher(cls, f"/roundtrip/{cls.__name__}", state_qos()), filled(cls))
                  for cls in interface_types("poulbot_msgs", "msg")]

    def serve(srv_type):
        field = first_string_field(srv_type.Response)

        def callback(request, response):
            answer = filled(srv_type.Response)
            setattr(answer, field, request_digest(request))
            return answer

        return node.create_service(srv_type, f"/roundtrip/{srv_type.__name__}", callback)

    services = [serve(srv) for srv in interface_types("poulbot_msgs", "srv")]
    node.create_timer(0.1, lambda: [pub.publish(message) for pub, message in publishers])
    node.get_logger().info(f"publishing {len(publishers)} message types, serving {len(services)} services")
    spin_until_stopped(node)


if __name__ == "__main__":
    main()
