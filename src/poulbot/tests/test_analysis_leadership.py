"""The group test's leadership measures (Fig. 8). On a closed-loop recording simulated with the behaviour core
(leadership_test.yaml) driving the robot of the kinematic arena and written as a bag with the graph's topics: the
group centre follows the robot along the A->B diagonal (high correlation, a small positive lag), the robot stands
still in its waiting episodes as the recorded events mark them, and the figure is saved. On series built by
hand: the lag found is the delay put in, and the dispersion the RMS distance to the centre."""
import numpy as np
import pytest

from poulbot.analysis.leadership import (cross_correlation, group_centre_and_dispersion, leadership,
                                         plot_diagonal, state_episodes)
from poulbot.sim.recordings import group_test, write_bag
from poulbot.analysis.trajectories import RecordedEvent, Trajectories, load_recording


def test_on_a_simulated_closed_loop_recording_the_group_follows_the_robot_and_the_figure_is_saved(tmp_path):
    simulated = group_test(seed=1, chick_count=8, imprinted_fraction=0.75, duration_s=200.0, dt_s=0.1, trials=2,
                           rest_s=5.0)
    recording = load_recording(write_bag(simulated, tmp_path / "group_test"))
    result = leadership(recording)
    figure = plot_diagonal(result, tmp_path / "fig8.png")
    summary = result.summary()
    print(f"\nFig. 8 saved to {figure}; correlation {result.correlation:.3f}, lag {result.lag_s:.1f} s "
          f"(velocities {result.lag_correlation:.3f}); dispersion mean {summary['dispersion_mean_m']:.2f} m; "
          f"episodes {summary['episodes']}")
    assert figure.stat().st_size > 20_000
    assert result.correlation > 0.8 and result.lag_correlation > 0.5
    assert 0.0 <= result.lag_s <= 5.0
    waiting = [e for e in result.episodes if e.state == "waiting"]
    assert waiting and "resting" in summary["episodes"]
    for episode in waiting:  # the robot waits where it stopped: events and trajectory agree
        inside = (result.time_s > episode.start_s + 1.0) & (result.time_s < episode.end_s)
        assert np.ptp(result.robot_diagonal_m[inside]) < 0.05
    leading = [e for e in result.episodes if e.state == "leading" and e.duration_s > 3.0]
    assert any(np.ptp(result.robot_diagonal_m[(result.time_s > e.start_s) & (result.time_s < e.end_s)]) > 0.2
               for e in leading)
    # The mixed group (a quarter stay in corner A) spreads as the robot leads the others away.
    assert summary["dispersion_max_m"] > 2 * result.dispersion_m[0]


def _diagonal_point(s):
    return np.column_stack([s, s]) / np.sqrt(2)  # a point of the A->B diagonal at s metres from A


def test_the_lag_found_is_the_delay_of_the_group_and_the_dispersion_is_the_rms_distance():
    t = np.arange(0.0, 120.0, 0.1)
    robot = 2.0 + 1.2 * np.sin(2 * np.pi * t / 40.0) + 0.3 * np.sin(2 * np.pi * t / 11.0)
    delay = 3.0
    group = 2.0 + 1.2 * np.sin(2 * np.pi * (t - delay) / 40.0) + 0.3 * np.sin(2 * np.pi * (t - delay) / 11.0)
    offsets = np.array([[0.1, 0.0], [-0.1, 0.0], [0.0, 0.3], [0.0, -0.3]])
    chicks = _diagonal_point(group)[:, None, :] + offsets[None]
    trajectories = Trajectories(t, ["1", "2", "3", "4"], chicks, ["poulbot1"], _diagonal_point(robot)[:, None, :])
    result = leadership(trajectories)
    assert result.lag_s == pytest.approx(delay, abs=0.11)
    assert result.lag_correlation == pytest.approx(1.0, abs=0.005) and result.correlation < 0.99
    assert result.dispersion_m == pytest.approx(np.full(len(t), np.sqrt((0.01 + 0.01 + 0.09 + 0.09) / 4)))
    # The group ahead of the robot: a negative lag.
    _, values = cross_correlation(group, robot, 50)
    assert np.argmax(values) - 50 == -30


def test_a_missing_chick_is_left_out_of_the_centre_and_an_empty_frame_has_none():
    xy = np.array([[[0.0, 0.0], [2.0, 0.0]], [[0.0, 0.0], [np.nan, np.nan]], [[np.nan, np.nan]] * 2])
    centre, dispersion, count = group_centre_and_dispersion(xy)
    assert centre[0] == pytest.approx([1.0, 0.0]) and dispersion[0] == pytest.approx(1.0)
    assert centre[1] == pytest.approx([0.0, 0.0]) and dispersion[1] == pytest.approx(0.0)
    assert np.isnan(centre[2]).all() and count.tolist() == [2, 1, 0]


def test_episodes_run_from_one_state_change_to_the_next_and_layers_are_not_states():
    events = [RecordedEvent(1.0, "behavior_change", "", {"from": "", "to": "leading"}),
              RecordedEvent(5.0, "behavior_change", "", {"from": "leading", "to": "waiting"}),
              RecordedEvent(6.0, "behavior_change", "", {"layer": "obstacle_avoidance", "active": "true"}),
              RecordedEvent(9.0, "behavior_change", "", {"from": "waiting", "to": "fetching"}),
              RecordedEvent(12.0, "session_end", "", {})]
    episodes = state_episodes(events, end_s=20.0)
    assert [(e.state, e.start_s, e.end_s) for e in episodes] == [("leading", 1.0, 5.0), ("waiting", 5.0, 9.0),
                                                               ("fetching", 9.0, 12.0)]


def test_with_a_periodic_lead_the_delay_is_the_peak_nearest_zero_not_one_period_off():
    t = np.arange(0.0, 100.0, 0.1)
    period, delay = 7.0, 1.5
    robot = np.cumsum(np.where((t % period) < 3.0, 0.015, 0.0))            # leads 3 s, waits 4 s, again
    group = np.interp(t - delay, t, robot, left=0.0) * 0.9 + 0.01 * np.sin(t)
    trajectories = Trajectories(t, ["1"], _diagonal_point(group)[:, None, :], ["poulbot1"],
                                _diagonal_point(robot)[:, None, :])
    result = leadership(trajectories)
    assert result.lag_s == pytest.approx(delay, abs=0.3)


def test_the_peak_nearest_zero_lag_wins_over_a_hair_higher_one_a_period_away():
    from poulbot.analysis.leadership import nearest_peak

    lags = np.arange(-100, 101)
    values = 0.70 * np.exp(-((lags - 15) / 8.0) ** 2) + 0.72 * np.exp(-((lags + 70) / 8.0) ** 2)
    assert lags[nearest_peak(values)] == 15
    values[lags == -70] = 3.0                      # a far peak much higher than the near one: that is the delay
    assert lags[nearest_peak(values)] == -70
