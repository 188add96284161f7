"""The closed loop, every link a separate process over DDS: simulator (camera, robot, 8 chicks) -> detector ->
tracker -> behaviour (the leadership test) -> simulator. The robot leaves corner A and either reaches its goal
corner or reacts to the group (waits or fetches); the experiment's events arrive; the simulator's
`<robot>/state` carries the behaviour the node reports."""
from __future__ import annotations

import math

import pytest

from test.helpers.closed_loop import closed_loop
from test.helpers.ros_testing import ros_node

pytestmark = pytest.mark.graph


def test_the_robot_leads_a_leadership_trial_in_closed_loop(tmp_path):
    from poulbot_msgs.msg import BehaviorStatus, ExperimentEvent, GroundTruthAgentArray, RobotState

    from poulbot.tooling.qos import event_qos, state_qos

    # One short trial of the leadership test: the goal corner 1.4 m in from B's walls (1.8 m from the start), at
    # the speed cap; perception may lag a little more in sim seconds when the simulation runs faster than real
    # time on a loaded machine.
    behavior = {"trials": 1, "corner_inset_m": 1.4, "speed_mps": 0.2, "react_after_s": 3.0, "pose_timeout_s": 1.0,
                "tracking_timeout_s": 1.0}
    events, statuses, states, robot_path = [], [], [], []

    def on_truth(message):
        robot = next(a for a in message.agents if a.kind == a.KIND_ROBOT)
        robot_path.append((robot.x_m, robot.y_m))

    with closed_loop(tmp_path, "group_test", behavior), ros_node("closed_loop_observer") as ros:
        ros.node.create_subscription(ExperimentEvent, "experiment/events", events.append, event_qos())
        ros.node.create_subscription(BehaviorStatus, "behavior/status", statuses.append, state_qos(depth=50))
        ros.node.create_subscription(RobotState, "poulbot1/state", states.append, state_qos(depth=50))
        ros.node.create_subscription(GroundTruthAgentArray, "sim/ground_truth", on_truth, state_qos(depth=50))

        def changes_to():
            return [next((kv.value for kv in e.data if kv.key == "to"), "") for e in events
                    if e.type == ExperimentEvent.TYPE_BEHAVIOR_CHANGE]

        def trial_done():
            return any(e.type == ExperimentEvent.TYPE_TRIAL_END and "done" in e.description for e in events)

        def left_a():
            return robot_path and math.dist(robot_path[0], robot_path[-1]) > 0.3

        ros.spin_until(lambda: left_a() and (trial_done() or {"waiting", "fetching"} & set(changes_to())), 60.0,
                       f"the robot leaving A, then reaching its goal or waiting for / fetching the group "
                       f"(logs in {tmp_path})")
        ros.spin_until(lambda: any(s.behavior in ("goal_following", "wait", "fetch", "rest", "stop")
                                   for s in states), 10.0, "the behaviour in poulbot1/state")

    kinds = [e.type for e in events]
    assert kinds[:3] == [ExperimentEvent.TYPE_SESSION_START, ExperimentEvent.TYPE_TRIAL_START,
                         ExperimentEvent.TYPE_BEHAVIOR_CHANGE], [e.description for e in events[:5]]
    assert all(e.experiment == "leadership_test" and e.session_id.endswith("_leadership_test") for e in events)
    assert any(s.phase == "leading" and s.active_primitive == "goal_following" and s.running for s in statuses)
    assert statuses[-1].trials_total == 1
    # The robot went towards B (the diagonal position rose), not anywhere.
    (x0, y0), (x1, y1) = robot_path[0], max(robot_path, key=lambda p: p[0] + p[1])
    assert (x1 + y1) - (x0 + y0) > 0.4
    print(f"closed loop: {len(events)} events: " + "; ".join(e.description for e in events
                                                             if e.type != ExperimentEvent.TYPE_CALL))
