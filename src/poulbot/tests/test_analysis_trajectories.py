"""Recordings into trajectories: the recorded manual corrections fix the frames the live tracker could not
reach, a bag with the graph's message types and the CSV / Parquet exports give back the same trajectories, and
a damaged file is refused with its name."""
import numpy as np
import pytest

from poulbot.analysis.trajectories import (RecordedEvent, RecordingError, Trajectories, apply_correction_events,
                                           from_frames, load_recording)


def _frames():
    times = np.arange(6, dtype=float)
    ids = [np.array([1, 2]) for _ in times]
    xy = [np.array([[0.5 + 0.1 * t, 1.0], [2.0, 2.0 - 0.1 * t]]) for t in times]
    return times, ids, xy


def test_a_swap_dated_in_the_past_is_applied_up_to_when_it_was_made_and_a_delete_from_its_time_on():
    times, ids, xy = _frames()
    # Swap made at t = 3.5 for t >= 1.5: frames 2 and 3 still carry the wrong ids; from 4 on the tracker fixed them.
    events = [RecordedEvent(3.5, "track_correction", "", {"action": "swap", "from_s": "1.5", "track_id": "1",
                                                          "other_track_id": "2"}),
              RecordedEvent(4.2, "track_correction", "", {"action": "delete", "from_s": "4.5", "track_id": "2"})]
    used = apply_correction_events(times, ids, xy, events)
    assert used == 2
    assert [list(i) for i in ids] == [[1, 2], [1, 2], [2, 1], [2, 1], [1, 2], [1]]
    trajectories = from_frames(times, ids, xy)
    assert trajectories.chick_ids == ["1", "2"]
    # In frames 2-3 the recorded ids were the wrong way round: what was recorded as track 1 is now track 2's.
    assert trajectories.chick_xy[2, 0, 1] == pytest.approx(2.0 - 0.2)
    assert trajectories.chick_xy[2, 1, 1] == pytest.approx(1.0)
    assert np.isnan(trajectories.chick_xy[5, 1]).all()


def test_robots_are_taken_at_the_latest_detection_not_older_than_the_limit():
    times, ids, xy = _frames()
    robots = {"poulbot1": (np.array([0.0, 2.0]), np.array([[1.0, 1.0, 0.0], [1.5, 1.5, 0.5]]))}
    trajectories = from_frames(times, ids, xy, robots)
    assert trajectories.robot()[0] == pytest.approx([1.0, 1.0])
    assert np.isnan(trajectories.robot()[1]).all()                  # 1 s old: beyond 0.5 s
    assert trajectories.robot()[2] == pytest.approx([1.5, 1.5])
    assert trajectories.robot_heading[2, 0] == pytest.approx(0.5)


def _same(a: Trajectories, b: Trajectories):
    assert a.chick_ids == b.chick_ids and a.robot_ids == b.robot_ids
    np.testing.assert_allclose(a.time_s - a.time_s[0], b.time_s - b.time_s[0], atol=1e-5)
    np.testing.assert_allclose(a.chick_xy, b.chick_xy, atol=1e-4)
    np.testing.assert_allclose(a.robot_xy, b.robot_xy, atol=1e-4)
    assert a.chick_classes == b.chick_classes
    assert [(e.kind, e.data) for e in a.events] == [(e.kind, e.data) for e in b.events]


def test_bag_csv_and_parquet_give_back_the_simulated_recording(tmp_path):
    from poulbot.analysis.simulate_series import individual_test, write_bag
    from poulbot.sim.chick_model import AVOIDING

    simulated = individual_test(AVOIDING, seed=5, duration_s=6.0, dt_s=0.25)
    simulated.chick_xy[3:5] = np.nan                                  # lost for two frames
    bag = load_recording(write_bag(simulated, tmp_path / "bag"))
    _same(simulated, bag)
    assert bag.chick_classes == {"1": AVOIDING}                       # from sim/ground_truth
    _same(bag, load_recording(bag.write_csv(tmp_path / "export.csv")))
    _same(bag, load_recording(bag.write_parquet(tmp_path / "export.parquet")))
    assert (tmp_path / "export.events.csv").exists() and (tmp_path / "export.events.parquet").exists()


def test_poulbot_track_csv_is_read_as_chick_tracks(tmp_path):
    path = tmp_path / "tracks.csv"
    path.write_text("time_s,frame,track_id,status,x_m,y_m,vx_mps,vy_mps,confidence\n"
                    "10.0,0,3,1,1.0,1.0,0,0,1\n10.0,0,4,1,2.0,2.0,0,0,1\n10.1,1,3,1,1.1,1.0,0,0,1\n")
    trajectories = load_recording(path)
    assert trajectories.chick_ids == ["3", "4"] and trajectories.robot_ids == []
    assert trajectories.chick_xy[1, 0] == pytest.approx([1.1, 1.0]) and np.isnan(trajectories.chick_xy[1, 1]).all()


@pytest.mark.parametrize("content, message", [
    ("a,b\n1,2\n", "columns a, b"),
    ("time_s,agent,id,x_m,y_m\n1.0,dog,1,0.5,0.5\n", "agent 'dog'"),
    ("time_s,agent,id,x_m,y_m\n1.0,chick,1,0.5\n2.0,chick,1", "not a readable table"),
])
def test_a_bad_table_is_refused_with_its_name(tmp_path, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(RecordingError, match="bad.csv") as error:
        load_recording(path)
    assert message in str(error.value)


def test_a_folder_that_is_not_a_bag_is_refused(tmp_path):
    with pytest.raises(RecordingError, match="metadata.yaml"):
        load_recording(tmp_path)
