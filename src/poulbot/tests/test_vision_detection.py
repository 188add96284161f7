"""Robot markers and chick foreground on simulated frames, against the simulator's ground truth (true poses,
and per-pixel labels of what each pixel shows)."""
import dataclasses
import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from poulbot.behavior.random_walk import RandomWalk  # noqa: E402
from poulbot.sim.camera_model import CameraConfig  # noqa: E402
from poulbot.sim.mujoco_arena import MujocoArena  # noqa: E402
from poulbot.sim.scenario import RobotSpec, Scenario  # noqa: E402
from poulbot.vision.foreground import ForegroundDetector, fit_background  # noqa: E402
from poulbot.vision.robot_markers import (STATUS_NOT_FOUND, STATUS_OK, STATUS_PARTIAL, RobotMarkerDetector,  # noqa: E402
                                          RobotModel, fit_rigid_2d)


def make(scenario: Scenario):
    arena = MujocoArena(scenario)
    geometry = scenario.camera.geometry()
    models = [RobotModel(r.robot_id, np.array(r.marker_colours)) for r in scenario.robots]
    return arena, RobotMarkerDetector(geometry, models), ForegroundDetector(geometry)


def group(**changes) -> Scenario:
    base = Scenario(name="vision", seed=2, chick_count=10, release_m=(0.8, 0.8), release_radius_m=0.3,
                    robots=[RobotSpec("poulbot1", (0.6, 0.6), 0.5)])
    return dataclasses.replace(base, **changes)


def drive(arena, walks, frames):
    for _ in range(frames):
        for (robot_id, walk), pose in zip(walks.items(), arena.robot_poses()):
            arena.set_command(robot_id, *walk.update(pose, 0.1))
        arena.step_frame()
        yield arena.render()


def heading_error_deg(a, b):
    return abs(np.degrees(np.arctan2(np.sin(a - b), np.cos(a - b))))


@pytest.mark.parametrize("distortion", [(0, 0, 0, 0, 0), (-0.2, 0.05, 0.0, 0.0, 0.0)], ids=["pinhole", "distorted"])
def test_robot_pose_within_2_mm_and_1_degree_over_a_run(distortion):
    arena, robots, _ = make(group(camera=CameraConfig(distortion=distortion)))
    position_errors, heading_errors = [], []
    for image in drive(arena, {"poulbot1": RandomWalk(seed=3, speed_mps=0.15)}, 80):
        (result,) = robots.detect(image)
        truth = arena.robot_poses()[0]
        assert result.status == STATUS_OK and result.markers_seen == 3
        position_errors.append(np.hypot(*(result.pose[:2] - truth[:2])))
        heading_errors.append(heading_error_deg(result.pose[2], truth[2]))
        assert result.fit_residual_m < 0.003
    assert np.mean(position_errors) < 0.002, f"mean position error {np.mean(position_errors) * 1000:.2f} mm"
    assert np.mean(heading_errors) < 1.0, f"mean heading error {np.mean(heading_errors):.2f} deg"
    arena.close()


def test_each_robot_is_told_apart_by_its_colour_set():
    scenario = group(robots=[RobotSpec("poulbot1", (0.6, 0.6), 0.5), RobotSpec("poulbot2", (2.2, 2.0), 2.5,
                                                                         ((1.0, 0.0, 1.0), (0.0, 0.9, 0.9), (1.0, 0.45, 0.0)))])
    arena, robots, _ = make(scenario)
    for image in drive(arena, {"poulbot1": RandomWalk(seed=1), "poulbot2": RandomWalk(seed=2)}, 20):
        results = robots.detect(image)
        for result, truth in zip(results, arena.robot_poses()):
            assert result.status == STATUS_OK
            assert np.hypot(*(result.pose[:2] - truth[:2])) < 0.004
    assert [r.robot_id for r in results] == ["poulbot1", "poulbot2"]
    arena.close()


