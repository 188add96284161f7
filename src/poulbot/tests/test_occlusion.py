"""The region a robot hides, as the tracker computes it, is the region the foreground detector masks."""
from pathlib import Path

import numpy as np
import pytest

from poulbot.sim.scenario import load_scenario
from poulbot.tracking.occlusion import RobotOcclusion
from poulbot.vision.foreground import ForegroundDetector

SCENARIO = Path(__file__).resolve().parents[3] / "poulbot_sim" / "config" / "scenarios" / "group_test.yaml"


@pytest.mark.parametrize("robot_xy", [(0.6, 0.6), (1.5, 1.5), (2.5, 0.8)])
def test_the_hidden_region_is_where_the_detector_sees_no_foreground(robot_xy):
    """An image that is chick-coloured everywhere, with a robot pose to mask: the 1 cm bins the detector leaves
    empty around the robot are the bins whose centres RobotOcclusion says are hidden (bins on the edge, partly
    masked, may go either way), whether the robot is under the camera or far from its axis."""
    geometry = load_scenario(SCENARIO).camera.geometry()
    detector = ForegroundDetector(geometry)
    image = np.zeros((geometry.height_px, geometry.width_px, 3), np.uint8)
    image[:] = (150, 235, 250)  # BGR of a chick's back: bright, pale, yellowish
    result = detector.detect(image, np.array([[*robot_xy, 0.3]]))
    seen = set(zip(np.floor(np.asarray(result.x_m) / 0.01).astype(int),
                   np.floor(np.asarray(result.y_m) / 0.01).astype(int)))
    first = np.floor((np.asarray(robot_xy) - 0.2) / 0.01).astype(int)
    bins = [(first[0] + i, first[1] + j) for i in range(40) for j in range(40)]
    centres = (np.array(bins) + 0.5) * 0.01  # the detector's bin centres, 40 cm around the robot
    empty = np.array([b not in seen for b in bins])
    occlusion = RobotOcclusion(tuple(geometry.centre_m), robot_radius_m=detector.robot_mask_radius_m,
                               robot_height_m=detector.robot_height_m, feature_height_m=detector.feature_height_m)
    hidden = occlusion.hidden(centres, np.array([robot_xy]))
    assert empty.sum() > 200  # the robot masks ~ 230 bins (its 8.6 cm radius)
    agree = np.mean(empty == hidden)
    overlap = np.sum(empty & hidden) / np.sum(empty | hidden)
    assert agree > 0.97 and overlap > 0.9, (agree, overlap, empty.sum(), hidden.sum())


def test_a_robot_far_from_the_camera_hides_more_floor_on_its_far_side():
    occlusion = RobotOcclusion((1.5, 1.5, 2.6))
    robot = np.array([[0.5, 0.5]])
    away = np.array([-1.0, -1.0]) / np.sqrt(2)
    # Beyond its 8.6 cm body, 9.5 cm from its centre, is masked on the side away from the camera; on the side
    # towards it the mask ends about 10.7 cm out (the foot ring, seen at 4 cm up, is displaced towards the camera)
    assert occlusion.hidden(robot[0] + 0.095 * away, robot)
    assert occlusion.hidden(robot[0] - 0.095 * away, robot) and not occlusion.hidden(robot[0] - 0.115 * away, robot)
    assert not occlusion.hidden(robot[0] + 0.2 * away, robot)
    with pytest.raises(ValueError, match="camera height"):
        RobotOcclusion((1.5, 1.5, 0.1))


def test_the_hidden_test_is_the_union_of_the_discs_between_the_two_rings_for_any_points():
    """`hidden` tests only the points within reach of a robot: it must give what testing every point against the
    nine discs between the foot ring and the top ring gives, for points in clumps of any shape, near and far,
    with several robots, one of them at the arena's corner (where the top ring is pushed farthest)."""
    occlusion = RobotOcclusion((1.5, 1.5, 2.6))
    robots = np.array([[0.05, 0.05], [1.4, 1.6], [2.2, 0.7]])
    rng = np.random.default_rng(7)
    points = np.concatenate([robots[rng.integers(0, 3, 6000)] + rng.uniform(-0.25, 0.25, (6000, 2)),
                             rng.uniform(0.0, 3.0, (2000, 2))]).reshape(40, 200, 2)
    foot, foot_r, top, top_r = occlusion.discs(robots)
    along = np.linspace(0.0, 1.0, 9)[None, :, None]
    centres = foot[:, None, :] + along * (top - foot)[:, None, :]
    radii = foot_r[:, None] + along[..., 0] * (top_r - foot_r)[:, None]
    brute = np.any(np.linalg.norm(points[:, :, None, None, :] - centres, axis=-1) <= radii, axis=(-2, -1))
    hidden = occlusion.hidden(points, robots)
    assert hidden.shape == (40, 200) and 500 < hidden.sum() < 4000
    assert np.array_equal(hidden, brute)
    assert not occlusion.hidden(np.zeros((0, 2)), robots).size and not occlusion.hidden(points, np.zeros((0, 2))).any()
