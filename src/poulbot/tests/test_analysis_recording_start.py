"""Analysis of a recording started in the middle of an experiment: the events from before its start (which a
late recorder gets from the transient-local events topic) are cut away, except the behaviour's state in force,
which starts at the recording's start; Fig. 8 with too little data says why instead of a NaN correlation."""
from pathlib import Path

import numpy as np
import pytest

from poulbot.analysis.leadership import leadership, plot_diagonal
from poulbot.analysis.trajectories import EVENT_KINDS, RecordedEvent, Trajectories, events_from, load_recording
from poulbot.sim.recordings import group_test, write_bag
from poulbot.tooling.stamps import seconds_to_ns


def late_recording_bag(simulated: Trajectories, start_s: float, folder: Path) -> Path:
    """The bag of a recorder started at `start_s` into the experiment: the frames and events from then on, and
    the events before, handed over at the start by the transient-local events topic (received then, stamped
    long before)."""
    from rosbags.highlevel import AnyReader

    from poulbot.bag.typestore import BagTypestore
    from poulbot.bag.writer import SplitBagWriter

    late = simulated.between(start_s, simulated.time_s[-1])
    live = write_bag(late, folder / "live")
    store = BagTypestore()
    types = store.store.types
    kinds = {kind: number for number, kind in EVENT_KINDS.items()}
    writer = SplitBagWriter(folder / "late", typestore=store)
    with AnyReader([live]) as reader:
        records = {c.id: writer.add_topic(c.topic, c.msgtype, []) for c in reader.connections}
        events = next(r for r in records.values() if r.topic == "/experiment/events")
        for index, (connection, timestamp, data) in enumerate(reader.messages()):
            if index == 0:  # the recorder's start: the history of the events topic arrives first
                for held in (e for e in simulated.events if e.time_s < start_s):
                    stamp = seconds_to_ns(held.time_s + 1.7e9)  # write_bag's stamp offset
                    message = types["poulbot_msgs/msg/ExperimentEvent"](
                        header=types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](
                            sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=""),
                        type=kinds[held.kind], source="/behavior", session_id="", experiment="", trial=0,
                        robot_id="poulbot1", description=held.description,
                        data=[types["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in held.data.items()])
                    writer.write(events, timestamp, bytes(store.store.serialize_cdr(message, message.__msgtype__)))
            writer.write(records[connection.id], timestamp, bytes(data))
    writer.close()
    return folder / "late"


def test_a_recording_started_mid_experiment_keeps_only_its_own_events_and_the_state_in_force(tmp_path):
    simulated = group_test(seed=2, chick_count=6, imprinted_fraction=1.0, duration_s=200.0, dt_s=0.1, trials=3,
                           rest_s=5.0)
    start_s = 60.0  # during the second trial
    held = [e for e in simulated.events if e.time_s < start_s]
    assert {"session_start", "trial_start", "trial_end"} <= {str(e.kind) for e in held}
    recording = load_recording(late_recording_bag(simulated, start_s, tmp_path))
    start = recording.time_s[0]
    assert start == pytest.approx(start_s + 1.7e9, abs=0.11)
    assert all(e.time_s >= start - 1e-6 for e in recording.events)  # nothing from before the recording
    before = [e for e in held if e.kind == "behavior_change" and e.data.get("to")]
    first = recording.events[0]
    assert first.kind == "behavior_change" and first.time_s == pytest.approx(start, abs=1e-6)
    assert first.data["to"] == before[-1].data["to"]  # the state in force when the recording started
    assert not [e for e in recording.events if e.kind in ("session_start", "trial_start") and e.time_s < start + 0.05]
    kept = [e for e in simulated.events if e.time_s > start_s + 0.05]
    assert len([e for e in recording.events if e.time_s > start + 0.05]) == len(kept)
    result = leadership(recording)
    assert result.time_s[0] == 0.0 and min(e.start_s for e in result.episodes) == pytest.approx(0.0, abs=1e-6)
    assert max(e.end_s for e in result.episodes) <= result.time_s[-1] + 1e-6
    assert np.isfinite(result.correlation) and result.no_correlation_why == ""
    assert result.headline().startswith("correlation ")


def test_events_from_cuts_what_precedes_the_first_frame():
    events = [RecordedEvent(1.0, "session_start", "", {"experiment": "leadership_test"}),
              RecordedEvent(2.0, "trial_start"), RecordedEvent(3.0, "behavior_change", "", {"to": "leading"}),
              RecordedEvent(4.0, "behavior_change", "", {"to": "waiting"}), RecordedEvent(5.0, "trial_end"),
              RecordedEvent(12.0, "trial_start"), RecordedEvent(11.0, "behavior_change", "", {"layer": "safety"})]
    kept = events_from(events, 10.0)
    assert [(e.time_s, e.kind, e.data.get("to")) for e in kept] == [(10.0, "behavior_change", "waiting"),
                                                                    (11.0, "behavior_change", None),
                                                                    (12.0, "trial_start", None)]
    assert events_from(events[:2], 10.0) == []


def _group(times, robot_xy):
    chicks = np.stack([np.column_stack([0.5 + 0.01 * times, 0.5 + 0.01 * times])] * 3, axis=1)
    return Trajectories(times, ["1", "2", "3"], chicks, ["poulbot1"] if robot_xy is not None else [],
                        None if robot_xy is None else robot_xy[:, None, :])


@pytest.mark.parametrize("case, expected", [
    ("no robot", "no robot position in the 50 frames"),
    ("two frames", "only 2 frames with both the robot and the group"),
    ("robot still", "the robot did not move along the diagonal"),
])
def test_too_little_data_for_fig8_says_why(tmp_path, case, expected):
    times = np.arange(50) * 0.1
    moving = np.column_stack([1.0 + 0.02 * np.arange(50), 1.0 + 0.02 * np.arange(50)])
    if case == "no robot":
        trajectories = _group(times, None)
    elif case == "two frames":
        robot = np.full((50, 2), np.nan)
        robot[:2] = moving[:2]
        trajectories = _group(times, robot)
    else:
        trajectories = _group(times, np.full((50, 2), 1.0))
    result = leadership(trajectories)
    assert np.isnan(result.correlation)
    assert expected in result.no_correlation_why and result.headline().startswith("no correlation: ")
    assert result.summary()["no_correlation_why"] == result.no_correlation_why
    assert "nan" not in result.headline()
    assert plot_diagonal(result, tmp_path / "fig8.png").stat().st_size > 10_000
