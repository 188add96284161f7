"""Video recordings: lossless round trip (HFYU, FFV1: frames bit for bit), MJPG within a small error, stamps
exact; the sidecar of a killed recording stays readable and pairs with the frames that reached the file."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from poulbot.vision.camera_source import VideoFileSource
from poulbot.vision.video_recorder import (RecorderError, SidecarError, VideoRecorder, free_path, read_recording,
                                           read_sidecar, sidecar_path)


def frames(count: int, shape=(60, 80), seed=0) -> list[np.ndarray]:
    """Noisy frames: the worst case for a lossless codec, and every grey level."""
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (*shape, 3), dtype=np.uint8) for _ in range(count)]


STAMPS = [1_734_090_002_100_000_123 + i * 33_333_333 + (i % 3) * 1_000_007 for i in range(6)]


@pytest.mark.parametrize("codec,container", [("HFYU", ".avi"), ("FFV1", ".mkv"), ("HFYU", ".mkv")])
def test_lossless_round_trip_frames_and_stamps_exact(tmp_path, codec, container):
    path = tmp_path / f"run{container}"
    written = frames(6)
    with VideoRecorder(path, codec, fps=30.0) as recorder:
        for image, stamp in zip(written, STAMPS):
            recorder.write(image, stamp)
    assert recorder.lossless and recorder.frame_count == 6
    replay = list(read_recording(path))
    assert [stamp for _, stamp in replay] == STAMPS
    for (image, _), original in zip(replay, written):
        np.testing.assert_array_equal(image, original)
    sidecar = read_sidecar(sidecar_path(path))
    assert sidecar.frame.tolist() == list(range(6)) and sidecar.stamp_ns.tolist() == STAMPS
    assert np.all(np.diff(sidecar.wall_ns) >= 0)


def test_mjpg_is_close_on_a_smooth_image(tmp_path):
    y, x = np.mgrid[0:120, 0:160]
    smooth = np.stack([x * 1.5, y * 2.0, (x + y) * 0.9], axis=-1).astype(np.uint8)
    with VideoRecorder(tmp_path / "run.avi", "MJPG", fps=10.0) as recorder:
        recorder.write(smooth, 1)
        recorder.write(smooth[::-1].copy(), 2)
    assert not recorder.lossless
    (first, s1), (second, s2) = read_recording(tmp_path / "run.avi")
    assert (s1, s2) == (1, 2)
    error = np.abs(first.astype(int) - smooth.astype(int))
    assert error.mean() < 2.0 and error.max() <= 16


def test_recorder_refuses_what_it_cannot_do(tmp_path):
    with pytest.raises(RecorderError, match="codec"):
        VideoRecorder(tmp_path / "a.avi", "XYZ1")
    with pytest.raises(RecorderError, match="container"):
        VideoRecorder(tmp_path / "a.mp4")
    recorder = VideoRecorder(tmp_path / "a.avi")
    recorder.write(frames(1)[0], 0)
    with pytest.raises(RecorderError, match="differs"):
        recorder.write(frames(1, shape=(30, 40))[0], 1)
    with pytest.raises(RecorderError, match="BGR uint8"):
        recorder.write(np.zeros((60, 80), np.uint8), 1)
    recorder.close()
    with pytest.raises(RecorderError, match="not overwriting"):
        VideoRecorder(tmp_path / "a.avi").write(frames(1)[0], 0)
    assert free_path(tmp_path / "a.avi") == tmp_path / "a_1.avi"
    assert free_path(tmp_path / "b.avi") == tmp_path / "b.avi"


KILLED_WRITER = """
import os, signal, sys
import numpy as np
from poulbot.vision.video_recorder import VideoRecorder
recorder = VideoRecorder(sys.argv[1], "HFYU", 10.0)
rng = np.random.default_rng(0)
for index in range(40):
    recorder.write(rng.integers(0, 256, (120, 160, 3), dtype=np.uint8), 1_000_000_000 + index * 100_000_000)
os.kill(os.getpid(), signal.SIGKILL)  # no close(): the process dies as under `kill -9`
"""


def test_a_killed_recording_keeps_its_sidecar_and_pairs_with_the_frames_that_reached_the_file(tmp_path):
    path = tmp_path / "killed.avi"
    result = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(path)], capture_output=True, timeout=60)
    assert result.returncode == -9, result.stderr.decode()
    sidecar = read_sidecar(sidecar_path(path))
    assert len(sidecar) == 40  # every row was flushed as it was written
    assert sidecar.stamp_ns.tolist() == [1_000_000_000 + i * 100_000_000 for i in range(40)]
    replay = list(read_recording(path))
    expected = frames(40, shape=(120, 160))
    assert 20 <= len(replay) < 40  # FFmpeg's write buffer is lost with the process, and the torn last frame
    for index, (image, stamp) in enumerate(replay):
        assert stamp == sidecar.stamp_ns[index]
        np.testing.assert_array_equal(image, expected[index])
    # A row torn by the kill (no newline, cut mid-number) is dropped; a bad row elsewhere is an error.
    torn = tmp_path / "torn.timestamps.csv"
    torn.write_text(sidecar_path(path).read_text() + "40,10000")
    assert len(read_sidecar(torn)) == 40
    torn.write_text("frame,stamp_ns,wall_ns\n0,1,2\nx,y\n2,3,4\n")
    with pytest.raises(SidecarError, match=":3:"):
        read_sidecar(torn)


def test_a_recording_replays_through_the_video_source_with_recorded_stamps(tmp_path):
    path = tmp_path / "run.avi"
    with VideoRecorder(path) as recorder:
        for image, stamp in zip(frames(3), STAMPS):
            recorder.write(image, stamp)
    source = VideoFileSource(path)
    assert source.has_recorded_stamps
    assert [f.timestamp_ns for f in source] == STAMPS[:3]


def _poulbot_imports(module: str) -> set[str]:
    """Every poulbot module that `module`'s source imports, at the top or inside a function."""
    import ast
    import importlib.util

    tree = ast.parse(open(importlib.util.find_spec(module).origin).read())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("poulbot"):
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names if alias.name.startswith("poulbot"))
    return names


def test_the_recorder_the_video_source_and_their_sidecar_import_one_way():
    """The sidecar is what both need; the video source no longer imports the recorder (issue 25's circle)."""
    recorder, source, sidecar = (f"poulbot.vision.{name}" for name in ("video_recorder", "camera_source", "sidecar"))
    assert recorder not in _poulbot_imports(source)
    assert {recorder, source} & _poulbot_imports(sidecar) == set()
    assert sidecar in _poulbot_imports(source) and sidecar in _poulbot_imports(recorder)
