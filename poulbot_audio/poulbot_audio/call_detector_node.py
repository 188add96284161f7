"""call_detector: chick calls from `audio/frames`, localised on the arena floor and attributed to the tracks.

Subscribes `audio/frames` and `tracking/chicks`; publishes `audio/calls` (poulbot_msgs/ChickCall: start, end,
type, peak frequency, level, position with covariance, the likely track and the candidates) and
`audio/tracked_chicks`, the tracks of every `tracking/chicks` message with `calling` set for the chicks a call
was attributed to within `calling_window_s`. Frames with a wrong channel count, non-finite samples or out of
order are dropped and counted; lost frames and clipping are reported (poulbot.audio.frames)."""
from __future__ import annotations

import time

import numpy as np
from poulbot_msgs.msg import AudioFrame, ChickCall, TrackedChickArray
from rclpy.node import Node

from poulbot.audio.detection import DetectorConfig
from poulbot.audio.frames import BlockChecker
from poulbot.audio.fusion import CallFusion
from poulbot.audio.localisation import SrpPhatLocaliser
from poulbot.audio.pipeline import CallPipeline
from poulbot.audio.calls import CALL_TYPE_NAMES, SPEED_OF_SOUND_MPS
from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import sensor_qos, state_qos
from poulbot.tooling.ros_params import ParamSpec, ParameterNode
from poulbot_audio.conversions import (FrameMessageError, audio_block, chick_call_message, stamp_to_ns,
                                       track_estimates, with_calling)

PARAMETERS = [
    ParamSpec("band_low_hz", 2500.0, "lower edge of the chick-call band", range=(100.0, 20000.0), read_only=True),
    ParamSpec("band_high_hz", 5000.0, "upper edge of the chick-call band", range=(200.0, 24000.0), read_only=True),
    ParamSpec("on_db", 12.0, "a call starts this far above the band's noise floor", range=(1.0, 60.0),
              read_only=True),
    ParamSpec("off_db", 6.0, "... and lasts while above this", range=(0.0, 60.0), read_only=True),
    ParamSpec("drop_db", 20.0, "... and while within this of the call's loudest frame (cuts reverberant tails)",
              range=(1.0, 200.0), read_only=True),
    ParamSpec("tonality_db", 6.0, "band peak over band mean needed to start a call", range=(0.0, 40.0),
              read_only=True),
    ParamSpec("min_duration_s", 0.025, "shorter sounds are not calls", range=(0.001, 1.0), read_only=True),
    ParamSpec("source_height_m", 0.05, "height of a calling chick's beak (the localisation plane)",
              range=(0.0, 0.6), read_only=True),
    ParamSpec("grid_step_m", 0.02, "coarse localisation grid over the floor", range=(0.005, 0.2), read_only=True),
    ParamSpec("speed_of_sound_mps", SPEED_OF_SOUND_MPS, "at the arena's temperature (349 at 30 C)",
              range=(300.0, 400.0), read_only=True),
    ParamSpec("clutter_probability", 0.05, "prior that a call comes from no track (untracked chick, echo)",
              range=(0.0, 1.0)),
    ParamSpec("min_probability", 0.5, "a call names its most likely track only above this probability",
              range=(0.0, 1.0)),
    ParamSpec("calling_window_s", 1.0, "a track is 'calling' for this long after a call attributed to it",
              range=(0.0, 60.0)),
    ParamSpec("reliable", False, "subscribe frames reliably (replays where no block may be lost)", read_only=True),
]


def _validate(values) -> str | None:
    if values["band_low_hz"] >= values["band_high_hz"]:
        return f"band_low_hz {values['band_low_hz']} must be below band_high_hz {values['band_high_hz']}"
    if values["off_db"] > values["on_db"]:
        return f"off_db {values['off_db']} must not exceed on_db {values['on_db']} (hysteresis)"
    return None


class CallDetectorNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("call_detector", PARAMETERS, validate=_validate, **node_kwargs)
        self.fusion = CallFusion()
        self._retune(None)
        self.add_post_set_parameters_callback(self._retune)
        self.pipeline: CallPipeline | None = None
        self.checker: BlockChecker | None = None
        self.geometry = None
        self.tracks: TrackedChickArray | None = None
        self.recent_callers: dict[int, int] = {}     # track id -> stamp (ns) of its latest call
        self.calls_published = 0
        self.frames_refused = 0
        self._warned: dict[str, float] = {}
        qos = state_qos(depth=100) if self.params.values["reliable"] else sensor_qos(depth=50)
        self.calls_pub = self.create_publisher(ChickCall, "audio/calls", state_qos())
        self.tracks_pub = self.create_publisher(TrackedChickArray, "audio/tracked_chicks", state_qos())
        self.create_subscription(AudioFrame, "audio/frames", self._on_frame, qos)
        self.create_subscription(TrackedChickArray, "tracking/chicks", self._on_tracks, state_qos())

    def _retune(self, _parameters) -> None:
        p = self.params.values
        self.fusion.clutter_probability, self.fusion.min_probability = p["clutter_probability"], p["min_probability"]

    def _build(self, block) -> None:
        p = self.params.values
        config = DetectorConfig(band_hz=(p["band_low_hz"], p["band_high_hz"]), on_db=p["on_db"], off_db=p["off_db"],
                                drop_db=p["drop_db"], tonality_db=p["tonality_db"],
                                min_duration_s=p["min_duration_s"])
        localiser = SrpPhatLocaliser(block.microphone_positions_m, block.sample_rate_hz,
                                     band_hz=config.band_hz, source_height_m=p["source_height_m"],
                                     grid_step_m=p["grid_step_m"], speed_of_sound_mps=p["speed_of_sound_mps"])
        self.pipeline = CallPipeline(block.microphone_positions_m, block.sample_rate_hz, config, localiser)
        self.checker = BlockChecker(block.channel_count, block.sample_rate_hz)
        self.geometry = (block.sample_rate_hz, block.microphone_positions_m.copy())
        self.get_logger().info(f"array of {block.channel_count} microphones at {block.sample_rate_hz} Hz; band "
                               f"{config.band_hz[0]:g}-{config.band_hz[1]:g} Hz; stream joined at sample "
                               f"{block.first_sample_index}")

    def _on_frame(self, message: AudioFrame) -> None:
        try:
            block = audio_block(message)
        except FrameMessageError as error:
            self._refuse(f"corrupt audio frame dropped: {error}")
            return
        if block.microphone_positions_m is None:
            self._refuse("audio frame without microphone positions dropped: the capture must give them",
                         kind="geometry")
            return
        if self.pipeline is None:
            self._build(block)
        elif block.channel_count != self.checker.channel_count:
            self._refuse(f"frame of {block.channel_count} channels dropped: the array has "
                         f"{self.checker.channel_count}", kind="channels")
            return
        elif (block.sample_rate_hz != self.geometry[0]
              or not np.allclose(block.microphone_positions_m, self.geometry[1])):
            self.get_logger().warning("the array's geometry or sample rate changed: starting afresh")
            self._build(block)
        report = self.checker.check(block)
        if not report.ok:
            self._refuse(f"audio frame dropped: {report.problem}", kind="refused")
            return
        if report.dropped_samples:
            lost = report.dropped_samples
            self._warn("gap", f"{lost} samples ({lost / block.sample_rate_hz * 1e3:.1f} ms) lost before this block "
                              f"({self.checker.health.dropped_samples} in all)")
        if report.clipped_channels:
            self._warn("clipping", f"clipped on channel(s) {', '.join(map(str, report.clipped_channels))}: lower "
                                   f"the input gain ({self.checker.health.clipped_blocks} clipped frames in all)")
        for call in self.pipeline.push(block.first_sample_index, block.samples, block.stamp_ns):
            self._publish(call)

    def _refuse(self, problem: str, kind: str = "corrupt") -> None:
        self.frames_refused += 1
        self._warn(kind, f"{problem} ({self.frames_refused} dropped so far)")

    def _warn(self, kind: str, text: str) -> None:
        """Each kind of problem is logged when first seen, then at most every 5 s (not hidden by another)."""
        now = time.monotonic()
        if now - self._warned.get(kind, -1e9) >= 5.0:
            self._warned[kind] = now
            self.get_logger().warning(text)

    def _publish(self, call) -> None:
        if call.localisation.localised:
            attribution = self.fusion.attribute(call.localisation.position_m, call.localisation.covariance_m2,
                                                track_estimates(self.tracks, call.start_ns))
        else:
            attribution = self.fusion.attribute((np.nan, np.nan), np.eye(2), [])
        message = chick_call_message(call, attribution, self.pipeline.fs)
        self.calls_pub.publish(message)
        self.calls_published += 1
        if attribution.likely_track_id != message.NO_TRACK:
            self.recent_callers[attribution.likely_track_id] = call.start_ns
        p = call.localisation.position_m
        caller = ("no track" if attribution.likely_track_id == message.NO_TRACK
                  else f"track {attribution.likely_track_id}")
        self.get_logger().info(f"{CALL_TYPE_NAMES.get(call.event.call_type, '?')} call at ({p[0]:.2f}, {p[1]:.2f}) m"
                               f" -> {caller} ({attribution.likely_probability:.2f})", throttle_duration_sec=1.0)

    def _on_tracks(self, message: TrackedChickArray) -> None:
        self.tracks = message
        now = stamp_to_ns(message.header.stamp)
        window = self.params.values["calling_window_s"] * 1e9
        calling = {i for i, t in self.recent_callers.items() if abs(now - t) <= window}
        self.tracks_pub.publish(with_calling(message, calling))


main = main_for(CallDetectorNode)
