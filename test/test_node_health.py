"""The guarded executor of `run_nodes`: an exception in a callback is logged once per kind, counted in the node's
/diagnostics, and the node goes on taking messages."""
from __future__ import annotations

import pytest

from test.helpers.ros_testing import ros_node

pytestmark = pytest.mark.graph


def test_a_callback_that_raises_is_counted_and_the_node_goes_on():
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import String

    from poulbot.tooling.node_health import health_of
    from poulbot.tooling.node_runner import guarded_executor_class
    from poulbot.tooling.qos import state_qos

    with ros_node("health_peer") as peer:
        node = rclpy.create_node("fragile", context=peer.context)
        executor = guarded_executor_class()(context=peer.context)
        executor.add_node(node)
        taken = []

        def on_text(message):
            if message.data == "boom":
                raise ValueError("this message breaks the callback")
            taken.append(message.data)

        node.create_subscription(String, "fragile/in", on_text, state_qos())
        diagnostics = []
        peer.node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, state_qos())
        publisher = peer.node.create_publisher(String, "fragile/in", state_qos())
        try:
            peer.spin_until(lambda: publisher.get_subscription_count() > 0, 10.0, "the fragile node's subscription")
            for text in ("boom", "boom", "after"):
                publisher.publish(String(data=text))

            def settled():
                executor.spin_once(timeout_sec=0.05)
                return "after" in taken

            peer.spin_until(settled, 10.0, "the message after the two bad ones")
            counts = health_of(node).counts
            assert counts == {"callback error: ValueError in subscription /fragile/in": 2}

            def reported():
                executor.spin_once(timeout_sec=0.05)
                return any(s.name.endswith("fragile: inputs") and any(kv.value == "2" for kv in s.values)
                           for d in diagnostics for s in d.status)

            peer.spin_until(reported, 10.0, "the count in /diagnostics")
        finally:
            executor.shutdown()
            node.destroy_node()


def test_a_stop_request_still_ends_the_spin():
    import rclpy

    from poulbot.tooling.node_runner import guarded_executor_class

    with ros_node("health_stop_peer") as peer:
        node = rclpy.create_node("stopping", context=peer.context)
        executor = guarded_executor_class()(context=peer.context)
        executor.add_node(node)

        def interrupt():
            raise KeyboardInterrupt

        node.create_timer(0.01, interrupt)
        try:
            with pytest.raises(KeyboardInterrupt):
                executor.spin_once(timeout_sec=2.0)
        finally:
            executor.shutdown()
            node.destroy_node()
