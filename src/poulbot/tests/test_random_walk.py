"""Random walk: cruising, random turns, turning back from the walls, and staying in the arena."""
import numpy as np
import pytest

from poulbot.arena import Arena
from poulbot.behavior.random_walk import RandomWalk
from poulbot.robot.body import ROBOT_RADIUS_M
from poulbot.sim.diff_drive import DiffDriveBase

DT = 0.05
CENTRE = np.array([1.5, 1.5])


def _drive(walk, base, seconds, **step_kwargs):
    """Integrate `walk` on `base`; return the (x, y, heading) poses after each step."""
    poses = []
    for _ in range(int(round(seconds / DT))):
        base.command(*walk.update(base.pose, DT))
        base.step(DT, **step_kwargs)
        poses.append(base.pose.copy())
    return np.array(poses)


def _bearing_error(pose):
    to_centre = np.arctan2(CENTRE[1] - pose[1], CENTRE[0] - pose[0])
    return np.arctan2(np.sin(to_centre - pose[2]), np.cos(to_centre - pose[2]))


@pytest.mark.parametrize("speed", [0.08, 0.15])
def test_cruises_at_the_set_speed_in_open_space(speed):
    walk = RandomWalk(speed_mps=speed, seed=3)
    twists = np.array([walk.update(np.array([1.5, 1.5, h]), DT) for h in np.linspace(-3, 3, 2000)])
    np.testing.assert_allclose(twists[:, 0], speed)
    assert set(np.unique(twists[:, 1]).tolist()) <= {-walk.turn_rate_radps, 0.0, walk.turn_rate_radps}


def test_random_turns_happen_at_random_times_in_both_directions():
    walk = RandomWalk(seed=1)
    angular = np.array([walk.update(np.array([1.5, 1.5, 0.0]), DT)[1] for _ in range(int(600 / DT))])
    turning = angular != 0
    # Mean run 4 s, turns of 0.3..1.5 s: about a fifth of the time is spent turning.
    assert 0.08 < turning.mean() < 0.35
    assert (angular > 0).any() and (angular < 0).any()
    starts = np.flatnonzero(np.diff(turning.astype(int)) == 1)
    assert 60 < len(starts) < 250  # ~600 s / (4 s + ~0.9 s)


def test_same_seed_same_walk_and_different_seed_different_walk():
    def angular(seed):
        walk = RandomWalk(seed=seed)
        return np.array([walk.update(np.array([1.5, 1.5, 0.0]), DT)[1] for _ in range(2000)])

    np.testing.assert_array_equal(angular(5), angular(5))
    assert not np.array_equal(angular(5), angular(6))


@pytest.mark.parametrize("pose", [
    (0.2, 1.5, np.pi - 0.3),   # west wall, facing it, slightly to the north
    (0.2, 1.5, -np.pi + 0.3),  # west wall, slightly to the south
    (2.8, 1.2, 0.2),           # east wall
    (1.0, 2.85, 1.4),          # north wall
    (2.0, 0.1, -1.9),          # south wall
    (0.15, 0.15, -2.3),        # corner A, facing into the corner
])
def test_near_a_wall_it_slows_and_turns_towards_the_centre(pose):
    walk = RandomWalk(seed=0)
    pose = np.array(pose)
    linear, angular = walk.update(pose, DT)
    assert linear == pytest.approx(0.25 * walk.speed_mps)
    error = _bearing_error(pose)
    assert np.sign(angular) == np.sign(error)
    assert abs(angular) == pytest.approx(min(3.0 * abs(error), walk.turn_rate_radps))


def test_facing_the_centre_near_a_wall_it_cruises():
    walk = RandomWalk(seed=0)
    linear, _ = walk.update(np.array([0.2, 1.5, 0.0]), DT)
    assert linear == walk.speed_mps


def test_wall_margin_sets_where_the_turn_starts():
    pose = np.array([1.0, 1.5, np.pi])  # 1 m from the west wall, facing it
    assert RandomWalk(wall_margin_m=0.5).update(pose, DT)[0] == pytest.approx(0.08)
    assert RandomWalk(wall_margin_m=1.2).update(pose, DT)[0] == pytest.approx(0.02)


def test_head_on_towards_a_wall_it_turns_away_before_touching_it():
    walk = RandomWalk(seed=0)
    base = DiffDriveBase(pose=np.array([0.4, 1.5, np.pi]))
    base.velocity = np.array([walk.speed_mps, 0.0])
    poses = _drive(walk, base, 5.0)
    assert poses[:, 0].min() > ROBOT_RADIUS_M + 0.05  # stopped well before the bumper
    # It turned until facing the centre (within 45 degrees); random turns may follow, away or not.
    assert min(abs(_bearing_error(p)) for p in poses) < np.pi / 4
    turning = np.diff(np.unwrap(poses[:60, 2]))
    assert np.all(turning >= -1e-12) or np.all(turning <= 1e-12)  # turned one way, not back and forth


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_integrated_robot_never_leaves_the_arena(seed):
    # The base's own walls are moved far away, so that only the behaviour keeps the robot inside 3 x 3 m.
    arena = Arena()
    walk = RandomWalk(seed=seed, arena=arena)
    base = DiffDriveBase(pose=np.array([1.5, 1.5, 0.7 * seed]))
    poses = _drive(walk, base, 180.0, arena_size_m=1e6, radius_m=0.0)
    assert np.all(arena.contains(poses[:, :2]))
    # It did explore: it travelled several arena widths and went close to the walls.
    assert np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1).sum() > 10.0
    assert arena.wall_distance(poses[:, :2]).min() < walk.wall_margin_m + walk.body_radius_m + 0.05


def test_integrated_robot_body_never_touches_a_wall():
    arena = Arena()
    walk = RandomWalk(seed=0, arena=arena)
    base = DiffDriveBase(pose=np.array([1.5, 1.5, 0.0]))
    radius = ROBOT_RADIUS_M
    poses = _drive(walk, base, 180.0, radius_m=radius)
    assert arena.wall_distance(poses[:, :2]).min() > radius + 1e-6
