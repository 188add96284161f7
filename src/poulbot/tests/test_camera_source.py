"""Frame sources: spec strings, folder order, video timestamps (fps, sidecar, loops), rate control, and the
reconnecting wrapper (a folder or a video file that disappears and comes back resumes where it was)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from poulbot.vision.camera_source import (CaptureSource, Frame, ImageFolderSource, Pacer, ReconnectingSource,
                                          SourceError, VideoFileSource, source_from_spec)
from poulbot.vision.video_recorder import VideoRecorder


def pattern(index: int, shape=(48, 64)) -> np.ndarray:
    """A BGR image that tells its index: value ramps plus a bright block at a position given by the index."""
    height, width = shape
    image = np.zeros((height, width, 3), np.uint8)
    image[..., 0] = (np.arange(width) * 3 + index * 7) % 256
    image[..., 1] = (np.arange(height)[:, None] * 5 + index * 11) % 256
    image[..., 2] = index * 13 % 256
    image[(index * 4) % (height - 8):(index * 4) % (height - 8) + 8, 5:13] = 255
    return image


def write_folder(folder, count: int, stem="frame_", ext=".png"):
    folder.mkdir(parents=True, exist_ok=True)
    for index in range(count):
        assert cv2.imwrite(str(folder / f"{stem}{index}{ext}"), pattern(index))
    return folder


def write_video(path, count: int, fps=25.0, stamps=None):
    with VideoRecorder(path, "HFYU", fps) as recorder:
        for index in range(count):
            recorder.write(pattern(index), stamps[index] if stamps is not None else index)
    if stamps is None:  # a plain video: no sidecar
        recorder.sidecar.unlink()
    return path


def test_folder_is_read_in_natural_name_order_with_every_image_type(tmp_path):
    folder = write_folder(tmp_path / "frames", 12)  # frame_0 ... frame_11: frame_10 after frame_9
    (folder / "notes.txt").write_text("not an image")
    grey = cv2.cvtColor(pattern(12), cv2.COLOR_BGR2GRAY)
    assert cv2.imwrite(str(folder / "frame_12.pgm"), grey)
    assert cv2.imwrite(str(folder / "frame_13.bmp"), pattern(13))
    frames = list(ImageFolderSource(folder))
    assert [f.index for f in frames] == list(range(14))
    assert all(f.timestamp_ns is None for f in frames)
    for index in range(12):
        np.testing.assert_array_equal(frames[index].image, pattern(index))
    np.testing.assert_array_equal(frames[12].image, cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR))  # grey -> BGR
    np.testing.assert_array_equal(frames[13].image, pattern(13))
    assert all(f.image.dtype == np.uint8 and f.image.shape == (48, 64, 3) for f in frames)


def test_folder_loops_and_resumes_after_the_last_image_delivered(tmp_path):
    folder = write_folder(tmp_path / "frames", 3)
    source = ImageFolderSource(folder, loop=True)
    source.open()
    assert [source.read().index for _ in range(7)] == [0, 1, 2, 0, 1, 2, 0]
    assert source.passes == 2
    source.close()
    source.open()  # continues after frame_0, the last one delivered
    assert source.read().index == 1
    assert cv2.imwrite(str(folder / "frame_1b.png"), pattern(9))  # a new image sorted after frame_1
    source.close()
    source.open()
    np.testing.assert_array_equal(source.read().image, pattern(9))


def test_missing_or_empty_folder_is_a_source_error(tmp_path):
    with pytest.raises(SourceError, match="does not exist"):
        ImageFolderSource(tmp_path / "nowhere").open()
    (tmp_path / "empty").mkdir()
    with pytest.raises(SourceError, match="holds no images"):
        ImageFolderSource(tmp_path / "empty").open()
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "frame.png").write_bytes(b"not a png")
    source = ImageFolderSource(tmp_path / "bad")
    source.open()
    assert source.read() is None  # an image that does not decode is a bad frame: skipped and counted
    assert source.bad_frames == 1 and source.bad_frames_text() == "1 bad frame skipped (frames 0)"
    looping = ImageFolderSource(tmp_path / "bad", loop=True)  # nothing decodes: not a loop for ever
    looping.open()
    with pytest.raises(SourceError, match="none of its images decodes"):
        looping.read()


def test_video_timestamps_from_fps_and_from_the_sidecar_and_across_loops(tmp_path):
    plain = write_video(tmp_path / "plain.avi", 4, fps=25.0)
    source = VideoFileSource(plain, loop=True)
    source.open()
    frames = [source.read() for _ in range(6)]
    assert not source.has_recorded_stamps and source.nominal_rate_hz == pytest.approx(25.0)
    assert [f.index for f in frames] == [0, 1, 2, 3, 0, 1]
    assert [f.timestamp_ns for f in frames] == [0, 40_000_000, 80_000_000, 120_000_000, 160_000_000, 200_000_000]
    np.testing.assert_array_equal(frames[4].image, pattern(0))

    stamps = [5_000_000_000, 5_030_000_000, 5_100_000_000, 5_120_000_000]  # irregular, as recorded
    stamped = write_video(tmp_path / "stamped.avi", 4, stamps=stamps)
    source = VideoFileSource(stamped, loop=True)
    source.open()
    frames = [source.read() for _ in range(5)]
    assert source.has_recorded_stamps
    assert [f.timestamp_ns for f in frames[:4]] == stamps
    # The second pass is shifted by one pass length (span + median period), so stamps keep increasing.
    assert frames[4].timestamp_ns == stamps[0] + (stamps[-1] - stamps[0]) + 30_000_000
    assert frames[0].timestamp_s == pytest.approx(5.0)

    source = VideoFileSource(stamped)
    assert len(list(source)) == 4  # no loop: the end


def test_spec_strings_choose_the_source(tmp_path):
    folder = write_folder(tmp_path / "frames", 1)
    video = write_video(tmp_path / "clip.avi", 2)
    cases = {
        "0": (CaptureSource, 0), "2": (CaptureSource, 2), "/dev/video3": (CaptureSource, "/dev/video3"),
        "rtsp://10.0.0.2/stream": (CaptureSource, "rtsp://10.0.0.2/stream"),
        "videotestsrc ! videoconvert ! appsink": (CaptureSource, "videotestsrc ! videoconvert ! appsink"),
        str(folder): (ImageFolderSource, folder), str(video): (VideoFileSource, video),
        str(tmp_path / "later.mkv"): (VideoFileSource, tmp_path / "later.mkv"),  # missing, video extension
        str(tmp_path / "later"): (ImageFolderSource, tmp_path / "later"),  # missing, no extension
        f"folder:{tmp_path / 'odd.avi'}": (ImageFolderSource, tmp_path / "odd.avi"),  # the prefix decides
        f"device:{video}": (CaptureSource, str(video)),
    }
    for spec, (kind, target) in cases.items():
        source = source_from_spec(spec)
        assert type(source) is kind, spec
        assert (source.target if kind is CaptureSource else getattr(source, "folder", None) or source.path) == target
    assert source_from_spec("a ! appsink").api == cv2.CAP_GSTREAMER
    with pytest.raises(ValueError, match="empty source spec"):
        source_from_spec("  ")


def test_a_live_capture_that_stops_delivering_is_lost_not_ended(tmp_path):
    video = write_video(tmp_path / "clip.avi", 3)
    source = CaptureSource(str(video))  # OpenCV opens a file like a stream
    source.open()
    frames = [source.read() for _ in range(3)]
    assert [f.timestamp_ns for f in frames] == [None] * 3
    np.testing.assert_array_equal(frames[2].image, pattern(2))
    with pytest.raises(SourceError, match="delivered no frame"):
        source.read()
    with pytest.raises(SourceError, match="cannot open"):
        CaptureSource(str(tmp_path / "no_such_camera.avi")).open()
    if not cv2.videoio_registry.hasBackend(cv2.CAP_GSTREAMER):
        with pytest.raises(SourceError, match="no GStreamer backend"):
            source_from_spec("videotestsrc ! appsink").open()


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def frame(stamp_ns=None):
    return Frame(np.zeros((1, 1, 3), np.uint8), 0, stamp_ns)


def test_pacer_fixed_rate_without_drift_and_without_catch_up_bursts():
    clock = FakeClock()
    pacer = Pacer("fixed", rate_hz=20.0, clock=clock)
    dues = []
    for _ in range(4):
        dues.append(pacer.due(frame()))
        clock.now = dues[-1] + 0.003  # the consumer is a little late each time: no drift
    np.testing.assert_allclose(np.diff(dues), 0.05)
    clock.now += 0.5  # far behind: restart from now
    assert pacer.due(frame()) == clock.now
    assert pacer.due(frame()) == pytest.approx(clock.now + 0.05)
    assert Pacer("fast", clock=clock).due(frame(123)) == clock.now


def test_pacer_recorded_follows_the_timestamps():
    clock = FakeClock()
    pacer = Pacer("recorded", clock=clock)
    stamps = np.array([7_000_000_000, 7_030_000_000, 7_100_000_000, 7_101_000_000, 7_300_000_000])
    dues = []
    for stamp in stamps:
        dues.append(pacer.due(frame(int(stamp))))
        clock.now = max(clock.now, dues[-1])
    np.testing.assert_allclose(np.diff(dues), np.diff(stamps) * 1e-9, atol=1e-9)
    assert pacer.due(frame(1_000)) == clock.now  # backwards (a loop): re-anchored, at once
    clock.now += 1.0
    assert pacer.due(frame(1_000 + 50_000_000)) == clock.now  # more than max_lag_s late: re-anchored
    # No timestamps: a folder falls back to a fixed rate, a live camera goes at once.
    folder = Pacer("recorded", fallback_rate_hz=10.0, clock=clock)
    assert folder.due(frame()) == clock.now and folder.due(frame()) == pytest.approx(clock.now + 0.1)
    assert Pacer("recorded", clock=clock).due(frame()) == clock.now
    with pytest.raises(ValueError, match="not one of"):
        Pacer("slow")


def test_pacer_thins_a_live_camera_to_the_fixed_rate_without_queueing():
    clock = FakeClock()
    pacer = Pacer("fixed", rate_hz=10.0, clock=clock)
    taken = []
    for index in range(31):  # a 30 Hz camera for one second
        clock.now = 100.0 + index / 30.0
        if pacer.take(frame(), source_period_s=1 / 30.0):
            taken.append(index)
    assert taken == list(range(0, 31, 3))
    slow = Pacer("fixed", rate_hz=10.0, clock=clock)  # a camera slower than the rate: every frame
    assert all(slow.take(frame(), 0.25) for clock.now in np.arange(200.0, 202.0, 0.25))
    assert Pacer("recorded", clock=clock).take(frame())


def test_pacer_wait_really_waits_and_stops_early():
    import threading
    import time

    pacer = Pacer("fixed", rate_hz=50.0)
    start = time.monotonic()
    for _ in range(6):
        assert pacer.wait(frame())
    assert 0.09 <= time.monotonic() - start < 0.5  # five periods of 20 ms
    stop = threading.Event()
    stop.set()
    slow = Pacer("fixed", rate_hz=0.5)
    assert slow.wait(frame(), stop) is False  # due at once, but stopped
    start = time.monotonic()
    assert slow.wait(frame(), stop) is False and time.monotonic() - start < 0.5


def test_reconnecting_folder_source_reports_loss_and_recovery_and_resumes(tmp_path):
    folder = write_folder(tmp_path / "frames", 6)
    away = tmp_path / "frames_away"
    events, waits = [], []

    def sleep(seconds):
        waits.append(seconds)
        if len(waits) == 4:  # the folder comes back after the third retry's wait
            away.rename(folder)

    source = ReconnectingSource(ImageFolderSource(folder), initial_backoff_s=0.1, max_backoff_s=0.3,
                                on_lost=lambda o: events.append(("lost", str(o.error))),
                                on_retry=lambda o, e, d: events.append(("retry", o.attempts, d)),
                                on_restored=lambda o: events.append(("restored", o.attempts)), sleep=sleep)
    assert [source.read().index for _ in range(3)] == [0, 1, 2]
    folder.rename(away)
    frame = source.read()  # blocks through the outage (the fake sleep brings the folder back)
    assert frame.index == 3  # resumed after the last image delivered: nothing repeated, nothing skipped
    np.testing.assert_array_equal(frame.image, pattern(3))
    assert waits == [0.1, 0.2, 0.3, 0.3]  # doubling, capped at max_backoff_s
    assert events[0][0] == "lost" and "gone" in events[0][1]
    assert [e[0] for e in events] == ["lost", "retry", "retry", "retry", "restored"]
    assert events[-1] == ("restored", 4)
    assert not source.lost and len(source.outages) == 1 and source.outages[0].downtime_s >= 0
    assert [source.read().index for _ in range(2)] == [4, 5]
    assert source.read() is None  # the end of the folder


def test_reconnecting_video_source_resumes_at_the_next_frame_after_the_file_comes_back(tmp_path):
    stamps = [1_000_000_000 + 40_000_000 * i for i in range(8)]
    video = write_video(tmp_path / "clip.avi", 8, stamps=stamps)
    hidden = tmp_path / "hidden.avi"
    lost, restored = [], []

    def sleep(_seconds):
        if hidden.exists():
            hidden.rename(video)

    source = ReconnectingSource(VideoFileSource(video), 0.05, 0.1, on_lost=lost.append,
                                on_restored=restored.append, sleep=sleep)
    first = [source.read() for _ in range(3)]
    video.rename(hidden)  # the open file is still readable by the descriptor: the source must notice
    rest = [source.read() for _ in range(5)]
    assert [f.index for f in first + rest] == list(range(8))
    assert [f.timestamp_ns for f in first + rest] == stamps
    np.testing.assert_array_equal(rest[0].image, pattern(3))
    assert len(lost) == 1 and "removed" in str(lost[0].error) and len(restored) == 1


def test_reconnecting_source_stops_when_asked_and_reports_a_source_missing_at_start(tmp_path):
    import threading

    stop = threading.Event()
    lost = []

    def sleep(_seconds):
        stop.set()

    source = ReconnectingSource(ImageFolderSource(tmp_path / "not_yet"), 0.1, 1.0, on_lost=lost.append,
                                stop=stop, sleep=sleep)
    assert source.read() is None and source.lost and "does not exist" in str(lost[0].error)
    with pytest.raises(ValueError, match="back-off"):
        ReconnectingSource(ImageFolderSource(tmp_path), 2.0, 1.0)


def _corrupt_middle(path, fraction=0.05, seed=3):
    """Overwrite `fraction` of the file's bytes, in its middle, with random bytes (a damaged disk or copy)."""
    data = bytearray(path.read_bytes())
    half = int(len(data) * fraction / 2)
    middle = len(data) // 2
    data[middle - half:middle + half] = np.random.default_rng(seed).integers(0, 256, 2 * half, np.uint8).tobytes()
    path.write_bytes(bytes(data))


