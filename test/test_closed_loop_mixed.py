"""The closed loop with a mixed population (half the chicks imprinted, half not, which stay where they were
released): leading, the robot leaves the non-imprinted chicks behind, so the group lags and spreads, and the
robot waits for it and goes back to fetch it. Simulator -> detector -> tracker -> behaviour, separate processes."""
from __future__ import annotations

import pytest
import yaml

from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph


def test_with_mixed_chicks_the_robot_waits_and_fetches_in_closed_loop(tmp_path):
    from poulbot_msgs.msg import ExperimentEvent

    from poulbot.sim.camera_model import CameraConfig
    from poulbot.tooling.qos import event_qos
    from poulbot.vision.camera_info_yaml import write_calibration

    calibration = write_calibration(tmp_path / "calibration.yaml", CameraConfig().geometry())
    scenario = tmp_path / "mixed_group.yaml"
    scenario.write_text(yaml.safe_dump({"scenario": {
        "name": "mixed_group", "seed": 3,
        "camera": {"width_px": 1032, "height_px": 778, "rate_hz": 10, "height_m": 2.6, "fovy_deg": 64},
        "robots": [{"id": "poulbot1", "x_m": 0.3, "y_m": 0.3, "heading_rad": 0.785}],
        "chicks": {"classes": ["imprinted", "non_imprinted"] * 4, "release": {"x_m": 0.45, "y_m": 0.45,
                                                                            "radius_m": 0.2}}}}))
    sim_time = ["-p", "use_sim_time:=true"]
    commands = {
        "sim": ["poulbot", "run", "poulbot_sim", "mujoco_sim", "--ros-args", "-p", f"scenario:={scenario}", "-p",
                "real_time_factor:=2.0"],
        "detector": ["poulbot", "run", "poulbot_vision", "detector", "--ros-args", "-p",
                     f"calibration_file:={calibration}", *sim_time],
        "tracker": ["poulbot", "run", "poulbot_tracking", "tracker", "--ros-args", *sim_time],
        "behavior": ["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", *sim_time, "-p",
                     "experiment:=leadership_test", "-p", "speed_mps:=0.2", "-p", "fetch_speed_mps:=0.2", "-p",
                     "react_after_s:=2.0", "-p", "wait_timeout_s:=2.0", "-p", "wait_distance_m:=0.5", "-p",
                     "fetch_distance_m:=0.8", "-p", "pose_timeout_s:=1.0", "-p", "tracking_timeout_s:=1.0"],
    }
    events = []
    with process(commands["sim"], tmp_path / "sim.log"), process(commands["detector"], tmp_path / "detector.log"), \
            process(commands["tracker"], tmp_path / "tracker.log"), \
            process(commands["behavior"], tmp_path / "behavior.log"), ros_node("mixed_loop_observer") as ros:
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