def test_a_robot_with_a_hidden_marker_is_reported_partial_not_guessed():
    arena, robots, _ = make(group(chick_count=0))
    image = arena.render()
    assert robots.detect(image)[0].status == STATUS_OK
    # Paint the rear-right marker like the top board: as if a chick's head hid it.
    geom = arena._mj.mj_name2id(arena.model, arena._mj.mjtObj.mjOBJ_GEOM, "poulbot1_marker2")
    arena.model.geom_rgba[geom] = [0.12, 0.12, 0.14, 1.0]
    (result,) = robots.detect(arena.render())
    assert result.status == STATUS_PARTIAL and result.markers_seen == 2
    assert list(result.marker_visible) == [True, True, False]
    assert np.all(np.isnan(result.pose)) and np.isnan(result.fit_residual_m)
    # Seen markers are still reported where they are (at marker height).
    assert np.all(np.isfinite(result.marker_positions_m[:2])) and np.all(np.isnan(result.marker_positions_m[2]))
    empty = np.zeros_like(image)
    assert robots.detect(empty)[0].status == STATUS_NOT_FOUND
    arena.close()


def test_rigid_fit_recovers_a_known_pose_and_its_residual():
    model = np.array([[0.045, 0.0], [-0.035, 0.035], [-0.035, -0.035]])
    c, s = np.cos(1.2), np.sin(1.2)
    observed = model @ np.array([[c, -s], [s, c]]).T + [1.0, 2.0]
    pose, residual = fit_rigid_2d(model, observed)
    np.testing.assert_allclose(pose, [1.0, 2.0, 1.2], atol=1e-12)
    assert residual < 1e-12
    observed[0] += [0.003, 0.0]
    assert 0.0005 < fit_rigid_2d(model, observed)[1] < 0.003


def test_foreground_covers_every_visible_chick_and_nothing_of_the_robot_or_walls():
    arena, robots, foreground = make(group(chick_count=12, release_m=(0.7, 0.7), release_radius_m=0.15))
    frames = 0
    for image in drive(arena, {"poulbot1": RandomWalk(seed=4, speed_mps=0.12)}, 60):
        labels = arena.render_labels()
        poses = np.array([r.pose for r in robots.detect(image) if r.status == STATUS_OK])
        result = foreground.detect(image, poses)
        height, width = result.mask.shape
        # Labels of the 2 x 2 full-resolution pixels behind each downsampled pixel.
        blocks = labels[:2 * height, :2 * width].reshape(height, 2, width, 2).transpose(0, 2, 1, 3).reshape(
            height, width, 4)
        mask = result.mask > 0
        assert not (mask & np.all((blocks >= 1000) & (blocks < 2000), axis=2)).any(), "robot pixels in foreground"
        assert not (mask & np.all(blocks == 2000, axis=2)).any(), "wall pixels in foreground"
        assert not (mask & np.all(blocks == -1, axis=2)).any(), "floor pixels in foreground"
        for chick in range(12):
            seen = np.all(blocks == chick, axis=2)
            if seen.sum() >= 5:  # visible: at least a few whole downsampled pixels of it
                assert (mask & seen).sum() >= 0.45 * seen.sum(), f"chick {chick} poorly covered"
        points = np.column_stack([result.x_m, result.y_m])
        assert 50 < len(points) < 5000  # binned: hundreds of points, not a million pixels
        assert np.all((points > 0) & (points < 3))
        frames += 1
    assert frames == 60
    # The blobs sit on the chicks: every blob within 4 cm of a chick (touching chicks make one blob).
    chicks = arena.chick_positions()
    for blob in result.blobs:
        assert np.linalg.norm(chicks - [blob.x_m, blob.y_m], axis=1).min() < 0.04
        assert 0 < blob.compactness <= 1 and blob.area_m2 > 5e-4
    arena.close()


def test_background_mode_finds_what_differs_from_the_scene_median():
    config = CameraConfig(width_px=200, height_px=150, fovy_deg=64.0)
    rng = np.random.default_rng(0)
    frames = []
    for _ in range(9):
        frame = np.full((150, 200, 3), 200, np.uint8)  # a bright floor with dark animals (like the zebrafish)
        x, y = rng.integers(60, 140), rng.integers(40, 110)
        frame[y - 3:y + 3, x - 3:x + 3] = 40
        frames.append(frame)
    background = fit_background(frames)
    assert np.all(background == 200)
    detector = ForegroundDetector(config.geometry(), mode="background", background=background, downsample=1)
    result = detector.detect(frames[-1])
    # One 6 x 6 animal, whole: not fitted, the detector has measured no thickness to open by.
    assert len(result.blobs) == 1 and result.pixel_count == 36
    with pytest.raises(ValueError, match="needs a background image"):
        ForegroundDetector(config.geometry(), mode="background")
