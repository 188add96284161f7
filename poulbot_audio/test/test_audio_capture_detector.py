"""The audio graph over DDS, every node its own process: a multichannel file played by audio_capture feeds
call_detector, whose calls are localised and attributed to the tracks the test publishes; the capture's FLAC
recording, replayed, gives the same call events; an absent capture device is reported and the node keeps
running; a file with the wrong channel count stops the node with the reason."""
import time

import numpy as np
import pytest
import soundfile
from poulbot_msgs.msg import ChickCall, TrackedChick, TrackedChickArray

from poulbot.audio.detection import detect_calls
from poulbot.audio.calls import microphone_ring
from poulbot.audio.simulation import CallPolicy, simulate_recording
from poulbot.tooling.qos import state_qos
from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph

FS = 48000
MICS = microphone_ring(8)
CHICKS = np.array([[2.4, 2.3], [0.6, 0.6], [0.75, 0.62], [0.62, 0.8]])   # one isolated, three together
ROBOT = np.array([[0.85, 0.85]])
TRACK_IDS = [11, 12, 13, 14]


def _run(name, *params):
    args = ["poulbot", "run", "poulbot_audio", name, "--ros-args"]
    for p in params:
        args += ["-p", p]
    return args


def _tracks_message(node):
    message = TrackedChickArray()
    message.header.stamp = node.get_clock().now().to_msg()
    message.header.frame_id = "arena"
    for track_id, (x, y) in zip(TRACK_IDS, CHICKS):
        chick = TrackedChick(id=track_id, status=TrackedChick.STATUS_CONFIRMED, confidence=1.0)
        chick.pose.pose.position.x, chick.pose.pose.position.y = float(x), float(y)
        chick.pose.covariance[0] = chick.pose.covariance[7] = 0.01 ** 2
        message.chicks.append(chick)
    return message


def _collect_calls(ros, tmp_path, tag, input_file, expected, *capture_params):
    """Run detector + capture on `input_file` until `expected` calls came (and a little longer for extras)."""
    calls, tracked = [], []
    ros.node.create_subscription(ChickCall, "audio/calls", calls.append, state_qos(depth=200))
    ros.node.create_subscription(TrackedChickArray, "audio/tracked_chicks", tracked.append, state_qos())
    tracks_pub = ros.node.create_publisher(TrackedChickArray, "tracking/chicks", state_qos())
    with process(_run("call_detector", "reliable:=true"), tmp_path / f"detector_{tag}.log"):
        ros.spin_until(lambda: tracks_pub.get_subscription_count() > 0, 20.0, "the detector")
        tracks_pub.publish(_tracks_message(ros.node))
        with process(_run("audio_capture", f"input_file:={input_file}", "reliable:=true", "playback_rate:=3.0",
                          "wait_for_subscribers:=1",
                          *capture_params), tmp_path / f"capture_{tag}.log"):
            deadline = time.monotonic() + 40.0
            while len(calls) < expected and time.monotonic() < deadline:
                tracks_pub.publish(_tracks_message(ros.node))
                ros.executor.spin_once(timeout_sec=0.1)
            settle = time.monotonic() + 1.0
            while time.monotonic() < settle:
                ros.executor.spin_once(timeout_sec=0.05)
    assert len(calls) >= expected, (f"{len(calls)} calls of {expected}; logs in {tmp_path}: "
                                    + (tmp_path / f"detector_{tag}.log").read_text()[-2000:])
    return calls, tracked


def _stamp_ns(t):
    return t.sec * 10**9 + t.nanosec


def test_file_capture_detects_localises_attributes_and_the_recording_replays_the_same(tmp_path):
    samples, truth = simulate_recording(lambda _t: (CHICKS, ROBOT, None), 6.0, MICS, CallPolicy(seed=2), FS,
                                        noise_rms=0.003, seed=3)
    wav = tmp_path / "arena.wav"
    soundfile.write(str(wav), samples, FS, subtype="FLOAT")
    reference = detect_calls(samples, FS)        # the same detector run offline on the whole file
    assert len(reference) >= 8
    recorded = tmp_path / "run" / "audio.flac"
    with ros_node("audio_test") as ros:
        live, tracked = _collect_calls(ros, tmp_path, "live", wav, len(reference), f"record_path:={recorded}")
    assert len(live) == len(reference)
    assert [c.call_type for c in live] == [e.call_type for e in reference]
    # every call is localised near a chick that called, and named as that chick's track
    right = 0
    for call in live:
        position = np.array([call.position.x, call.position.y])
        nearest = int(np.argmin(np.linalg.norm(CHICKS - position, axis=1)))
        assert np.linalg.norm(CHICKS[nearest] - position) < 0.1
        right += call.likely_track_id == TRACK_IDS[nearest]
    assert right / len(live) >= 0.9
    # the isolated chick's track is marked as calling in the republished tracks
    assert any(c.calling for m in tracked for c in m.chicks if c.id == TRACK_IDS[0])

    with ros_node("audio_replay") as ros:
        replayed, _ = _collect_calls(ros, tmp_path, "replay", recorded, len(live))
    assert len(replayed) == len(live)
    for a, b in zip(live, replayed):
        assert _stamp_ns(a.start) == _stamp_ns(b.start) and _stamp_ns(a.end) == _stamp_ns(b.end)
        assert a.call_type == b.call_type
        assert abs(a.position.x - b.position.x) < 0.005 and abs(a.position.y - b.position.y) < 0.005


