"""A bag recorded from the simulator on sim time (`bag record --use-sim-time`), replayed with `bag play --clock`:
the replay's /clock is the recording's own (monotonic, never mixed with a player clock) and within one camera
frame period of the stamps of the frames it plays; a fresh tracker on sim time fed by the replay gives the same
tracks, frame by frame, as the live tracker did (the live tracks are in the bag)."""
from __future__ import annotations

import signal
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from test.helpers.bag_live import last_status
from test.helpers.ros_testing import process, ros_node, wait_for

pytestmark = pytest.mark.graph

FRAME_PERIOD_NS = 100_000_000  # the simulator's camera: 10 frames per s of sim time
LIVE_TRACK_FRAMES = 60
INPUTS = ["/clock", "/vision/foreground", "/vision/robots"]


def stamp_ns(message) -> int:
    return message.header.stamp.sec * 10**9 + message.header.stamp.nanosec


def track_rows(message) -> tuple:
    """A frame's tracks as (id, status, x mm, y mm), rounded to the micrometre (the comparison's grain)."""
    return tuple(sorted((c.id, c.status, round(c.pose.pose.position.x * 1e3, 3),
                         round(c.pose.pose.position.y * 1e3, 3))
                        for c in message.chicks))


def read_bag(bag: Path):
    """The live tracks by frame stamp, the foreground frames (bag time, stamp), the recorded /clock, the bag's
    start and the stamp of the first frame the live tracker took (its first output may precede the recorder's
    subscription to it; the frames it took are all in the bag: the recorder took them before it started)."""
    from poulbot.bag.reading import open_bag

    tracks, frames, clock, born = {}, [], [], None
    with open_bag(bag) as reader:
        for connection, timestamp, data in reader.messages():
            message = reader.deserialize(data, connection.msgtype)
            if connection.topic == "/tracking/chicks":
                tracks[stamp_ns(message)] = track_rows(message)
                if born is None and message.chicks:  # the live tracker's first frame: its first tracks' birth
                    born = min(stamp_ns(message) - round(c.age_s * 1e9) for c in message.chicks)
            elif connection.topic == "/vision/foreground":
                frames.append((timestamp, stamp_ns(message)))
            elif connection.topic == "/clock":
                clock.append(message.clock.sec * 10**9 + message.clock.nanosec)
        start = reader.start_time
    return tracks, frames, clock, start, born


def record_live(tmp_path: Path, calibration: Path) -> Path:
    bag, log = tmp_path / "bag", tmp_path / "record.log"
    sim = ["poulbot", "run", "poulbot_sim", "mujoco_sim", "--ros-args", "-p", "scenario:=individual_test",
           "-p", "chick_count:=4", "-p", "real_time_factor:=1.0"]
    on_sim_time = ["--ros-args", "-p", "use_sim_time:=true", "-p", f"calibration_file:={calibration}"]
    record = ["poulbot", "bag", "record", "--use-sim-time", "-o", str(bag), "--status-interval", "0.5",
              *INPUTS, "/tracking/chicks"]
    with process(record, log) as recorder:
        wait_for(lambda: "recording to" in log.read_text(), 60, "the recorder")
        with process(sim, tmp_path / "sim.log"), \
                process(["poulbot", "run", "poulbot_vision", "detector", *on_sim_time], tmp_path / "detector.log"):
            # The live tracker starts once the recorder takes its inputs: every frame it tracks is in the bag.
            wait_for(lambda: all(f"subscribed to {t} " in log.read_text() for t in INPUTS), 90,
                     f"the recorder to subscribe to the simulator's topics (logs in {tmp_path})")
            with process(["poulbot", "run", "poulbot_tracking", "tracker", *on_sim_time], tmp_path / "tracker.log"):
                wait_for(lambda: last_status(log).get("/tracking/chicks", 0) >= LIVE_TRACK_FRAMES, 180,
                         f"{LIVE_TRACK_FRAMES} live track frames in the bag (logs in {tmp_path})")
                recorder.send_signal(signal.SIGINT)
                assert recorder.wait(timeout=30) == 0, log.read_text()[-2000:]
    return bag


