"""sim_audio renders the simulated arena's calls for the microphone array from sim/ground_truth; call_detector,
another process, hears them: the isolated chick's distress calls are localised at it and attributed to its
track, and the grouped chicks' calls are pleasure calls."""
import numpy as np
import pytest
from poulbot_msgs.msg import (AudioFrame, ChickCall, GroundTruthAgent, GroundTruthAgentArray, SoundCall, TrackedChick,
                              TrackedChickArray)

from poulbot.audio.evaluation import truth_events
from poulbot.audio.simulation import EmittedCall
from poulbot.tooling.qos import state_qos
from poulbot.tooling.stamps import stamp_to_s
from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph

CHICKS = np.array([[2.3, 2.1], [0.7, 0.6], [0.85, 0.62], [0.72, 0.8]])
ROBOT = (1.0, 0.9)


def _truth(step, stamp_ns):
    message = GroundTruthAgentArray(step=step)
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    message.agents.append(GroundTruthAgent(name="poulbot1", id=0, kind=GroundTruthAgent.KIND_ROBOT,
                                           x_m=ROBOT[0], y_m=ROBOT[1], activity="stopped"))
    for i, (x, y) in enumerate(CHICKS):
        message.agents.append(GroundTruthAgent(name=f"chick_{i:02d}", id=i, kind=GroundTruthAgent.KIND_CHICK,
                                               behavioral_class=1, x_m=float(x), y_m=float(y), activity="resting"))
    return message


def _tracks(stamp_ns):
    message = TrackedChickArray()
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    for i, (x, y) in enumerate(CHICKS):
        chick = TrackedChick(id=100 + i, status=TrackedChick.STATUS_CONFIRMED)
        chick.pose.pose.position.x, chick.pose.pose.position.y = float(x), float(y)
        chick.pose.covariance[0] = chick.pose.covariance[7] = 0.015 ** 2
        message.chicks.append(chick)
    return message


def _s(stamp):
    return stamp_to_s(stamp)


def test_simulated_calls_are_heard_localised_and_attributed(tmp_path):
    run = ["poulbot", "run", "poulbot_audio"]
    heard, made, frames = [], [], []
    with process(run + ["sim_audio", "--ros-args", "-p", "reliable:=true", "-p", "seed:=4"],
                 tmp_path / "sim_audio.log"), \
            process(run + ["call_detector", "--ros-args", "-p", "reliable:=true"], tmp_path / "detector.log"), \
            ros_node("sim_audio_test") as ros:
        ros.node.create_subscription(ChickCall, "audio/calls", heard.append, state_qos(depth=200))
        ros.node.create_subscription(ChickCall, "sim/calls", made.append, state_qos(depth=200))
        truth_pub = ros.node.create_publisher(GroundTruthAgentArray, "sim/ground_truth", state_qos())
        tracks_pub = ros.node.create_publisher(TrackedChickArray, "tracking/chicks", state_qos())
        call_pub = ros.node.create_publisher(SoundCall, "poulbot1/call", state_qos())
        ros.node.create_subscription(AudioFrame, "audio/frames", frames.append, state_qos(depth=200))
        ros.spin_until(lambda: truth_pub.get_subscription_count() > 0 and tracks_pub.get_subscription_count() > 0
                       and call_pub.get_subscription_count() > 0 and ros.node.count_publishers("audio/calls") > 0,
                       20.0, "the audio nodes")
        call_pub.publish(SoundCall(action=SoundCall.ACTION_PLAY, sound_name="maternal", frequency_hz=450.0,
                                   repetitions=0))     # the robot calls until told to stop
        start_ns = 1_000 * 10**9
        for step in range(80):                  # 8 s of sim time at 10 Hz, about twice real time
            stamp = start_ns + step * 100_000_000
            tracks_pub.publish(_tracks(stamp))
            truth_pub.publish(_truth(step, stamp))
            ros.executor.spin_once(timeout_sec=0.05)
        # everything rendered has reached this node (the calls made are published before the frames)
        ros.spin_until(lambda: len(frames) >= 155, 30.0, "the rendered frames")
        # overlapping calls are heard as one: wait for the calls made to be heard, as events
        events = truth_events([EmittedCall(m.likely_track_id, m.call_type, _s(m.start), _s(m.end) - _s(m.start),
                                           None) for m in made if _s(m.start) < 1_007.5])
        ros.spin_until(lambda: len(heard) >= 0.9 * len(events), 20.0, "the detector to catch up")
    assert len(made) >= 12 and {m.call_type for m in made} == {ChickCall.TYPE_DISTRESS, ChickCall.TYPE_PLEASURE}
    assert all(m.likely_track_id == 0 for m in made if m.call_type == ChickCall.TYPE_DISTRESS)  # the isolated one
    distress = [c for c in heard if c.call_type == ChickCall.TYPE_DISTRESS]
    assert len(distress) >= 6
    errors = [np.hypot(c.position.x - CHICKS[0, 0], c.position.y - CHICKS[0, 1]) for c in distress]
    assert np.median(errors) < 0.05
    assert np.mean([c.likely_track_id == 100 for c in distress]) >= 0.9
    # the robot's maternal clucks are in the audio (at 450 Hz, near the robot's microphone) but are not calls
    samples = np.concatenate([np.asarray(f.samples, np.float32).reshape(-1, f.channel_count) for f in frames[-40:]])
    spectrum = np.abs(np.fft.rfft(samples[:, 0] * np.hanning(len(samples))))    # microphone 0 at corner A
    freqs = np.fft.rfftfreq(len(samples), 1 / 48000)
    assert spectrum[np.abs(freqs - 450) < 5].max() > 30 * np.median(spectrum[(freqs > 300) & (freqs < 2000)])
    pleasure = [c for c in heard if c.call_type == ChickCall.TYPE_PLEASURE]
    assert all(np.hypot(c.position.x - 0.75, c.position.y - 0.67) < 0.3 for c in pleasure)
