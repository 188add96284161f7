"""Per-chick features of the individual test against values computed by hand on small synthetic trajectories:
time active (threshold and minimum bout), d_m, v_m, delta_m, time near the walls, mean wall distance; a gap in
the tracking breaks the intervals."""
import numpy as np
import pytest

from poulbot.analysis.features import FeatureSettings, chick_features

SETTINGS = FeatureSettings(active_speed_mps=0.03, min_active_s=1.0, near_wall_m=0.15, max_gap_s=1.0)
T = np.arange(11) * 0.5                                  # 0 .. 5 s at 2 Hz
ROBOT = np.tile([2.0, 1.0], (len(T), 1))


def _chicks():
    towards = np.column_stack([1.0 + 0.1 * np.minimum(T, 3.0), np.full(len(T), 1.0)])   # 3 s at 0.1 m/s to the robot
    away = np.column_stack([np.where(T <= 1.0, 0.5, 0.4), np.full(len(T), 1.0)])        # one 0.5 s step away
    still = np.tile([0.1, 1.5], (len(T), 1))                                             # by the wall, asleep
    return np.stack([towards, away, still], axis=1)


def test_features_equal_the_hand_computed_values():
    f = chick_features(T, _chicks(), ROBOT, SETTINGS)
    assert f["tracked_s"] == pytest.approx([5.0, 5.0, 5.0])
    # towards: six intervals at 0.1 m/s form one 3 s bout; the away chick's 0.5 s bout is too short to count.
    assert f["time_active_s"] == pytest.approx([3.0, 0.0, 0.0])
    assert f["active_fraction"] == pytest.approx([0.6, 0.0, 0.0])
    assert f["v_m"] == pytest.approx([0.3 / 5.0, 0.1 / 5.0, 0.0])
    assert f["d_m"] == pytest.approx([(1.0 + 0.95 + 0.9 + 0.85 + 0.8 + 0.75 + 5 * 0.7) / 11,
                                      (3 * 1.5 + 8 * 1.6) / 11, np.sqrt(1.9 ** 2 + 0.5 ** 2)])
    # Straight at the robot: 0; straight away: pi (the short step still has a direction); never moving: none.
    assert f["delta_m_rad"][:2] == pytest.approx([0.0, np.pi])
    assert np.isnan(f["delta_m_rad"][2])
    assert f["time_near_walls_s"] == pytest.approx([0.0, 0.0, 5.0])
    assert f["near_walls_fraction"] == pytest.approx([0.0, 0.0, 1.0])
    assert f["mean_wall_distance_m"] == pytest.approx([
        np.mean(np.minimum(1.0 + 0.1 * np.minimum(T, 3.0), 1.0)), (3 * 0.5 + 8 * 0.4) / 11, 0.1])


def test_the_deviation_is_the_mean_absolute_angle_to_the_robot_direction():
    # Moving along +y at 0.1 m/s with the robot always straight ahead-right at 45 degrees, then at 90 degrees.
    t = np.arange(5) * 1.0
    chick = np.column_stack([np.full(5, 1.0), 1.0 + 0.1 * t])[:, None, :]
    robot = np.column_stack([np.array([2.0, 2.0, 2.0, 2.0, 2.0]), np.array([2.0, 2.1, 2.2, 1.3, 1.4])])
    # intervals start at y = 1.0, 1.1, 1.2, 1.3: robot offsets (1, 1), (1, 1), (1, 1), (1, 0)
    f = chick_features(t, chick, robot, SETTINGS)
    assert f["delta_m_rad"][0] == pytest.approx((3 * np.pi / 4 + np.pi / 2) / 4)


def test_a_tracking_gap_breaks_intervals_and_bouts_and_an_unknown_robot_frame_is_left_out_of_d_m():
    chicks = _chicks()[:, :1].copy()
    chicks[2] = np.nan                                   # lost at t = 1.0 s
    robot = ROBOT.copy()
    robot[0] = np.nan                                    # robot unknown at t = 0
    f = chick_features(T, chicks, robot, SETTINGS)
    assert f["tracked_s"][0] == pytest.approx(4.0)       # the two intervals touching t = 1.0 s are gone
    # Bouts: 0 - 0.5 s (too short) and 1.5 - 3.0 s (1.5 s).
    assert f["time_active_s"][0] == pytest.approx(1.5)
    assert f["v_m"][0] == pytest.approx((0.3 - 0.1) / 4.0)
    d = np.abs(2.0 - (1.0 + 0.1 * np.minimum(T, 3.0)))
    assert f["d_m"][0] == pytest.approx(np.delete(d, [0, 2]).mean())


def test_settings_change_the_activity_measures():
    slow = chick_features(T, _chicks(), ROBOT, FeatureSettings(active_speed_mps=0.15, min_active_s=0.0))
    short = chick_features(T, _chicks(), ROBOT, FeatureSettings(active_speed_mps=0.03, min_active_s=0.5))
    assert slow["time_active_s"] == pytest.approx([0.0, 0.5, 0.0])   # only the 0.2 m/s step is fast enough
    assert short["time_active_s"] == pytest.approx([3.0, 0.5, 0.0])
    with pytest.raises(ValueError):
        FeatureSettings(max_gap_s=0.0)