def _plain_decode_count(path) -> int:
    capture = cv2.VideoCapture(str(path))
    count = 0
    while capture.read()[0]:
        count += 1
    capture.release()
    return count


@pytest.mark.parametrize("sidecar", [False, True])
def test_a_video_with_a_corrupt_middle_skips_and_counts_its_bad_frames_and_plays_the_rest(tmp_path, sidecar):
    stamps = [1_000_000_000 + 40_000_000 * i for i in range(100)] if sidecar else None
    path = tmp_path / "run.avi"
    with VideoRecorder(path, "MJPG", 25.0) as recorder:
        for index in range(100):
            recorder.write(pattern(index), stamps[index] if stamps else index)
    if not sidecar:
        recorder.sidecar.unlink()
    _corrupt_middle(path)
    assert _plain_decode_count(path) < 60  # OpenCV alone stops at the damage (41 of 100 here)
    source = VideoFileSource(path)
    frames = list(source)
    indices = [f.index for f in frames]
    assert len(frames) >= 90 and indices[-1] == 99  # the frames after the damage are played (94 here)
    assert indices == sorted(set(indices))
    assert source.bad_frames == 100 - len(frames) > 0
    assert source.bad_frames_text().startswith(f"{source.bad_frames} bad frame")
    for frame in frames[-5:]:  # each frame is the one its index says (MJPG: lossy, so near)
        assert np.abs(frame.image.astype(int) - pattern(frame.index)).mean() < 12
        if sidecar:
            assert frame.timestamp_ns == stamps[frame.index]
    assert source.truncated_at is None


def test_a_folder_skips_and_counts_an_image_that_does_not_decode(tmp_path):
    folder = write_folder(tmp_path / "frames", 6)
    (folder / "frame_2.png").write_bytes(b"\x89PNG damaged")
    source = ImageFolderSource(folder)
    assert [f.index for f in source] == [0, 1, 3, 4, 5]
    assert source.bad_frames_text() == "1 bad frame skipped (frames 2)"


def test_without_retry_an_unreadable_file_is_reported_once_and_final(tmp_path):
    path = tmp_path / "broken.avi"
    path.write_bytes(b"not a video at all" * 100)
    lost = []
    reconnecting = ReconnectingSource(VideoFileSource(path), 0.01, 0.02, on_lost=lost.append, retry=False)
    with pytest.raises(SourceError, match="cannot open video file"):
        reconnecting.read()
    assert len(lost) == 1 and reconnecting.lost
