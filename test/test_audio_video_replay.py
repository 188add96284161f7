"""Audio and video recorded together and replayed give the same call events. The simulated arena (camera and
ground truth), its sound at the microphone array (sim_audio), ideal tracks (ground_truth_perception) and the
call detector run live, each its own process, while `poulbot bag record` records the camera, the audio frames
and the tracks in one bag. Replaying the bag into a fresh call detector gives the calls heard live: same start
and end stamps, same types, same positions; and the bag's camera frames and audio cover the same time."""
from __future__ import annotations

import signal
import subprocess
import time

import pytest

from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph

SIM_SECONDS = 8.0


def _stamp_ns(t):
    return t.sec * 10**9 + t.nanosec


def test_recorded_audio_and_video_replay_into_the_same_calls(tmp_path):
    from rosbags.highlevel import AnyReader
    from poulbot_msgs.msg import ChickCall

    from poulbot.tooling.qos import state_qos

    bag = tmp_path / "trial"
    run = ["poulbot", "run"]
    topics = ["/camera/image_raw", "/audio/frames", "/tracking/chicks", "/sim/ground_truth"]
    heard = []
    with ros_node("audio_video_test") as ros:
        ros.node.create_subscription(ChickCall, "audio/calls", heard.append, state_qos(depth=500))
        with process(run + ["poulbot_audio", "call_detector", "--ros-args", "-p", "reliable:=true"],
                     tmp_path / "detector_live.log"), \
                process(run + ["poulbot_audio", "sim_audio", "--ros-args", "-p", "reliable:=true", "-p", "seed:=4"],
                        tmp_path / "sim_audio.log"), \
                process(run + ["poulbot_sim", "ground_truth_perception", "--ros-args", "-p", "publish_robots:=false"],
                        tmp_path / "perception.log"), \
                process(["poulbot", "bag", "record", "-o", str(bag), *topics], tmp_path / "record.log") as recorder:
            # The audio and track publishers exist before any data: the recorder (and the detector) are on them
            # first; the camera and truth topics appear with the simulator, and the recorder picks them up then.
            ros.spin_until(lambda: ros.node.count_subscribers("/audio/frames") >= 2
                           and ros.node.count_subscribers("/tracking/chicks") >= 2
                           and ros.node.count_subscribers("/sim/ground_truth") >= 2, 60.0,
                           f"the recorder and the audio nodes (logs in {tmp_path})")
            with process(run + ["poulbot_sim", "mujoco_sim", "--ros-args", "-p", "scenario:=group_test", "-p",
                                "real_time_factor:=1.0"], tmp_path / "sim.log"):
                started = time.monotonic()
                ros.spin_until(lambda: len(heard) >= 3 and time.monotonic() - started > SIM_SECONDS, 90.0,
                               f"calls heard live (logs in {tmp_path})")
            # the simulator has stopped: the last frames reach the detector and the recorder
            count = len(heard)
            while True:
                try:
                    ros.spin_until(lambda: len(heard) > count, 3.0, "another call")
                    count = len(heard)
                except TimeoutError:
                    break
            recorder.send_signal(signal.SIGINT)
            try:
                recorder.wait(timeout=20)
            except subprocess.TimeoutExpired:
                pytest.fail(f"the recorder did not stop on SIGINT (log {tmp_path / 'record.log'})")
        assert recorder.returncode == 0, (tmp_path / "record.log").read_text()[-2000:]

        # The time each message covers by its own stamps (the simulator's clock, which the audio follows), not by
        # when the recorder got it: on a loaded machine the audio node falls behind and catches up at the end.
        with AnyReader([bag]) as reader:
            spans = {}
            wanted = [c for c in reader.connections if c.topic in ("/camera/image_raw", "/audio/frames")]
            for connection, _received, raw in reader.messages(connections=wanted):
                message = reader.deserialize(raw, connection.msgtype)
                start = end = _stamp_ns(message.header.stamp)
                if connection.topic == "/audio/frames":
                    end = start + round(message.samples_per_channel * 1e9 / message.sample_rate_hz)
                first, last, n = spans.get(connection.topic, (start, end, 0))
                spans[connection.topic] = (min(first, start), max(last, end), n + 1)
        video, audio = spans["/camera/image_raw"], spans["/audio/frames"]
        video_rate_hz = (video[2] - 1) / ((video[1] - video[0]) / 1e9)
        assert video[2] > 30 and audio[2] > 0 and video_rate_hz > 8.0  # the 10 Hz camera, every frame
        overlap = min(video[1], audio[1]) - max(video[0], audio[0])
        # On one clock, in step: both end with the simulator, and the shorter span lies within the other. Each
        # starts when its publisher and the recorder (or the audio node and the simulator) have discovered each
        # other, which on a loaded machine can take the first second or two.
        assert abs(video[1] - audio[1]) < 0.2e9, (video, audio)
        assert overlap > 0.9 * min(video[1] - video[0], audio[1] - audio[0]), (video, audio)

        heard_live = list(heard)
        heard.clear()
        replayed = heard
        with process(run + ["poulbot_audio", "call_detector", "--ros-args", "-p", "reliable:=true"],
                     tmp_path / "detector_replay.log"):
            ros.spin_until(lambda: ros.node.count_subscribers("/audio/frames") > 0, 30.0, "the replay detector")
            with process(["poulbot", "bag", "play", str(bag), "--wait-for-subscribers", "30", "--topics",
                          "/audio/frames", "/tracking/chicks"], tmp_path / "play.log") as player:
                ros.spin_until(lambda: player.poll() is not None and len(replayed) >= len(heard_live), 90.0,
                               f"the replayed calls ({len(heard_live)} heard live; logs in {tmp_path})")
    assert len(replayed) == len(heard_live) >= 3
    for a, b in zip(heard_live, replayed):
        assert _stamp_ns(a.start) == _stamp_ns(b.start) and _stamp_ns(a.end) == _stamp_ns(b.end)
        assert a.call_type == b.call_type
        assert abs(a.position.x - b.position.x) < 0.005 and abs(a.position.y - b.position.y) < 0.005
    print(f"{len(heard_live)} calls heard live and again from the bag; camera {video[2]} frames, audio "
          f"{audio[2]} frames over the same {overlap / 1e9:.1f} s (camera from {video[0]}, audio from {audio[0]} ns)")
