"""The leadership experiment in closed loop, every link a separate process (simulator -> detector -> tracker ->
behaviour -> simulator), with 8 imprinted chicks: the robot completes 3 trials back and forth on the A-B
diagonal and the group's centre follows it. The correlation of the two diagonal positions and the lag are
printed, and the paper's Fig. 8 is written (diagonal.png in the test's folder)."""
from __future__ import annotations

import numpy as np
import pytest

from poulbot.tooling.stamps import stamp_to_s
from test.helpers.closed_loop import closed_loop, write_scenario
from test.helpers.ros_testing import ros_node

pytestmark = pytest.mark.graph

TRIALS = 3


# A trial back towards A starts among the chicks that followed the robot to B: pressed against its bumper they
# make it creep (the safety layer's chick-in-front rule), so a leg takes 15 s to a few minutes of sim time.
@pytest.mark.timeout(600)
def test_eight_imprinted_chicks_follow_the_robot_over_three_trials(tmp_path):
    from poulbot_msgs.msg import ExperimentEvent, GroundTruthAgentArray

    from poulbot.analysis.leadership import leadership_from_series, plot_diagonal
    from poulbot.tooling.qos import event_qos, state_qos

    scenario = write_scenario(tmp_path, "imprinted_group", 5, ["imprinted"] * 8, robot_xy=(0.75, 0.75),
                              release_xy=(0.6, 0.6))
    # Three legs between corners 0.9 m in from the walls (1.7 m apart on the diagonal), short rests, at twice
    # real time; perception may lag a little more in sim seconds on a loaded machine, hence the timeouts.
    behavior = {"trials": TRIALS, "corner_inset_m": 0.9, "speed_mps": 0.12, "rest_s": 2.0, "pose_timeout_s": 1.0,
                "tracking_timeout_s": 1.0}
    events, times, robot_xy, group_xy = [], [], [], []

    def on_truth(message):
        robot = next(a for a in message.agents if a.kind == a.KIND_ROBOT)
        chicks = np.array([(a.x_m, a.y_m) for a in message.agents if a.kind == a.KIND_CHICK])
        times.append(stamp_to_s(message.header.stamp))
        robot_xy.append((robot.x_m, robot.y_m))
        group_xy.append(chicks.mean(axis=0))

    with closed_loop(tmp_path, scenario, behavior), ros_node("trials_observer") as ros:
        ros.node.create_subscription(ExperimentEvent, "experiment/events", events.append, event_qos())
        ros.node.create_subscription(GroundTruthAgentArray, "sim/ground_truth", on_truth, state_qos(depth=50))

        def trials_done():
            return sum(1 for e in events if e.type == ExperimentEvent.TYPE_TRIAL_END)

        ros.spin_until(lambda: trials_done() >= TRIALS, 480.0,
                       f"{TRIALS} trials done (logs in {tmp_path})")

    result = leadership_from_series(times, robot_xy, group_xy)
    plot_diagonal(result, tmp_path / "diagonal.png", title=f"{TRIALS} leadership trials in closed loop")
    ends = [e.description for e in events if e.type == ExperimentEvent.TYPE_TRIAL_END]
    changes = sum(1 for e in events if e.type == ExperimentEvent.TYPE_BEHAVIOR_CHANGE)
    print(f"{TRIALS} trials in {times[-1] - times[0]:.0f} sim s: {ends}; {changes} behaviour changes; robot-group "
          f"diagonal correlation {result.correlation:.3f}; the group follows {result.lag_s:.1f} s behind (velocity "
          f"correlation {result.lag_correlation:.3f}); Fig. 8 in {tmp_path / 'diagonal.png'}")
    assert all("done" in end for end in ends[:TRIALS]), ends
    # The robot went back and forth: its diagonal position spans most of the 1.7 m between the corners.
    from poulbot.arena import Arena

    diagonal = Arena().diagonal_projection(np.array(robot_xy))
    assert diagonal.max() - diagonal.min() > 1.3
    # The group follows: its diagonal position goes with the robot's, a little behind.
    assert result.correlation > 0.8 and result.lag_correlation > 0.5
    assert 0.0 <= result.lag_s < 10.0