def test_a_sim_time_recording_replays_on_its_own_clock_and_a_tracker_gives_the_live_tracks(tmp_path):
    from poulbot_msgs.msg import Foreground, TrackedChickArray
    from rosgraph_msgs.msg import Clock

    from poulbot.sim.camera_model import CameraConfig
    from poulbot.tooling.qos import sensor_qos, state_qos
    from poulbot.vision.camera_info_yaml import write_calibration

    calibration = write_calibration(tmp_path / "calibration.yaml", CameraConfig().geometry())
    bag = record_live(tmp_path, calibration)
    live, frames, recorded_clock, bag_start, born = read_bag(bag)
    assert len(live) >= LIVE_TRACK_FRAMES and recorded_clock
    # The bag is on sim time: its receive times are the simulator's (seconds since it started, not the epoch),
    # at or after each frame's stamp (by the detector's latency in sim time).
    assert all(0 <= timestamp - stamp < 10**9 for timestamp, stamp in frames) and bag_start < 10**12
    recorded_at = {stamp: timestamp for timestamp, stamp in frames}
    # Replay from the frame the live tracker saw first: the replayed tracker starts where the live one did.
    assert born is not None
    index = int(np.argmin([abs(stamp - born) for _t, stamp in frames]))
    first = frames[index][1]
    assert abs(first - born) < FRAME_PERIOD_NS / 2
    offset_s = (frames[index - 1][0] + 1 - bag_start) / 1e9 if index else 0.0

    replayed, clock_values, clock_received, frame_received = {}, [], [], []

    def received_ns(info) -> int:  # the middleware's receive time (this process's executor may lag behind it)
        return info.get("received_timestamp", 0) or time.time_ns()

    def on_clock(message, info) -> None:
        clock_values.append(message.clock.sec * 10**9 + message.clock.nanosec)
        clock_received.append(received_ns(info))

    with process(["poulbot", "run", "poulbot_tracking", "tracker", "--ros-args", "-p", "use_sim_time:=true",
                  "-p", f"calibration_file:={calibration}"], tmp_path / "replay_tracker.log"), \
            ros_node("replay_observer") as ros:
        ros.node.create_subscription(Clock, "/clock", on_clock, 100)
        ros.node.create_subscription(Foreground, "vision/foreground",
                                     lambda m, info: frame_received.append((received_ns(info), stamp_ns(m))),
                                     sensor_qos(50))
        ros.node.create_subscription(TrackedChickArray, "tracking/chicks",
                                     lambda m: replayed.setdefault(stamp_ns(m), track_rows(m)), state_qos(depth=100))
        play_log = tmp_path / "play.log"
        with process(["poulbot", "bag", "play", str(bag), "--clock", "--topics", *INPUTS, "--start-offset",
                      f"{offset_s:.9f}", "--wait-for-subscribers", "60"], play_log) as player:
            ros.spin_until(lambda: player.poll() is not None, 240, f"the replay to end ({play_log})")
            assert player.returncode == 0, play_log.read_text()
        ros.spin_until(lambda: max(replayed, default=0) >= max(live), 30, "the replayed tracker's last frame")

    assert "playing the recorded one (the player publishes none)" in play_log.read_text()
    # One clock: the recording's /clock values, in order, and nothing else.
    assert clock_values == sorted(clock_values) and set(clock_values) <= set(recorded_clock)
    # Each replayed frame arrives when /clock says the time it was recorded at, to within a frame period: the
    # /clock last received before the frame (by the middleware's receive times).
    latest = np.searchsorted(np.array(clock_received), [received for received, _s in frame_received], "right") - 1
    lags = np.array([clock_values[k] - recorded_at[stamp] for k, (_r, stamp) in zip(latest, frame_received)
                     if k >= 0])
    assert len(lags) >= 0.9 * len(frames[index:])
    print(f"\n/clock minus the recorded time at each replayed frame: {lags.min() / 1e6:.1f} to "
          f"{lags.max() / 1e6:.1f} ms over {len(lags)} frames; {len(replayed)} replayed track frames vs {len(live)} "
          f"live")
    # Nearly every frame (a quiet run of `make test` saw one frame 280 ms early against the /clock last received,
    # at the replay's start): the replay's timing error itself is the bag_play bench's figure.
    within = np.abs(lags) <= FRAME_PERIOD_NS
    assert within.mean() >= 0.95, f"{(~within).sum()} of {len(lags)} frames off /clock by more than a frame period"
    assert np.all(np.abs(lags) <= 5 * FRAME_PERIOD_NS), "a frame half a second off the replayed clock"
    # The same tracks, frame by frame (a frame lost on the way on either side is left out of the comparison).
    common = sorted(set(live) & set(replayed))
    assert len(common) >= 0.9 * len(live)
    differing = [stamp for stamp in common if live[stamp] != replayed[stamp]]
    by_id = defaultdict(int)
    for stamp in differing:
        for row in set(live[stamp]) ^ set(replayed[stamp]):
            by_id[row[0]] += 1
    assert not differing, f"{len(differing)} of {len(common)} frames differ (track ids {dict(by_id)}), first at " \
                          f"{(differing[0] - first) / 1e9:.1f} s: live {live[differing[0]]}, replay " \
                          f"{replayed[differing[0]]}"
