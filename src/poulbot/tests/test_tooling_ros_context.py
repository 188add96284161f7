"""The command-line tools' private rclpy context (poulbot.tooling.ros_context) and the bag QoS -> rclpy profile
conversion (poulbot.tooling.qos.bag_profile)."""
from __future__ import annotations

import signal

import pytest

ROS_REASON = "rclpy comes with the ROS wheels (source env.sh)"


def test_private_node_leaves_the_global_context_and_signal_handlers_alone_and_closes_its_own():
    rclpy = pytest.importorskip("rclpy", reason=ROS_REASON)
    from poulbot.tooling.ros_context import private_node

    handler = signal.getsignal(signal.SIGINT)
    ros = private_node("_poulbot_test_private_node")
    try:
        assert ros.context.ok() and not rclpy.ok()  # its own context, the default one untouched
        assert ros.node.get_name() == "_poulbot_test_private_node"
        assert ros.executor is not None and ros.node in ros.executor.get_nodes()
        services = {name for name, _types in ros.node.get_service_names_and_types_by_node(
            ros.node.get_name(), ros.node.get_namespace())}
        assert not any(name.endswith("/get_parameters") for name in services)
        assert signal.getsignal(signal.SIGINT) is handler
    finally:
        ros.close()
    assert not ros.context.ok()


def test_private_node_without_an_executor():
    pytest.importorskip("rclpy", reason=ROS_REASON)
    from poulbot.tooling.ros_context import private_node

    ros = private_node("_poulbot_test_no_executor", with_executor=False)
    ros.close()
    assert ros.executor is None and not ros.context.ok()


@pytest.mark.parametrize("reliable, transient", [(True, True), (False, False), (True, False)])
def test_bag_profile_keeps_the_policies_that_decide_matching(reliable, transient):
    pytest.importorskip("rclpy", reason=ROS_REASON)
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    from poulbot.tooling.qos import bag_profile

    zero = QosTime(0, 0)
    qos = Qos(QosHistory.KEEP_LAST, 7, QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
              QosDurability.TRANSIENT_LOCAL if transient else QosDurability.VOLATILE, zero, zero,
              QosLiveliness.SYSTEM_DEFAULT, zero, False)
    profile = bag_profile(qos)
    assert profile.history == HistoryPolicy.KEEP_LAST and profile.depth == 7
    assert profile.reliability == (ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)
    assert profile.durability == (DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)
    keep_all = bag_profile(qos._replace(history=QosHistory.KEEP_ALL, depth=0))  # Qos is a NamedTuple
    assert keep_all.history == HistoryPolicy.KEEP_ALL and keep_all.depth == 1  # rclpy wants a depth >= 1


def test_rclpy_is_imported_only_under_tooling():
    """The core's rclpy-facing code lives in poulbot.tooling (issue 25); everything else is plain Python."""
    import ast
    from pathlib import Path

    import poulbot

    root = Path(poulbot.__file__).parent
    outside = []
    for path in sorted(root.rglob("*.py")):
        if path.relative_to(root).parts[0] == "tooling":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
            outside += [f"{path.relative_to(root)}:{node.lineno}" for name in names if name.split(".")[0] == "rclpy"]
    assert not outside, f"rclpy imported outside poulbot/tooling: {outside}"
