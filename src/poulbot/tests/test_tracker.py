"""The tracker on simulated frames through the real vision: every chick gets one track, identities persist,
a chick hidden by the robot keeps its identity; manual corrections apply from their time on."""
import dataclasses
import os

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

os.environ.setdefault("MUJOCO_GL", "egl")

from poulbot.behavior.random_walk import RandomWalk  # noqa: E402
from poulbot.sim.mujoco_arena import MujocoArena  # noqa: E402
from poulbot.sim.scenario import RobotSpec, Scenario  # noqa: E402
from poulbot.evaluation.sequences import blob_rows  # noqa: E402
from poulbot.tracking.tracker import CONFIRMED, COASTING, LOST, ChickTracker, Correction  # noqa: E402
from poulbot.vision.foreground import ForegroundDetector  # noqa: E402
from poulbot.vision.robot_markers import STATUS_OK, RobotMarkerDetector, RobotModel  # noqa: E402


def run(scenario: Scenario, frames: int, speed=0.1):
    arena = MujocoArena(scenario)
    geometry = scenario.camera.geometry()
    robots = RobotMarkerDetector(geometry, [RobotModel(r.robot_id, np.array(r.marker_colours)) for r in scenario.robots])
    foreground = ForegroundDetector(geometry)
    tracker = ChickTracker()
    walk = RandomWalk(seed=scenario.seed, speed_mps=speed)
    history = []
    for _ in range(frames):
        arena.set_command("poulbot1", *walk.update(arena.robot_poses()[0], 0.1))
        arena.step_frame()
        image = arena.render()
        poses = np.array([r.pose for r in robots.detect(image) if r.status == STATUS_OK]).reshape(-1, 3)
        result = foreground.detect(image, poses)
        tracks = tracker.update(arena.time_s, np.column_stack([result.x_m, result.y_m]), result.weight,
                                blob_rows(result.blobs), poses[:, :2])
        history.append((arena.ground_truth(), {t.track_id: t.position.copy() for t in tracks
                                               if t.status in (CONFIRMED, COASTING)}))
    arena.close()
    return tracker, history


def match(truth_positions, tracks: dict, gate_m=0.05):
    """Hungarian matching of true chicks to tracks within a gate: {chick index: track id}."""
    if not tracks:
        return {}
    ids = list(tracks)
    cost = np.linalg.norm(truth_positions[:, None] - np.array([tracks[i] for i in ids])[None], axis=2)
    rows, cols = linear_sum_assignment(cost)
    return {int(r): ids[c] for r, c in zip(rows, cols) if cost[r, c] < gate_m}


def test_spread_out_chicks_each_get_one_persistent_track():
    scenario = Scenario(name="t", seed=3, chick_count=5, chick_classes=[2] * 5, release_m=(1.5, 1.5),
                        release_radius_m=0.5, robots=[RobotSpec("poulbot1", (0.4, 2.6), 0.0)])
    tracker, history = run(scenario, 60)
    switches, matched, truths = 0, 0, 0
    last = {}
    for truth, tracks in history[5:]:
        assignment = match(truth.chick_positions, tracks)
        matched += len(assignment)
        truths += len(truth.chick_positions)
        for chick, track_id in assignment.items():
            if chick in last and last[chick] != track_id:
                switches += 1
            last[chick] = track_id
    assert matched / truths > 0.97, f"matched {matched} of {truths}"
    assert switches == 0
    confirmed = [t for t in tracker.tracks.values() if t.status in (CONFIRMED, COASTING)]
    assert len(confirmed) == 5


def test_corrections_apply_from_their_time_on():
    scenario = Scenario(name="t", seed=4, chick_count=2, chick_classes=[2, 2], release_m=(1.5, 1.5),
                        release_radius_m=0.4, robots=[RobotSpec("poulbot1", (0.4, 2.6), 0.0)])
    tracker, history = run(scenario, 10)
    a, b = [t.track_id for t in tracker.tracks.values() if t.status == CONFIRMED][:2]
    pa, pb = tracker.tracks[a].position.copy(), tracker.tracks[b].position.copy()
    tracker.correct(Correction("swap", from_s=tracker.time_s, track_id=a, other_track_id=b))
    np.testing.assert_allclose(tracker.tracks[a].position, pb)
    np.testing.assert_allclose(tracker.tracks[b].position, pa)
    future = Correction("delete", from_s=tracker.time_s + 1.0, track_id=a)
    tracker.correct(future)
    assert tracker.tracks[a].status != LOST  # not yet
    tracker.update(tracker.time_s + 1.0, np.zeros((0, 2)), np.zeros(0))
    assert tracker.tracks[a].status == LOST
    with pytest.raises(KeyError, match="no track 999"):
        tracker.correct(Correction("move", from_s=0.0, track_id=999, position=(1.0, 1.0)))
