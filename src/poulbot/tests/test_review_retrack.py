"""Re-tracking from a bag's review: the live tracks (ids 7 and 3, not the re-tracker's own 0 and 1) shown over
the camera's video, a swap made on the page, and `retrack` (POST /api/retrack) re-tracks the bag's foreground
with it: the table written carries the live ids and exchanges the two chicks from the swap's time on. A footage
run's review has no bag to re-track: refused, saying what to do instead."""
import csv

import cv2
import numpy as np
import pytest

from poulbot.review.bag_source import open_bag_recording
from poulbot.review.corrections import CorrectionError
from poulbot.review.session import ReviewSession
from poulbot.vision.video_recorder import VideoRecorder
from test_retrack import FRAMES, START_S, chick_a, chick_b, write_bag

pytest.importorskip("rosbags")
PX_PER_M = 100.0


def write_video(path):
    with VideoRecorder(path, codec="MJPG", fps=10.0) as recorder:
        for frame in range(FRAMES):
            image = np.full((250, 300, 3), 60, np.uint8)
            for xy in (chick_a(0.1 * frame), chick_b(0.1 * frame)):
                cv2.circle(image, (int(xy[0] * PX_PER_M), int(xy[1] * PX_PER_M)), 5, (220, 220, 220), -1)
            recorder.write(image, (START_S * 10 + frame) * 100_000_000)
    return path


def test_a_swap_made_on_a_bags_review_is_re_tracked_on_the_live_ids(tmp_path):
    bag = tmp_path / "trial"
    write_bag(bag, live_ids={"a": 7, "b": 3})
    video = write_video(tmp_path / "trial.avi")
    session = ReviewSession(open_bag_recording(bag, video, tmp_path / "review", body_length=0.05))
    assert session.info()["bag"] == str(bag)
    session.add({"action": "swap", "from_s": START_S + 1.5, "track_id": 7, "other_track_id": 3, "why": "test"})
    done = session.retrack()
    assert done["refused"] == [] and done["frames"] == FRAMES and done["live_id_agreement"] > 0.99
    with open(done["tracks_csv"]) as handle:
        rows = list(csv.DictReader(handle))
    on = {}
    for r in rows:
        t = float(r["time_s"]) - START_S
        xy = np.array([float(r["x_m"]), float(r["y_m"])])
        chick = "a" if np.linalg.norm(xy - chick_a(t)) < np.linalg.norm(xy - chick_b(t)) else "b"
        on.setdefault("after" if t >= 1.5 else "before", set()).add((r["track_id"], chick))
    early = {(i, c) for i, c in on["before"]}
    assert {("7", "a"), ("3", "b")} <= early and ("7", "b") not in early
    assert on["after"] == {("7", "b"), ("3", "a")}


def test_a_footage_review_has_no_bag_to_re_track():
    from types import SimpleNamespace

    session = ReviewSession.__new__(ReviewSession)
    session.source = SimpleNamespace(bag=None)
    with pytest.raises(CorrectionError, match="re-tracking needs a bag"):
        session.retrack()


def test_review_opens_a_demo_run_folder_with_its_bag_and_camera_video(tmp_path, capsys):
    """RUN/bag and RUN/camera.avi (`make demo` with POULBOT_DEMO_VIDEO=1): `poulbot review RUN` takes both;
    without the video it says how to get one (exit code 2)."""
    from poulbot.tooling.cli import main

    run = tmp_path / "2026-12-21T10-00-00_demo"
    run.mkdir()
    write_bag(run / "bag", live_ids={"a": 7, "b": 3})

    def review() -> int:
        with pytest.raises(SystemExit) as exit_:
            main(["review", str(run), "--body-length", "0.05", "--apply"])
        return exit_.value.code

    assert review() == 2
    err = capsys.readouterr().err
    assert "holds a bag" in err and "no camera video" in err and "POULBOT_DEMO_VIDEO=1" in err
    write_video(run / "camera.avi")
    assert review() == 0
    assert (run / "review" / "tracks_corrected.csv").is_file()
    with open(run / "review" / "tracks_corrected.csv") as handle:
        assert {r["id"] for r in csv.DictReader(handle)} == {"7", "3"}