def test_an_absent_device_is_reported_and_the_node_keeps_running(tmp_path):
    log = tmp_path / "capture.log"
    with process(_run("audio_capture", "device:=no_such_microphone_array", "device_retry_s:=0.2"), log) as node:
        deadline = time.monotonic() + 20.0
        while "is not available" not in (log.read_text() if log.exists() else "") and time.monotonic() < deadline:
            assert node.poll() is None, log.read_text()
            time.sleep(0.1)
        text = log.read_text()
        assert "audio input device no_such_microphone_array is not available" in text
        assert "retrying every 0.2 s" in text
        time.sleep(1.0)                          # several retries later: still up, reported once
        assert node.poll() is None
        assert log.read_text().count("is not available") == 1
        assert "Traceback" not in log.read_text()


def test_a_file_with_the_wrong_channel_count_stops_with_the_reason(tmp_path):
    six = tmp_path / "six.flac"
    soundfile.write(str(six), np.zeros((4800, 6), np.float32), FS)
    log = tmp_path / "capture.log"
    with process(_run("audio_capture", f"input_file:={six}"), log) as node:
        assert node.wait(timeout=30) == 2
    assert "has 6 channels where the array has 8" in log.read_text()


def test_the_detector_drops_and_reports_bad_frames_and_still_hears_the_good_ones(tmp_path):
    from poulbot_msgs.msg import AudioFrame

    from poulbot.audio.frames import AudioBlock
    from poulbot.audio.calls import DISTRESS
    from poulbot.audio.simulation import ArrayRenderer, synthesise_call
    from poulbot_audio.conversions import audio_frame_message

    renderer = ArrayRenderer(MICS, FS, noise_rms=0.003, seed=5)
    renderer.add(synthesise_call(DISTRESS, FS, np.random.default_rng(5)), (CHICKS[0, 0], CHICKS[0, 1], 0.05), 1.0)
    samples = renderer.render(0, 2 * FS)
    samples[int(1.1 * FS):int(1.1 * FS) + 50] = 1.0                     # a clipped stretch in the call
    calls = []
    log = tmp_path / "detector.log"
    with process(_run("call_detector", "reliable:=true"), log), ros_node("bad_frames") as ros:
        ros.node.create_subscription(ChickCall, "audio/calls", calls.append, state_qos(depth=50))
        frames = ros.node.create_publisher(AudioFrame, "audio/frames", state_qos(depth=100))
        ros.spin_until(lambda: frames.get_subscription_count() > 0, 20.0, "the detector")
        for k, first in enumerate(range(0, len(samples), 2400)):
            if k == 12:                                                    # lost: a gap of one frame
                continue
            message = audio_frame_message(AudioBlock(samples[first:first + 2400], FS, first, first * 10**9 // FS,
                                                     MICS))
            frames.publish(message)
            if k == 5:                                                     # a corrupt frame: sizes disagree
                message.samples_per_channel = 1000
                frames.publish(message)
            if k == 6:                                                     # six channels of an eight-mic array
                frames.publish(audio_frame_message(AudioBlock(samples[first:first + 2400, :6], FS, first + 2400,
                                                              0, MICS[:6])))
            ros.executor.spin_once(timeout_sec=0.01)
        ros.spin_until(lambda: calls, 20.0, "the call")
        ros.spin_until(lambda: "clipped on channel" in log.read_text(), 10.0, "the clipping report")
    text = log.read_text()
    assert "corrupt audio frame dropped: 19200 samples for channel_count 8 x samples_per_channel 1000" in text
    assert "frame of 6 channels dropped: the array has 8" in text
    assert "2400 samples (50.0 ms) lost before this block" in text
    assert len(calls) == 1 and calls[0].call_type == ChickCall.TYPE_DISTRESS
    assert np.hypot(calls[0].position.x - CHICKS[0, 0], calls[0].position.y - CHICKS[0, 1]) < 0.1
