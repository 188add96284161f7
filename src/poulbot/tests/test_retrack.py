"""The offline re-tracker on a real bag (written with rosbags, the project's types from their .msg files):
without corrections it tracks as live; a swap from a given time on exchanges the identities from then on only,
whether given in a YAML file or recorded in the bag's experiment/events; `poulbot track` writes the CSV and
refuses what it cannot apply."""
import csv
import subprocess
import sys

import numpy as np
import pytest

from poulbot.tracking.retrack import RetrackError, read_corrections, retrack

pytest.importorskip("rosbags")

START_S = 1_765_550_000
FRAMES = 30  # 3 s at 10 Hz


def chick_a(t):  # left to right along y = 1
    return np.array([0.8 + 0.1 * t, 1.0])


def chick_b(t):  # right to left along y = 1.6: the two never meet
    return np.array([1.6 - 0.1 * t, 1.6])


def write_bag(path, swap_event_at_s=None, broken_frames=(), live_ids=None, phantom_frames=()):
    """Two chicks' foreground; with `live_ids` ({"a": id, "b": id}) also the live tracks under those ids, and a
    live track 9 on nothing (away from both chicks) in `phantom_frames`."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from poulbot.bag.typestore import BagTypestore

    bag = BagTypestore()
    for name in ("poulbot_msgs/msg/Foreground", "poulbot_msgs/msg/RobotDetectionArray",
                 "poulbot_msgs/msg/ExperimentEvent", "poulbot_msgs/msg/TrackedChickArray"):
        bag.ensure(name)
    types = bag.store.types
    Time, Header = types["builtin_interfaces/msg/Time"], types["std_msgs/msg/Header"]
    Blob, Foreground = types["poulbot_msgs/msg/ForegroundBlob"], types["poulbot_msgs/msg/Foreground"]
    rng = np.random.default_rng(0)

    def header(t):
        whole = int(np.floor(t))
        return Header(stamp=Time(sec=START_S + whole, nanosec=int(round((t - whole) * 1e9))), frame_id="arena")

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        fg = writer.add_connection("/vision/foreground", "poulbot_msgs/msg/Foreground", typestore=bag.store)
        events = writer.add_connection("/experiment/events", "poulbot_msgs/msg/ExperimentEvent", typestore=bag.store)
        chicks = writer.add_connection("/tracking/chicks", "poulbot_msgs/msg/TrackedChickArray", typestore=bag.store)
        for frame in range(FRAMES):
            t = 0.1 * frame
            centres = [chick_a(t), chick_b(t)]
            points = np.vstack([c + 0.02 * rng.standard_normal((60, 2)) for c in centres])
            blobs = [Blob(x_m=c[0], y_m=c[1], u_px=0.0, v_px=0.0, area_m2=0.005, pixel_count=240,
                          covariance_m2=np.array([4e-4, 0.0, 4e-4]), orientation_rad=0.0, compactness=0.9)
                     for c in centres]
            message = Foreground(header=header(t), frame_number=frame, feature_height_m=0.04, bin_size_m=0.01,
                                 x_m=points[:, 0].astype(np.float32), y_m=points[:, 1].astype(np.float32),
                                 weight=np.full(len(points), 4.0, np.float32), foreground_pixel_count=480,
                                 blobs=blobs)
            if frame in broken_frames:  # a frame with NaN in its points: the tracker must not take it
                message.x_m[::7] = np.nan
            stamp_ns = (START_S * 10 + frame) * 100_000_000
            writer.write(fg, stamp_ns, bag.store.serialize_cdr(message, "poulbot_msgs/msg/Foreground"))
            if live_ids is not None:
                places = [(live_ids["a"], chick_a(t)), (live_ids["b"], chick_b(t))]
                places += [(9, np.array([0.2, 0.2]))] if frame in phantom_frames else []
                tracks = types["poulbot_msgs/msg/TrackedChickArray"](
                    header=header(t), frame_number=frame, chicks=[live_chick(types, i, xy) for i, xy in places])
                writer.write(chicks, stamp_ns + 1, bag.store.serialize_cdr(tracks, "poulbot_msgs/msg/TrackedChickArray"))
        if swap_event_at_s is not None:
            KeyValue, Event = types["diagnostic_msgs/msg/KeyValue"], types["poulbot_msgs/msg/ExperimentEvent"]
            values = {"action": "swap", "from_s": f"{START_S + swap_event_at_s:.9f}", "track_id": "0",
                      "other_track_id": "1", "x_m": "nan", "y_m": "nan"}
            event = Event(header=header(swap_event_at_s), type=8, session_id="", source="/tracker", experiment="",
                          trial=0, robot_id="",
                          description="track correction: swap 0 <-> 1",
                          data=[KeyValue(key=k, value=v) for k, v in values.items()])
            writer.write(events, (START_S * 10 + FRAMES) * 100_000_000,
                         bag.store.serialize_cdr(event, "poulbot_msgs/msg/ExperimentEvent"))


def live_chick(types, track_id, xy):
    """A TrackedChick (rosbags' class) at `xy`, confirmed."""
    import dataclasses

    Chick = types["poulbot_msgs/msg/TrackedChick"]
    fields = {f.name: f for f in dataclasses.fields(Chick)}
    Pose, PoseCov = types["geometry_msgs/msg/Pose"], types["geometry_msgs/msg/PoseWithCovariance"]
    Point, Quaternion = types["geometry_msgs/msg/Point"], types["geometry_msgs/msg/Quaternion"]
    Twist, TwistCov, Vector3 = (types["geometry_msgs/msg/Twist"], types["geometry_msgs/msg/TwistWithCovariance"],
                                types["geometry_msgs/msg/Vector3"])
    values = {"id": track_id, "status": 1, "confidence": 1.0, "calling": False,
              "pose": PoseCov(pose=Pose(position=Point(x=float(xy[0]), y=float(xy[1]), z=0.04),
                                        orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                              covariance=np.zeros(36)),
              "velocity": TwistCov(twist=Twist(linear=Vector3(x=0.0, y=0.0, z=0.0),
                                               angular=Vector3(x=0.0, y=0.0, z=0.0)), covariance=np.zeros(36))}
    return Chick(**{name: values.get(name, 0.0) for name in fields})


def owners(result):
    """Per frame {track id: 'a' or 'b'}: which chick each confirmed track is on."""
    out = []
    for frame in result.frames:
        t = frame.time_s - START_S
        out.append({track.track_id: ("a" if np.linalg.norm(track.position - chick_a(t))
                                     < np.linalg.norm(track.position - chick_b(t)) else "b")
                    for track in frame.tracks if track.status == 1})
    return out


def test_without_corrections_each_chick_keeps_its_track(tmp_path):
    write_bag(tmp_path / "bag")
    result = retrack(tmp_path / "bag")
    assert len(result.frames) == FRAMES
    seen = owners(result)
    assert seen[5] == {0: "a", 1: "b"} and seen[-1] == {0: "a", 1: "b"}


@pytest.mark.parametrize("source", ["yaml", "recorded event"])
def test_a_swap_applies_from_its_time_on(tmp_path, source):
    if source == "yaml":
        write_bag(tmp_path / "bag")
        (tmp_path / "fix.yaml").write_text(
            f"corrections:\n  - {{action: swap, from_s: {START_S + 1.5}, track_id: 0, other_track_id: 1}}\n")
        result = retrack(tmp_path / "bag", read_corrections(tmp_path / "fix.yaml"))
    else:
        write_bag(tmp_path / "bag", swap_event_at_s=1.5)
        result = retrack(tmp_path / "bag", use_recorded_corrections=True)
    assert [c.action for c in result.applied] == ["swap"] and not result.refused
    seen = owners(result)
    before = [s for f, s in zip(result.frames, seen) if 0.4 < f.time_s - START_S < 1.45]
    after = [s for f, s in zip(result.frames, seen) if f.time_s - START_S >= 1.5]
    assert before and all(s == {0: "a", 1: "b"} for s in before)
    assert after and all(s == {0: "b", 1: "a"} for s in after)


def test_the_command_writes_the_csv_and_refuses_an_unknown_track(tmp_path):
    write_bag(tmp_path / "bag")
    (tmp_path / "fix.yaml").write_text(f"corrections:\n  - {{action: delete, from_s: {START_S + 1.0}, track_id: 42}}\n")
    out = tmp_path / "tracks.csv"
    run = subprocess.run([sys.executable, "-m", "poulbot.tooling.cli", "track", str(tmp_path / "bag"),
                          "--corrections", str(tmp_path / "fix.yaml"), "-o", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run.stderr
    assert "not applied: delete 42 at" in run.stderr and "no track 42" in run.stderr
    rows = list(csv.DictReader(out.open()))
    assert {r["track_id"] for r in rows} == {"0", "1"}
    assert len({r["frame"] for r in rows}) == FRAMES
    missing = subprocess.run([sys.executable, "-m", "poulbot.tooling.cli", "track", str(tmp_path / "nothing")],
                             capture_output=True, text=True, timeout=60)
    assert missing.returncode == 2 and "no bag at" in missing.stderr


def test_malformed_corrections_are_refused_naming_the_entry(tmp_path):
    (tmp_path / "bad.yaml").write_text("corrections:\n  - {action: swap, from_s: 3.0, track_id: 1}\n")
    with pytest.raises(RetrackError, match=r"corrections\[0\]: a swap needs other_track_id"):
        read_corrections(tmp_path / "bad.yaml")
    (tmp_path / "bad2.yaml").write_text("corrections:\n  - {action: teleport, from_s: 3.0, track_id: 1}\n")
    with pytest.raises(RetrackError, match="'teleport' is not one of move, swap, delete"):
        read_corrections(tmp_path / "bad2.yaml")


def test_unusable_frames_are_skipped_and_said(tmp_path):
    write_bag(tmp_path / "bag", broken_frames=(12, 13))
    result = retrack(tmp_path / "bag")
    assert [number for number, _ in result.skipped] == [12, 13]
    assert "not finite" in result.skipped[0][1]
    assert len(result.frames) == FRAMES - 2
    assert all(len(set(frame.values())) == 2 for frame in owners(result)[5:])  # both chicks tracked throughout
    done = subprocess.run([sys.executable, "-m", "poulbot.tooling.cli", "track", str(tmp_path / "bag"), "-o",
                           str(tmp_path / "tracks.csv")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "skipped 2 unusable frames (the first, frame 12:" in done.stderr and "Traceback" not in done.stderr


def test_the_live_ids_are_kept_and_a_correction_on_them_lands_on_its_chick(tmp_path):
    """The live tracker called the chicks 7 and 3 (the re-tracker calls them 0 and 1): the table carries 7 and 3,
    and a swap of 7 and 3 from 1.5 s exchanges the two chicks from then on."""
    write_bag(tmp_path / "bag", live_ids={"a": 7, "b": 3})
    plain = retrack(tmp_path / "bag")
    assert plain.relabelled == {0: 7, 1: 3} and plain.live_id_agreement > 0.99
    assert owners(plain)[5] == {7: "a", 3: "b"} and owners(plain)[-1] == {7: "a", 3: "b"}
    (tmp_path / "fix.yaml").write_text(
        f"corrections:\n  - {{action: swap, from_s: {START_S + 1.5}, track_id: 7, other_track_id: 3}}\n")
    result = retrack(tmp_path / "bag", read_corrections(tmp_path / "fix.yaml"))
    assert not result.refused
    seen = owners(result)
    before = [s for f, s in zip(result.frames, seen) if 0.4 < f.time_s - START_S < 1.45]
    after = [s for f, s in zip(result.frames, seen) if f.time_s - START_S >= 1.5]
    assert before and all(s == {7: "a", 3: "b"} for s in before)
    assert after and all(s == {7: "b", 3: "a"} for s in after)


def test_a_recorded_swap_of_ids_the_live_tracks_did_not_have_is_refused_not_applied_elsewhere(tmp_path):
    """The live tracker's ids are 7 and 3; an event swapping 0 and 1 (the re-tracker's own ids) names no live
    chick: it is reported with its time and ids, and the re-tracker's 0 and 1 are left alone."""
    write_bag(tmp_path / "bag", swap_event_at_s=1.5, live_ids={"a": 7, "b": 3})
    result = retrack(tmp_path / "bag", use_recorded_corrections=True)
    assert len(result.refused) == 1
    reason = result.refused[0][1]
    assert "swap 0 <-> 1 at" in reason and f"{START_S + 1.5:.3f}" in reason and "live track 0" in reason
    assert owners(result)[-1] == {7: "a", 3: "b"}


def test_a_correction_on_a_live_track_with_no_retracked_twin_is_reported(tmp_path):
    write_bag(tmp_path / "bag", live_ids={"a": 7, "b": 3}, phantom_frames=range(8, 16))
    (tmp_path / "fix.yaml").write_text(
        f"corrections:\n  - {{action: swap, from_s: {START_S + 1.5}, track_id: 9, other_track_id: 7}}\n")
    out = tmp_path / "tracks.csv"
    run = subprocess.run([sys.executable, "-m", "poulbot.tooling.cli", "track", str(tmp_path / "bag"),
                          "--corrections", str(tmp_path / "fix.yaml"), "-o", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run.stderr
    assert f"not applied: swap 9 <-> 7 at {START_S + 1.5:.3f} s: live track 9 matches no re-tracked track" in run.stderr
    rows = list(csv.DictReader(out.open()))
    late = {r["track_id"] for r in rows if float(r["time_s"]) > START_S + 2.0}
    assert late == {"7", "3"}  # nothing swapped, no track 9


@pytest.mark.parametrize("entry, words", [
    ("{action: delete, from_s: %s, track_id: 42}" % (START_S + 1.0), "no track 42 in the recording's live tracks"),
    ("{action: delete, from_s: %s, track_id: 7}" % (START_S + 60.0), "outside the recording's live tracks"),
], ids=["unknown id", "time outside"])
def test_a_correction_the_recording_cannot_hold_exits_2_writing_nothing(tmp_path, entry, words):
    write_bag(tmp_path / "bag", live_ids={"a": 7, "b": 3})
    (tmp_path / "fix.yaml").write_text(f"corrections:\n  - {entry}\n")
    out = tmp_path / "tracks.csv"
    run = subprocess.run([sys.executable, "-m", "poulbot.tooling.cli", "track", str(tmp_path / "bag"),
                          "--corrections", str(tmp_path / "fix.yaml"), "-o", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and words in run.stderr and "Traceback" not in run.stderr, run.stderr
    assert not out.exists()


def test_a_bag_without_foreground_exits_2(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from poulbot.bag.typestore import BagTypestore

    store = BagTypestore()
    store.ensure("poulbot_msgs/msg/ExperimentEvent")
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.add_connection("/experiment/events", "poulbot_msgs/msg/ExperimentEvent", typestore=store.store)
    run = subprocess.run([sys.executable, "-m", "poulbot.tooling.cli", "track", str(tmp_path / "bag"), "-o",
                          str(tmp_path / "tracks.csv")], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "no vision/foreground topic" in run.stderr
    assert not (tmp_path / "tracks.csv").exists()


def test_settings_given_for_a_bag_are_used_and_the_config_written_reproduces_the_run(tmp_path):
    """A bag without tracking/config is re-tracked with the defaults, said; `--settings FILE` (a tracker params
    file) is used instead, and the X_tracker_config.yaml written beside the table gives the same table again."""
    write_bag(tmp_path / "bag")
    (tmp_path / "settings.yaml").write_text("tracker:\n  ros__parameters: {animals: 2, seed: 5, confirm_frames: 4}\n")

    def track(*extra):
        return subprocess.run([sys.executable, "-m", "poulbot.tooling.cli", "track", str(tmp_path / "bag"), *extra],
                              capture_output=True, text=True, timeout=120)

    plain = track("-o", str(tmp_path / "plain.csv"))
    assert plain.returncode == 0 and "the defaults" in plain.stdout and "has no tracking/config" in plain.stdout
    given = track("--settings", str(tmp_path / "settings.yaml"), "-o", str(tmp_path / "given.csv"))
    assert given.returncode == 0 and "with the settings given" in given.stdout, given.stderr
    written = tmp_path / "given_tracker_config.yaml"
    import yaml

    parameters = yaml.safe_load(written.read_text())["tracker"]["ros__parameters"]
    assert (parameters["animals"], parameters["seed"], parameters["confirm_frames"]) == (2, 5, 4)
    again = track("--settings", str(written), "-o", str(tmp_path / "again.csv"))
    assert again.returncode == 0, again.stderr
    assert (tmp_path / "again.csv").read_bytes() == (tmp_path / "given.csv").read_bytes()
    (tmp_path / "typo.yaml").write_text("tracker:\n  ros__parameters: {animalz: 2}\n")
    typo = track("--settings", str(tmp_path / "typo.yaml"), "-o", str(tmp_path / "typo.csv"))
    assert typo.returncode == 2 and "'animalz' is not a setting of the tracker" in typo.stderr
    assert not (tmp_path / "typo.csv").exists()
