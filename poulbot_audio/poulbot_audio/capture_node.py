"""audio_capture: the microphone array's input, from a PortAudio device (sounddevice) or a WAV/FLAC file,
published as fixed-size multichannel frames on `audio/frames` and recorded to FLAC (poulbot.audio.recording).

A device that is absent at start, or disappears while running, is reported (with the inputs PortAudio sees)
and tried again every `device_retry_s`; the samples lost meanwhile appear as a gap in `first_sample_index`.
A file replays at `playback_rate`; a recording made by this node (its .blocks.csv beside it) replays with its
recorded stamps, so that replayed call events carry the times of the live ones."""
from __future__ import annotations

import os
import queue
from pathlib import Path

import numpy as np
from poulbot_msgs.msg import AudioFrame
from rclpy.node import Node

from poulbot.audio.frames import AudioBlock, Framer
from poulbot.audio.recording import AudioRecorder, read_recording
from poulbot.audio.calls import microphone_ring
from poulbot.tooling.node_runner import main_for
from poulbot.tooling.qos import sensor_qos, state_qos
from poulbot.tooling.ros_params import ParameterError, ParamSpec, ParameterNode
from poulbot_audio.conversions import audio_frame_message

PARAMETERS = [
    ParamSpec("input_file", "", "WAV or FLAC file to play as the array's input; empty = the audio device",
              read_only=True),
    ParamSpec("device", "", "PortAudio input device, a name (or part of one) or an index; empty = the default "
              "input", read_only=True),
    ParamSpec("sample_rate_hz", 48000, "sampling rate", range=(8000, 192000), read_only=True),
    ParamSpec("channel_count", 8, "microphones in the array", range=(1, 64), read_only=True),
    ParamSpec("block_size", 2400, "samples per channel in one audio/frames message", range=(64, 96000),
              read_only=True),
    ParamSpec("microphone_positions", [float(v) for v in microphone_ring(8).ravel()],
              "x y z of every microphone in channel order, arena frame, metres (3 x channel_count values)",
              read_only=True),
    ParamSpec("record_path", "", "FLAC file the raw input is recorded to (empty = none); a relative path is in "
              "the run folder ($POULBOT_RUN_DIR) or the current directory", read_only=True),
    ParamSpec("playback_rate", 1.0, "file input: seconds of audio per wall second; 0 = as fast as possible",
              range=(0.0, 100.0)),
    ParamSpec("wait_for_subscribers", 0, "file input: start playing once audio/frames has this many subscribers "
              "(so that a replay loses nothing to discovery)", range=(0, 100), read_only=True),
    ParamSpec("use_recorded_stamps", True, "file input recorded by this node: frames keep their recorded stamps",
              read_only=True),
    ParamSpec("reliable", False, "publish frames reliably (for replays where no block may be lost); default "
              "sensor data, best effort", read_only=True),
    ParamSpec("device_retry_s", 2.0, "an absent or lost device is tried again this often", range=(0.1, 600.0)),
]


def _validate(values) -> str | None:
    if len(values["microphone_positions"]) != 3 * values["channel_count"]:
        return (f"microphone_positions has {len(values['microphone_positions'])} values; channel_count "
                f"{values['channel_count']} needs {3 * values['channel_count']} (x y z per microphone)")
    return None


