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
    from poulbot.chicks import AVOIDING
    from poulbot.sim.recordings import individual_test, write_bag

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


def _foreground_bag(path, start_s=1_765_550_000, frames=30):
    """Two chicks as foreground points (no tracking/chicks), and a swap recorded at 1.5 s for 1.5 s on."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from poulbot.bag.typestore import BagTypestore

    store = BagTypestore()
    for name in ("poulbot_msgs/msg/Foreground", "poulbot_msgs/msg/ExperimentEvent"):
        store.ensure(name)
    T = store.store.types
    rng = np.random.default_rng(1)

    def header(t):
        ns = int(round((start_s + t) * 1e9))
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                        frame_id="arena"), ns

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        foreground = writer.add_connection("/vision/foreground", "poulbot_msgs/msg/Foreground", typestore=store.store)
        events = writer.add_connection("/experiment/events", "poulbot_msgs/msg/ExperimentEvent", typestore=store.store)
        for frame in range(frames):
            t = 0.1 * frame
            centres = [np.array([0.8 + 0.1 * t, 1.0]), np.array([1.6 - 0.1 * t, 1.6])]
            points = np.vstack([c + 0.02 * rng.standard_normal((60, 2)) for c in centres])
            blobs = [T["poulbot_msgs/msg/ForegroundBlob"](x_m=c[0], y_m=c[1], u_px=0.0, v_px=0.0, area_m2=0.005,
                                                         pixel_count=240, covariance_m2=np.array([4e-4, 0.0, 4e-4]),
                                                         orientation_rad=0.0, compactness=0.9) for c in centres]
            h, ns = header(t)
            message = T["poulbot_msgs/msg/Foreground"](
                header=h, frame_number=frame, feature_height_m=0.04, bin_size_m=0.01,
                x_m=points[:, 0].astype(np.float32), y_m=points[:, 1].astype(np.float32),
                weight=np.full(len(points), 4.0, np.float32), foreground_pixel_count=480, blobs=blobs)
            writer.write(foreground, ns, store.store.serialize_cdr(message, "poulbot_msgs/msg/Foreground"))
        h, ns = header(1.5)
        values = {"action": "swap", "from_s": f"{start_s + 1.5:.9f}", "track_id": "0", "other_track_id": "1"}
        event = T["poulbot_msgs/msg/ExperimentEvent"](
            header=h, type=8, source="/tracker", session_id="", experiment="", trial=0, robot_id="",
            description="track correction: swap 0 <-> 1",
            data=[T["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in values.items()])
        writer.write(events, ns + 2 * 10**9, store.store.serialize_cdr(event, "poulbot_msgs/msg/ExperimentEvent"))
    return path


def test_a_bag_with_only_the_foreground_is_re_tracked_with_its_recorded_corrections(tmp_path):
    trajectories = load_recording(_foreground_bag(tmp_path / "bag"))
    assert trajectories.chick_ids == ["0", "1"] and trajectories.corrections_applied == 1
    t = trajectories.time_s - trajectories.time_s[0]
    y = trajectories.chick_xy[:, 0, 1]                          # track 0: on chick a (y = 1) until the swap
    assert np.all(np.abs(y[(t > 0.4) & (t < 1.45)] - 1.0) < 0.1)
    assert np.all(np.abs(y[t >= 1.55] - 1.6) < 0.1)
