"""Messages <-> core types for the audio nodes."""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from poulbot_msgs.msg import AudioFrame, ChickCall, GroundTruthAgent, TrackedChick, TrackedChickArray

from poulbot.audio.frames import AudioBlock
from poulbot.audio.fusion import Attribution, TrackEstimate
from poulbot.audio.pipeline import LocalisedCall
from poulbot.tooling.ros_messages import stamp_from_ns, stamp_to_ns  # noqa: F401 - shared helpers


class FrameMessageError(ValueError):
    """An AudioFrame whose fields disagree with each other."""


def audio_frame_message(block: AudioBlock) -> AudioFrame:
    message = AudioFrame(sample_rate_hz=int(block.sample_rate_hz), channel_count=block.channel_count,
                         samples_per_channel=len(block.samples), first_sample_index=int(block.first_sample_index))
    message.header.stamp = stamp_from_ns(block.stamp_ns)
    message.header.frame_id = "arena"
    if block.microphone_positions_m is not None:
        message.microphone_positions = [Point(x=float(x), y=float(y), z=float(z))
                                        for x, y, z in block.microphone_positions_m]
    message.samples = np.ascontiguousarray(block.samples, np.float32).ravel()  # sample-major, interleaved
    return message


def audio_block(message: AudioFrame) -> AudioBlock:
    """The block a frame carries; a frame whose sizes disagree raises FrameMessageError naming the fields."""
    channels, count = int(message.channel_count), int(message.samples_per_channel)
    samples = np.asarray(message.samples, np.float32)
    if channels <= 0 or samples.size != channels * count:
        raise FrameMessageError(f"{samples.size} samples for channel_count {channels} x samples_per_channel "
                                f"{count}")
    if message.microphone_positions and len(message.microphone_positions) != channels:
        raise FrameMessageError(f"{len(message.microphone_positions)} microphone positions for {channels} channels")
    mics = (np.array([[p.x, p.y, p.z] for p in message.microphone_positions])
            if message.microphone_positions else None)
    return AudioBlock(samples.reshape(count, channels), int(message.sample_rate_hz), int(message.first_sample_index),
                      stamp_to_ns(message.header.stamp), mics)


def track_estimates(message: TrackedChickArray | None, at_ns: int) -> list[TrackEstimate]:
    """The tracks still followed (not lost), with their position covariance and age at `at_ns`."""
    if message is None:
        return []
    age_s = max(0.0, (at_ns - stamp_to_ns(message.header.stamp)) * 1e-9)
    tracks = []
    for chick in message.chicks:
        if chick.status == TrackedChick.STATUS_LOST:
            continue
        c = chick.pose.covariance
        covariance = np.array([[c[0], c[1]], [c[6], c[7]]], float)
        if not np.all(np.isfinite(covariance)) or np.linalg.det(covariance) <= 0:
            covariance = np.eye(2) * 0.02 ** 2      # a track without a usable covariance: a chick's size
        position = chick.pose.pose.position
        velocity = chick.velocity.twist.linear
        tracks.append(TrackEstimate(int(chick.id), np.array([position.x, position.y]), covariance,
                                    np.array([velocity.x, velocity.y]), age_s + chick.time_since_seen_s))
    return tracks


def chick_call_message(call: LocalisedCall, attribution: Attribution, sample_rate_hz: int) -> ChickCall:
    loc = call.localisation
    message = ChickCall(call_type=int(call.event.call_type), peak_frequency_hz=float(call.event.peak_frequency_hz),
                        level_db=float(call.event.level_dbfs), likely_track_id=int(attribution.likely_track_id),
                        likely_track_probability=float(attribution.likely_probability),
                        candidate_track_ids=[int(i) for i in attribution.track_ids],
                        candidate_probabilities=[float(p) for p in attribution.probabilities])
    message.header.stamp = message.start = stamp_from_ns(call.start_ns)
    message.header.frame_id = "arena"
    message.end = stamp_from_ns(call.end_ns)
    message.position = Point(x=float(loc.position_m[0]), y=float(loc.position_m[1]), z=float(loc.position_m[2]))
    cov = loc.covariance_m2
    message.position_covariance_m2 = [float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 1])]
    return message


def with_calling(message: TrackedChickArray, calling_ids: set[int]) -> TrackedChickArray:
    """The same tracks, `calling` set for those a call was attributed to in the call window."""
    out = TrackedChickArray(header=message.header, frame_number=message.frame_number)
    for chick in message.chicks:
        copy = TrackedChick(id=chick.id, status=chick.status, pose=chick.pose, velocity=chick.velocity,
                            age_s=chick.age_s, time_since_seen_s=chick.time_since_seen_s,
                            confidence=chick.confidence, u_px=chick.u_px, v_px=chick.v_px, area_m2=chick.area_m2,
                            calling=int(chick.id) in calling_ids)
        out.chicks.append(copy)
    return out


def scene_from_ground_truth(message) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """(chick positions (N, 2), sleeping (N,), robot positions (R, 2), robot calling (R,), robot names)."""
    chicks = [a for a in message.agents if a.kind == GroundTruthAgent.KIND_CHICK]
    robots = [a for a in message.agents if a.kind == GroundTruthAgent.KIND_ROBOT]
    return (np.array([[a.x_m, a.y_m] for a in chicks]).reshape(-1, 2),
            np.array([a.activity == "sleeping" for a in chicks], bool),
            np.array([[a.x_m, a.y_m] for a in robots]).reshape(-1, 2),
            np.array([a.calling for a in robots], bool), [a.name for a in robots])
