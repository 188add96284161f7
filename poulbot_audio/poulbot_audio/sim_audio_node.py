"""sim_audio: what the microphone array would hear in the simulated arena, from `sim/ground_truth`.

Chicks call by their state (poulbot.audio.simulation.CallPolicy: isolated -> distress, near the robot or a mate
-> pleasure, asleep -> silent); a robot whose speaker plays (its `<robot>/call` commands, or `calling` in the
ground truth) gives low maternal clucks (below the chick-call band). The sound is rendered at the microphones
(free field, or pyroomacoustics' image sources of the arena with `reverberation`) and published on
`audio/frames` like the capture node's, in sim time, up to the latest ground truth. The calls made are published on `sim/calls` (ChickCall, likely_track_id = the chick's number,
probability 1) as the truth to score against."""
from __future__ import annotations

import numpy as np
from poulbot_msgs.msg import AudioFrame, ChickCall, GroundTruthAgentArray, SoundCall
from rclpy.node import Node

from poulbot.audio.frames import AudioBlock
from poulbot.audio.calls import microphone_ring
from poulbot.audio.simulation import ArrayRenderer, CallPolicy, room_impulse_responses, synthesise_call
from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import sensor_qos, state_qos
from poulbot.tooling.ros_params import ParamSpec, ParameterNode
from poulbot_audio.conversions import audio_frame_message, scene_from_ground_truth, stamp_from_ns, stamp_to_ns

PARAMETERS = [
    ParamSpec("microphone_positions", [float(v) for v in microphone_ring(8).ravel()],
              "x y z of every microphone in channel order, arena frame, metres", read_only=True),
    ParamSpec("sample_rate_hz", 48000, "sampling rate", range=(8000, 192000), read_only=True),
    ParamSpec("block_size", 2400, "samples per channel in one audio/frames message", range=(64, 96000),
              read_only=True),
    ParamSpec("noise_rms", 0.003, "white noise per channel (full scale 1)", range=(0.0, 1.0), read_only=True),
    ParamSpec("reverberation", False, "render through pyroomacoustics' image sources of the arena (slower)",
              read_only=True),
    ParamSpec("isolation_distance_m", 0.5, "farther than this from every mate and robot: distress calls",
              range=(0.05, 5.0), read_only=True),
    ParamSpec("company_distance_m", 0.25, "closer than this to a mate or robot: pleasure calls",
              range=(0.01, 5.0), read_only=True),
    ParamSpec("distress_rate_hz", 4.0, "calls per second within a distress bout", range=(0.1, 20.0),
              read_only=True),
    ParamSpec("pleasure_rate_hz", 0.4, "pleasure calls per second of a chick in company", range=(0.0, 10.0),
              read_only=True),
    ParamSpec("robot_ids", ["poulbot1"], "robots whose <robot>/call commands play on their speaker", read_only=True),
    ParamSpec("reliable", False, "publish frames reliably (tests, offline runs)", read_only=True),
    ParamSpec("seed", 0, "random seed of the calls and the noise", range=(0, 2**31 - 1), read_only=True),
]

_CLUCK_HZ, _CLUCK_S, _CLUCKS_PER_S = 450.0, 0.08, 3.0   # a hen's maternal clucks: low, short, repeated


def _validate(values) -> str | None:
    if len(values["microphone_positions"]) % 3 or len(values["microphone_positions"]) < 9:
        return "microphone_positions needs x y z for each of at least 3 microphones"
    if values["company_distance_m"] >= values["isolation_distance_m"]:
        return "company_distance_m must be below isolation_distance_m"
    return None


class SimAudioNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("sim_audio", PARAMETERS, validate=_validate, **node_kwargs)
        p = self.params.values
        self.mics = np.asarray(p["microphone_positions"], float).reshape(-1, 3)
        self.fs, self.block_size = p["sample_rate_hz"], p["block_size"]
        self.policy = CallPolicy(isolation_distance_m=p["isolation_distance_m"],
                                 company_distance_m=p["company_distance_m"], distress_rate_hz=p["distress_rate_hz"],
                                 pleasure_rate_hz=p["pleasure_rate_hz"], seed=p["seed"])
        rir = room_impulse_responses(self.mics, self.fs) if p["reverberation"] else None
        self.renderer = ArrayRenderer(self.mics, self.fs, p["noise_rms"], seed=p["seed"] + 1, impulse_responses=rir)
        self.rng = np.random.default_rng(p["seed"] + 2)
        self.start_ns: int | None = None
        self.last_s = 0.0
        self.next_index = 0
        self.next_cluck_s = 0.0
        qos = state_qos(depth=50) if p["reliable"] else sensor_qos(depth=20)
        self.frames_pub = self.create_publisher(AudioFrame, "audio/frames", qos)
        self.calls_pub = self.create_publisher(ChickCall, "sim/calls", state_qos(depth=100))
        self.create_subscription(GroundTruthAgentArray, "sim/ground_truth", self._on_truth, state_qos(depth=100))
        self.speaker_until_s: dict[str, float] = {}     # robot -> sim time its speaker stops
        self.speaker_hz: dict[str, float] = {}
        for robot_id in p["robot_ids"]:
            self.create_subscription(SoundCall, f"{robot_id}/call", lambda m, r=robot_id: self._on_call(r, m),
                                     state_qos())

    def _on_call(self, robot_id: str, message: SoundCall) -> None:
        if message.action == SoundCall.ACTION_STOP:
            self.speaker_until_s[robot_id] = -1.0
            return
        if message.repetitions == 0 or message.repetition_rate_hz <= 0:
            length = np.inf
        else:
            length = message.repetitions / message.repetition_rate_hz
        self.speaker_until_s[robot_id] = self.last_s + length
        self.speaker_hz[robot_id] = message.frequency_hz if message.frequency_hz > 0 else _CLUCK_HZ

    def _on_truth(self, message: GroundTruthAgentArray) -> None:
        now_ns = stamp_to_ns(message.header.stamp)
        if self.start_ns is None:
            self.start_ns = now_ns
        now_s = (now_ns - self.start_ns) * 1e-9
        dt = now_s - self.last_s
        if dt < 0:
            self.get_logger().warning("ground truth went back in time: ignored", throttle_duration_sec=5.0)
            return
        chicks, sleeping, robots, robot_calling, robot_names = scene_from_ground_truth(message)
        robot_calling = robot_calling | np.array([self.speaker_until_s.get(n, -1.0) > self.last_s
                                                  for n in robot_names], bool)
        for call in self.policy.step(self.last_s, dt, chicks, robots, sleeping):
            wave = synthesise_call(call.call_type, self.fs, self.rng)
            self.renderer.add(wave, call.position_m, call.start_s)
            self._publish_truth(call, len(wave) / self.fs)
        for position, name in zip(robots[robot_calling], np.array(robot_names)[robot_calling]):
            while self.next_cluck_s < now_s:
                t = np.arange(int(_CLUCK_S * self.fs)) / self.fs
                cluck = 0.3 * np.sin(2 * np.pi * self.speaker_hz.get(name, _CLUCK_HZ) * t) * np.hanning(len(t))
                self.renderer.add(cluck, (position[0], position[1], 0.15), max(self.next_cluck_s, self.last_s))
                self.next_cluck_s = max(self.next_cluck_s, self.last_s) + 1.0 / _CLUCKS_PER_S
        self.last_s = now_s
        while (self.next_index + self.block_size) / self.fs <= now_s:
            samples = self.renderer.render(self.next_index, self.block_size)
            stamp = self.start_ns + round(self.next_index * 1e9 / self.fs)
            self.frames_pub.publish(audio_frame_message(AudioBlock(samples, self.fs, self.next_index, stamp,
                                                                   self.mics)))
            self.next_index += self.block_size

    def _publish_truth(self, call, duration_s: float) -> None:
        start_ns = self.start_ns + round(call.start_s * 1e9)
        message = ChickCall(call_type=int(call.call_type), likely_track_id=int(call.chick_index),
                            likely_track_probability=1.0)
        message.header.stamp = message.start = stamp_from_ns(start_ns)
        message.header.frame_id = "arena"
        message.end = stamp_from_ns(start_ns + round(duration_s * 1e9))
        message.position.x, message.position.y, message.position.z = (float(v) for v in call.position_m)
        self.calls_pub.publish(message)


main = main_for(SimAudioNode)
