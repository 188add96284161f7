"""The analysis on a bag recorded from the running graph: the kinematic arena, ideal perception, the group
statistics and the behaviour node running the leadership test, separate processes over DDS, recorded by
`poulbot bag record`. The recording loads into trajectories (chicks, robot, the behaviour's events), and the
leadership measures show the group following the robot along the A->B diagonal, with the Fig. 8 plot saved."""
from __future__ import annotations

import re

import numpy as np
import pytest

from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph


def test_a_bag_recorded_from_the_graph_gives_the_leadership_report(tmp_path):
    from poulbot_msgs.msg import ExperimentEvent

    from poulbot.analysis.leadership import leadership, plot_diagonal
    from poulbot.analysis.trajectories import load_recording
    from poulbot.tooling.qos import event_qos

    sim_time = ["-p", "use_sim_time:=true"]
    commands = {
        "sim": ["poulbot", "run", "poulbot_sim", "arena_sim", "--ros-args", "-p", "seed:=3", "-p",
                "real_time_factor:=4.0"],
        "perception": ["poulbot", "run", "poulbot_sim", "ground_truth_perception", "--ros-args", *sim_time],
        "group": ["poulbot", "run", "poulbot_tracking", "group_stats", "--ros-args", *sim_time],
        "behavior": ["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", *sim_time, "-p",
                     "experiment:=leadership_test", "-p", "trials:=1", "-p", "corner_inset_m:=0.9", "-p",
                     "speed_mps:=0.15", "-p", "react_after_s:=3.0", "-p", "wait_timeout_s:=4.0",
                     "-p", "pose_timeout_s:=1.0", "-p", "tracking_timeout_s:=1.0"],
        "record": ["poulbot", "bag", "record", "-o", str(tmp_path / "group_bag"), "tracking/chicks",
                   "vision/robots", "experiment/events", "sim/ground_truth"],
    }
    events = []
    with process(commands["sim"], tmp_path / "sim.log"), \
            process(commands["perception"], tmp_path / "perception.log"), \
            process(commands["group"], tmp_path / "group_stats.log"), \
            process(commands["record"], tmp_path / "record.log"), ros_node("analysis_bag_observer") as ros:
        ros.node.create_subscription(ExperimentEvent, "experiment/events", events.append, event_qos())
        # The recorder subscribes first, so that the behaviour's first events are in the bag.
        ros.spin_until(lambda: (tmp_path / "group_bag").exists(), 20.0, "the recorder starting")
        with process(commands["behavior"], tmp_path / "behavior.log"):
            ros.spin_until(lambda: any(e.type == ExperimentEvent.TYPE_SESSION_END for e in events), 60.0,
                           f"the leadership trial ending (logs in {tmp_path})")
        # The recorder takes the last events a little after us (more so on a loaded machine): stop it once its
        # status line counts them all.
        seen = len(events)

        def recorded_events() -> int:
            counts = re.findall(r"/experiment/events (\d+) msgs", (tmp_path / "record.log").read_text())
            return int(counts[-1]) if counts else 0

        ros.spin_until(lambda: recorded_events() >= seen, 20.0, f"the recorder counting the {seen} events")
    recording = load_recording(tmp_path / "group_bag")
    assert recording.robot_ids == ["poulbot1"] and len(recording.chick_ids) == 8
    assert set(recording.chick_classes.values()) <= {1, 2, 3} and len(recording.chick_classes) == 8
    kinds = [e.kind for e in recording.events]
    assert "session_start" in kinds and "session_end" in kinds and "behavior_change" in kinds
    result = leadership(recording)
    figure = plot_diagonal(result, tmp_path / "fig8_recorded.png")
    print(f"\nrecorded bag: {recording.duration_s:.1f} s, {len(recording.time_s)} frames; correlation "
          f"{result.correlation:.3f}, lag {result.lag_s:.1f} s; episodes {result.summary()['episodes']}; "
          f"Fig. 8 in {figure}")
    assert figure.stat().st_size > 20_000
    assert result.episodes and result.episodes[0].state == "leading"
    # The first chick frames may come before the robot's first pose (NaN there), so compare seen positions.
    seen = result.robot_diagonal_m[np.isfinite(result.robot_diagonal_m)]
    assert len(seen) > 0.9 * len(result.robot_diagonal_m)
    assert seen[-1] - seen[0] > 0.5   # led towards B
    assert result.correlation > 0.5 and -2.0 <= result.lag_s <= 10.0