class AudioCaptureNode(ParameterNode, Node):
    def __init__(self, **node_kwargs):
        super().__init__("audio_capture", PARAMETERS, validate=_validate, **node_kwargs)
        p = self.params.values
        self.fs, self.channels, self.block_size = p["sample_rate_hz"], p["channel_count"], p["block_size"]
        self.mics = np.asarray(p["microphone_positions"], float).reshape(-1, 3)
        qos = state_qos(depth=50) if p["reliable"] else sensor_qos(depth=20)
        self.frames_pub = self.create_publisher(AudioFrame, "audio/frames", qos)
        self.recorder = None
        if p["record_path"]:
            path = Path(p["record_path"])
            if not path.is_absolute():
                path = Path(os.environ.get("POULBOT_RUN_DIR", ".")) / path
            self.recorder = AudioRecorder(path, self.fs, self.channels, self.mics)
            self.get_logger().info(f"recording the raw input to {path}")
        self.published = 0
        self.overflows = 0
        if p["input_file"]:
            self._open_file(Path(p["input_file"]))
        else:
            self._start_device()

    # -- file input
    def _open_file(self, path: Path) -> None:
        if not path.exists():
            raise ParameterError(f"input_file {path} does not exist")
        try:
            recording = read_recording(path)
        except RuntimeError as error:     # soundfile: not a sound file, or corrupt
            raise ParameterError(f"input_file {path} cannot be read as audio: {error}") from None
        if recording.samples.shape[1] != self.channels:
            raise ParameterError(f"input_file {path} has {recording.samples.shape[1]} channels where the array "
                                 f"has {self.channels} (channel_count, microphone_positions)")
        if recording.sample_rate_hz != self.fs:
            raise ParameterError(f"input_file {path} is sampled at {recording.sample_rate_hz} Hz, the node at "
                                 f"{self.fs} Hz (sample_rate_hz)")
        self.recording = recording
        self.recorded_stamps = self.params.values["use_recorded_stamps"] and len(recording.block_indices) > 0
        self.file_offset = 0
        self.file_start_ns = None
        rate = self.params.values["playback_rate"]
        period = self.block_size / self.fs / rate if rate > 0 else 0.001
        self.timer = self.create_timer(period, self._file_tick)
        self.get_logger().info(f"playing {path}: {len(recording.samples) / self.fs:.1f} s, {self.channels} "
                               f"channels at {self.fs} Hz, {'recorded' if self.recorded_stamps else 'fresh'} stamps")

    def _file_tick(self) -> None:
        if self.file_offset == 0 and (self.frames_pub.get_subscription_count()
                                      < self.params.values["wait_for_subscribers"]):
            return
        if self.file_offset >= len(self.recording.samples):
            self.timer.cancel()
            self.get_logger().info(f"end of input file: {self.published} frames published")
            return
        rec = self.recording
        index = rec.first_sample_index + self.file_offset
        samples = rec.samples[self.file_offset:self.file_offset + self.block_size]
        if len(samples) < self.block_size:   # fixed-size frames: the tail is padded with silence
            samples = np.vstack([samples, np.zeros((self.block_size - len(samples), self.channels), np.float32)])
        self.file_offset += self.block_size
        if self.recorded_stamps:
            stamp = rec.stamp_ns(index)
        else:
            if self.file_start_ns is None:
                self.file_start_ns = self.get_clock().now().nanoseconds
            stamp = self.file_start_ns + round((index - rec.first_sample_index) * 1e9 / self.fs)
        self._publish(AudioBlock(samples, self.fs, index, stamp, self.mics))

    # -- device input
    def _start_device(self) -> None:
        self.chunks: queue.Queue = queue.Queue()
        self.framer = Framer(self.block_size, self.channels)
        self.stream = None
        self.stream_lost = False
        self.device_start_ns = None
        self.lost_at_ns = None
        self.device_reported = False
        self._open_device()
        self.timer = self.create_timer(0.01, self._device_tick)
        self.retry_timer = self.create_timer(self.params.values["device_retry_s"], self._retry_device)

    def _device_name(self):
        device = self.params.values["device"]
        return int(device) if device.isdigit() else (device or None)

    def _open_device(self) -> None:
        try:
            import sounddevice
        except OSError as error:   # the PortAudio library itself is missing
            self._report_device(f"PortAudio is not available ({error}); install libportaudio2")
            return
        try:
            stream = sounddevice.InputStream(device=self._device_name(), channels=self.channels,
                                             samplerate=self.fs, blocksize=self.block_size, dtype="float32",
                                             callback=self._on_audio, finished_callback=self._on_finished)
            stream.start()
        except (sounddevice.PortAudioError, ValueError) as error:
            try:
                inputs = [d["name"] for d in sounddevice.query_devices() if d["max_input_channels"] > 0]
            except sounddevice.PortAudioError:
                inputs = []
            self._report_device(f"audio input device {self.params.values['device'] or '(default)'} is not "
                                f"available: {error}; inputs PortAudio sees: {', '.join(inputs) or 'none'}")
            return
        self.stream, self.stream_lost, self.device_reported = stream, False, False
        if self.lost_at_ns is not None and self.device_start_ns is not None:   # the gap while it was away
            self.framer.skip(int((self.get_clock().now().nanoseconds - self.lost_at_ns) * 1e-9 * self.fs))
        self.get_logger().info(f"capturing {self.channels} channels at {self.fs} Hz from "
                               f"{self.params.values['device'] or 'the default input'}")

    def _report_device(self, message: str) -> None:
        if not self.device_reported:
            self.get_logger().error(f"{message}; retrying every {self.params.values['device_retry_s']:g} s")
            self.device_reported = True

    def _on_audio(self, indata, frames, time_info, status) -> None:   # PortAudio's thread
        self.chunks.put((indata.copy(), bool(status.input_overflow)))

    def _on_finished(self) -> None:   # PortAudio's thread: the stream ended (device unplugged, error)
        self.stream_lost = True

    def _retry_device(self) -> None:
        if self.stream is None:
            self._open_device()

    def _device_tick(self) -> None:
        while True:
            try:
                chunk, overflow = self.chunks.get_nowait()
            except queue.Empty:
                break
            if overflow:
                self.overflows += 1
                self.get_logger().warning(f"input overflow ({self.overflows} so far): samples lost",
                                          throttle_duration_sec=5.0)
            if self.device_start_ns is None:
                self.device_start_ns = self.get_clock().now().nanoseconds - round(len(chunk) * 1e9 / self.fs)
            for index, samples in self.framer.push(chunk):
                stamp = self.device_start_ns + round(index * 1e9 / self.fs)
                self._publish(AudioBlock(samples, self.fs, index, stamp, self.mics))
        if self.stream is not None and self.stream_lost:
            self.get_logger().error("the audio input device stopped (unplugged?); samples are lost until it "
                                    "is back")
            try:
                self.stream.close()
            except Exception:  # noqa: BLE001 - the device is gone anyway
                pass
            self.stream, self.lost_at_ns = None, self.get_clock().now().nanoseconds

    # -- output
    def _publish(self, block: AudioBlock) -> None:
        if self.recorder is not None:
            self.recorder.write(block)
        self.frames_pub.publish(audio_frame_message(block))
        self.published += 1

    def close(self) -> None:
        stream = getattr(self, "stream", None)
        if stream is not None:
            stream.close()
        if self.recorder is not None:
            self.recorder.close()
            self.get_logger().info(f"recording closed: {self.recorder.samples_written} samples")


main = main_for(AudioCaptureNode)
