"""Bad audio input is reported and survived (wrong channel count, lost blocks, clipping, out-of-order blocks);
fixed-size framing; FLAC recordings read back sample-exact with their stamps, and closed cleanly by Ctrl-C."""
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from poulbot.audio.detection import CallDetector
from poulbot.audio.frames import AudioBlock, AudioHistory, AudioInputError, BlockChecker, Framer
from poulbot.audio.recording import AudioRecorder, read_recording
from poulbot.audio.calls import DISTRESS, microphone_ring
from poulbot.audio.simulation import ArrayRenderer, synthesise_call

FS = 48000


def _block(index, samples):
    return AudioBlock(np.asarray(samples, np.float32), FS, index, stamp_ns=index * 10**9 // FS)


def test_checker_reports_and_survives_bad_blocks():
    checker = BlockChecker(channel_count=8, sample_rate_hz=FS)
    assert checker.check(_block(0, np.zeros((480, 8)))).ok
    wrong = checker.check(_block(480, np.zeros((480, 6))))
    assert not wrong.ok and "6 channels where the array has 8" in wrong.problem
    lost = checker.check(_block(1440, np.zeros((480, 8))))          # 480..1440 never came
    assert lost.ok and lost.dropped_samples == 960 and "960 samples (20.0 ms) lost" in lost.problem
    loud = np.zeros((480, 8))
    loud[10, 3] = 1.0
    clipped = checker.check(_block(1920, loud))
    assert clipped.ok and clipped.clipped_channels == (3,) and "lower the input gain" in clipped.problem
    replayed = checker.check(_block(1000, np.zeros((480, 8))))
    assert not replayed.ok and "out of order" in replayed.problem
    nan = np.zeros((480, 8))
    nan[0, 0] = np.nan
    assert not checker.check(_block(2400, nan)).ok
    assert checker.check(_block(2400, np.zeros((480, 8)))).ok        # and the stream goes on
    h = checker.health
    assert (h.blocks, h.refused_blocks, h.gaps, h.dropped_samples, h.clipped_blocks) == (7, 3, 1, 960, 1)


def test_framer_cuts_any_chunks_into_fixed_blocks_and_carries_gaps():
    framer = Framer(block_size=100, channel_count=2)
    data = np.arange(1000, dtype=np.float32).reshape(500, 2)
    blocks = framer.push(data[:37]) + framer.push(data[37:260]) + framer.push(data[260:])
    assert [b[0] for b in blocks] == [0, 100, 200, 300, 400]
    assert np.array_equal(np.concatenate([b[1] for b in blocks]), data)
    framer.skip(250)
    assert framer.push(np.zeros((100, 2)))[0][0] == 750
    with pytest.raises(AudioInputError, match="expected"):
        framer.push(np.zeros((10, 3)))


def test_history_reads_lost_samples_as_silence():
    history = AudioHistory(1000, 1)
    history.write(0, np.ones((300, 1)))
    history.write(500, 2 * np.ones((300, 1)))
    out = history.read(200, 700)[:, 0]
    assert np.all(out[:100] == 1) and np.all(out[100:300] == 0) and np.all(out[300:] == 2)
    assert np.all(history.read(-100, 0) == 0)


def test_detector_survives_lost_blocks_and_clipping():
    rng = np.random.default_rng(0)
    mics = microphone_ring(8)
    renderer = ArrayRenderer(mics, FS, noise_rms=0.003, seed=1)
    for k in range(4):
        renderer.add(synthesise_call(DISTRESS, FS, rng) * 20.0, (1.0 + 0.3 * k, 1.5, 0.05), 0.3 + 0.6 * k)
    samples = np.clip(renderer.render(0, 3 * FS), -1, 1)        # loud enough to clip
    detector = CallDetector(FS, 8)
    events = []
    for start in range(0, len(samples), 4800):
        if 1.2 * FS <= start < 1.5 * FS:                       # 300 ms lost between two calls
            continue
        events += detector.push(start, samples[start:start + 4800])
    events += detector.flush()
    starts = sorted(round(e.start_index / FS, 1) for e in events)
    assert starts == [0.3, 0.9, 1.5, 2.1]
    assert all(e.duration_s(FS) < 0.3 for e in events)         # none runs on across the gap
    assert detector.gaps == 1


def test_recording_reads_back_sample_exact_with_gaps_and_stamps(tmp_path):
    rng = np.random.default_rng(1)
    mics = microphone_ring(8)
    path = tmp_path / "rec" / "audio.flac"
    recorder = AudioRecorder(path, FS, 8, mics)
    written = []
    for k, index in enumerate([1000, 1480, 2920, 3400]):           # 1960..2920 lost
        samples = (rng.uniform(-0.9, 0.9, (480, 8))).astype(np.float32)
        recorder.write(AudioBlock(samples, FS, index, stamp_ns=5_000_000_000 + k * 10_000_000))
        written.append((index, samples))
    recorder.close()
    rec = read_recording(path)
    assert rec.first_sample_index == 1000 and rec.samples.shape == (2880, 8)
    for index, samples in written:
        got = rec.samples[index - 1000:index - 1000 + 480]
        assert np.max(np.abs(got - samples)) < 2 ** -22          # 24-bit
    assert np.all(rec.samples[1960 - 1000:2920 - 1000] == 0)
    assert rec.stamp_ns(2920) == 5_020_000_000 and rec.stamp_ns(3000) == 5_020_000_000 + round(80e9 / FS)
    assert np.allclose(rec.microphone_positions_m, mics)


WRITER = """
import sys, time, numpy as np
from poulbot.audio.frames import AudioBlock
from poulbot.audio.recording import AudioRecorder, close_on_signals
recorder = AudioRecorder(sys.argv[1], 48000, 4)
close_on_signals(recorder)
k = 0
while True:
    recorder.write(AudioBlock(np.full((480, 4), 0.25, np.float32), 48000, 480 * k, stamp_ns=k * 10**7))
    k += 1
    if k == 20:
        print("writing", flush=True)
    time.sleep(0.001)
"""


def test_ctrl_c_leaves_a_complete_flac(tmp_path):
    path = tmp_path / "interrupted.flac"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE,
                            start_new_session=True)
    try:
        assert proc.stdout.readline().strip() == b"writing"
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode != 0                                    # it stopped as Ctrl-C stops
    rec = read_recording(path)
    assert len(rec.samples) >= 20 * 480 and np.allclose(rec.samples, 0.25, atol=1e-6)
    assert len(rec.block_indices) * 480 == len(rec.samples)        # every block's stamp is there too
