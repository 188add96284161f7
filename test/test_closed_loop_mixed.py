"""The closed loop with a mixed population (half the chicks imprinted, half not, which stay where they were
released): leading, the robot leaves the non-imprinted chicks behind, so the group lags and spreads, and the
robot waits for it and goes back to fetch it. Simulator -> detector -> tracker -> behaviour, separate processes."""
from __future__ import annotations

import pytest

from test.helpers.closed_loop import closed_loop, write_scenario
from test.helpers.ros_testing import ros_node

pytestmark = pytest.mark.graph


def test_with_mixed_chicks_the_robot_waits_and_fetches_in_closed_loop(tmp_path):
    from poulbot_msgs.msg import ExperimentEvent

    from poulbot.tooling.qos import event_qos

    scenario = write_scenario(tmp_path, "mixed_group", 3, ["imprinted", "non_imprinted"] * 4)
    behavior = {"speed_mps": 0.2, "fetch_speed_mps": 0.2, "react_after_s": 2.0, "wait_timeout_s": 2.0,
                "wait_distance_m": 0.5, "fetch_distance_m": 0.8, "pose_timeout_s": 1.0, "tracking_timeout_s": 1.0}
    events = []
    with closed_loop(tmp_path, scenario, behavior), ros_node("mixed_loop_observer") as ros:
        ros.node.create_subscription(ExperimentEvent, "experiment/events", events.append, event_qos())

        def entered(state):
            return sum(1 for e in events if e.type == ExperimentEvent.TYPE_BEHAVIOR_CHANGE
                       and any(kv.key == "to" and kv.value == state for kv in e.data))

        ros.spin_until(lambda: entered("waiting") >= 1 and entered("fetching") >= 1, 60.0,
                       f"the robot waiting for and fetching the group (logs in {tmp_path})")
    crossed = [next(kv.value for kv in e.data if kv.key == "threshold") for e in events
               if e.type == ExperimentEvent.TYPE_THRESHOLD_CROSSED]
    print(f"mixed group: waiting x{entered('waiting')}, fetching x{entered('fetching')}, thresholds crossed: "
          f"{crossed}")
    assert "group_far" in crossed  # what sends it back to fetch
    assert {"group_lagging", "group_dispersed"} & set(crossed)  # what makes it wait
    assert any(e.type == ExperimentEvent.TYPE_CALL for e in events)  # waiting and fetching call the group
