"""Two runs of the sim node with one seed give identical frames and ground truth, frame for frame, seen
from another process."""
from __future__ import annotations

import hashlib

import pytest

from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph
FRAMES = 25
# Each run is recorded up to this sim time, not just for FRAMES frames: the subscriber may match a run late
# (discovery on a loaded machine takes seconds of sim time at 3x), and two runs recorded for their first 25
# frames seen then need not overlap at all.
UNTIL_NS = 12 * 10**9


def record(tmp_path, run: str, seed: int) -> tuple[dict, dict]:
    from poulbot_msgs.msg import GroundTruthAgentArray
    from sensor_msgs.msg import Image

    from poulbot.tooling.qos import sensor_qos, state_qos

    frames, truths = {}, {}

    def stamp(message):
        return message.header.stamp.sec * 10**9 + message.header.stamp.nanosec

    command = ["poulbot", "run", "poulbot_sim", "mujoco_sim", "--ros-args", "-p", "scenario:=group_test",
               "-p", f"seed:={seed}", "-p", "real_time_factor:=3.0", "-p", "camera_width_px:=516",
               "-p", "camera_height_px:=389"]
    with ros_node(f"determinism_{run}") as ros:
        ros.node.create_subscription(Image, "camera/image_raw",
                                     lambda m: frames.setdefault(stamp(m), hashlib.sha256(bytes(m.data)).hexdigest()),
                                     sensor_qos(depth=50))
        ros.node.create_subscription(
            GroundTruthAgentArray, "sim/ground_truth",
            lambda m: truths.setdefault(stamp(m), [(a.name, a.x_m, a.y_m, a.heading_rad) for a in m.agents]),
            state_qos(depth=100))
        with process(command, tmp_path / f"sim_{run}.log"):
            ros.spin_until(lambda: len(truths) >= FRAMES and len(frames) >= FRAMES and min(max(truths), max(frames))
                           >= UNTIL_NS, 90.0, f"{FRAMES} frames and {UNTIL_NS / 1e9:.0f} s of sim time ({run})")
    return frames, truths


def test_one_seed_gives_the_same_run_frame_for_frame(tmp_path):
    frames_a, truth_a = record(tmp_path, "a", seed=11)
    frames_b, truth_b = record(tmp_path, "b", seed=11)
    common = sorted(set(frames_a) & set(frames_b))
    assert len(common) >= FRAMES - 5, "too few frames seen in both runs to compare"
    assert [frames_a[s] for s in common] == [frames_b[s] for s in common]
    common_truth = sorted(set(truth_a) & set(truth_b))
    assert len(common_truth) >= FRAMES - 5
    assert [truth_a[s] for s in common_truth] == [truth_b[s] for s in common_truth]
    # And the frames are not all alike (the chicks move): the comparison had something to compare.
    assert len({frames_a[s] for s in common}) > 5

    frames_c, truth_c = record(tmp_path, "c", seed=12)
    shared = sorted(set(truth_a) & set(truth_c))
    assert truth_a[shared[-1]] != truth_c[shared[-1]]
