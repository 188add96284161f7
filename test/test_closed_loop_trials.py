"""The leadership experiment in closed loop, every link a separate process (simulator -> detector -> tracker ->
behaviour -> simulator), with 8 imprinted chicks: the robot completes 3 trials back and forth on the A-B
diagonal and the group's centre follows it. The correlation of the two diagonal positions and the lag are
printed, and the paper's Fig. 8 is written (diagonal.png in the test's folder)."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph

TRIALS = 3


# A trial back towards A starts among the chicks that followed the robot to B: pressed against its bumper they
# make it creep (the safety layer's chick-in-front rule), so a leg takes 15 s to a few minutes of sim time.
@pytest.mark.timeout(600)
def test_eight_imprinted_chicks_follow_the_robot_over_three_trials(tmp_path):
    from poulbot_msgs.msg import ExperimentEvent, GroundTruthAgentArray

    from poulbot.analysis.leadership import leadership_from_series, plot_diagonal
    from poulbot.sim.camera_model import CameraConfig
    from poulbot.tooling.qos import event_qos, state_qos
    from poulbot.vision.camera_info_yaml import write_calibration

    calibration = write_calibration(tmp_path / "calibration.yaml", CameraConfig().geometry())
    scenario = tmp_path / "imprinted_group.yaml"
    scenario.write_text(yaml.safe_dump({"scenario": {
        "name": "imprinted_group", "seed": 5,
        "camera": {"width_px": 1032, "height_px": 778, "rate_hz": 10, "height_m": 2.6, "fovy_deg": 64},
        "robots": [{"id": "poulbot1", "x_m": 0.75, "y_m": 0.75, "heading_rad": 0.785}],
        "chicks": {"classes": ["imprinted"] * 8, "release": {"x_m": 0.6, "y_m": 0.6, "radius_m": 0.2}}}}))
    sim_time = ["-p", "use_sim_time:=true"]
    # Three legs between corners 0.9 m in from the walls (1.7 m apart on the diagonal), short rests, at twice
    # real time; perception may lag a little more in sim seconds on a loaded machine, hence the timeouts.
    commands = {
        "sim": ["poulbot", "run", "poulbot_sim", "mujoco_sim", "--ros-args", "-p", f"scenario:={scenario}", "-p",
                "real_time_factor:=2.0"],
        "detector": ["poulbot", "run", "poulbot_vision", "detector", "--ros-args", "-p",
                     f"calibration_file:={calibration}", *sim_time],
        "tracker": ["poulbot", "run", "poulbot_tracking", "tracker", "--ros-args", *sim_time],
        "behavior": ["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", *sim_time, "-p",
                     "experiment:=leadership_test", "-p", f"trials:={TRIALS}", "-p", "corner_inset_m:=0.9", "-p",
                     "speed_mps:=0.12", "-p", "rest_s:=2.0", "-p", "pose_timeout_s:=1.0", "-p",
                     "tracking_timeout_s:=1.0"],
    }
    events, times, robot_xy, group_xy = [], [], [], []

    def on_truth(message):
        robot = next(a for a in message.agents if a.kind == a.KIND_ROBOT)
        chicks = np.array([(a.x_m, a.y_m) for a in message.agents if a.kind == a.KIND_CHICK])
        times.append(message.header.stamp.sec + message.header.stamp.nanosec * 1e-9)
        robot_xy.append((robot.x_m, robot.y_m))
        group_xy.append(chicks.mean(axis=0))

    with process(commands["sim"], tmp_path / "sim.log"), process(commands["detector"], tmp_path / "detector.log"), \
            process(commands["tracker"], tmp_path / "tracker.log"), \
            process(commands["behavior"], tmp_path / "behavior.log"), ros_node("trials_observer") as ros:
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
