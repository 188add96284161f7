"""`poulbot track VIDEO|FOLDER`: a short synthetic video of moving dots tracked end to end (the CSV's columns and
positions, the contact sheet, the progress line), reproduced exactly from the settings it wrote, in metres with a
calibration; the errors a user meets (exit code 2 and a message naming the problem); and a few real frames of
the shared clips (skipped when ../shared/data is absent)."""
import csv
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from poulbot.tooling.cli import main
from poulbot.vision.camera_info_yaml import write_calibration
from poulbot.vision.footage import pixel_camera
from test_footage import DOTS, dots_frames, write_folder, write_video

DATA = Path(__file__).resolve().parents[3].parent / "shared" / "data"
FRAMES = 40


def track(*arguments) -> int:
    with pytest.raises(SystemExit) as exit_:
        main(["track", *map(str, arguments)])
    return exit_.value.code


def rows_of(path: Path) -> list[dict]:
    with path.open() as table:
        return list(csv.DictReader(table))


@pytest.fixture(scope="module")
def dots_video(tmp_path_factory) -> Path:
    return write_video(tmp_path_factory.mktemp("clip") / "dots.avi", dots_frames(FRAMES), fps=10.0)


@pytest.fixture(scope="module")
def dots_run(dots_video, tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    code = track(dots_video, "--animals", 3, "--contrast", "bright", "-o", out)
    return code, out


def test_a_video_is_tracked_into_a_csv_per_frame(dots_run):
    code, out = dots_run
    assert code == 0
    with (out / "tracks.csv").open() as table:
        assert next(csv.reader(table)) == ["frame", "time_s", "id", "x_px", "y_px", "status"]  # no x_m uncalibrated
    rows = rows_of(out / "tracks.csv")
    assert {r["status"] for r in rows} <= {"tentative", "confirmed", "coasting", "lost"}
    assert {int(r["frame"]) for r in rows} == set(range(FRAMES))
    last = [r for r in rows if int(r["frame"]) == FRAMES - 1 and r["status"] == "confirmed"]
    assert len(last) == 3 and float(last[0]["time_s"]) == pytest.approx((FRAMES - 1) / 10.0)
    # Each dot has one confirmed track on it, within a pixel of where it was drawn.
    truth = np.array([(x + vx * (FRAMES - 1), y + vy * (FRAMES - 1)) for x, y, vx, vy in DOTS])
    found = np.array([(float(r["x_px"]), float(r["y_px"])) for r in last])
    distance = np.linalg.norm(truth[:, None, :] - found[None, :, :], axis=2)
    assert sorted(distance.argmin(axis=1)) == [0, 1, 2] and distance.min(axis=1).max() < 1.0
    # The same three identities from their confirmation to the end.
    confirmed = {r["id"] for r in rows if r["status"] == "confirmed"}
    assert confirmed == {r["id"] for r in last}


def test_the_run_writes_its_settings_background_and_contact_sheet(dots_run):
    _, out = dots_run
    sheet = cv2.imread(str(out / "contact_sheet.png"))
    # 12 frames spread over the clip, 4 per row, each 480 px wide (the 160x128 frames scaled by 3).
    assert sheet.shape == (3 * 384, 4 * 480, 3)
    import yaml

    settings = yaml.safe_load((out / "settings.yaml").read_text())
    detector, tracker = settings["detector"]["ros__parameters"], settings["tracker"]["ros__parameters"]
    assert detector["contrast"] == "bright" and 1 <= detector["threshold"] <= 255
    assert detector["background_source"] == "file" and Path(detector["background_file"]) == out / "background.png"
    assert detector["calibration_file"] == str(out / "pixel_camera.yaml")
    background = cv2.imread(detector["background_file"], cv2.IMREAD_GRAYSCALE)
    assert background.shape == (128, 160) and np.median(background) == pytest.approx(60, abs=3)  # dots gone
    assert detector["animal_pixels"] == pytest.approx(np.pi * 5.5 ** 2, rel=0.35)
    assert tracker["animals"] == 3


def test_the_settings_reproduce_the_run_exactly(dots_run, dots_video, tmp_path):
    _, out = dots_run
    assert track(dots_video, "--settings", out / "settings.yaml", "-o", tmp_path) == 0
    assert (tmp_path / "tracks.csv").read_bytes() == (out / "tracks.csv").read_bytes()


def test_the_python_api_gives_the_tracks_the_command_wrote(dots_run, dots_video, tmp_path):
    from poulbot.tracking.footage_output import write_tracks_csv
    from poulbot.tracking.footage_tracking import FootageTracking
    from poulbot.tracking.settings_file import read_settings
    from poulbot.vision.footage import open_footage

    _, out = dots_run
    run = FootageTracking(open_footage(dots_video), read_settings(out / "settings.yaml"), tmp_path).run()
    assert run.frame_count == len(run.frames) == FRAMES and len(run.track_ids) == 3
    assert write_tracks_csv(run, tmp_path / "tracks.csv").read_bytes() == (out / "tracks.csv").read_bytes()


def test_options_given_beside_the_settings_override_them(dots_run, dots_video, tmp_path):
    import yaml

    _, out = dots_run
    assert track(dots_video, "--settings", out / "settings.yaml", "--threshold", 90, "--roi", "0,0,100,128",
                 "-o", tmp_path) == 0
    detector = yaml.safe_load((tmp_path / "settings.yaml").read_text())["detector"]["ros__parameters"]
    assert detector["threshold"] == 90 and detector["roi_px"] == [0, 0, 100, 128]
    seen = [r for r in rows_of(tmp_path / "tracks.csv") if r["status"] in ("tentative", "confirmed")]
    assert seen and all(float(r["x_px"]) < 100 for r in seen)  # nothing seen outside (a coasting track may drift)


def test_a_background_image_given_is_used_as_the_median_was(dots_run, dots_video, tmp_path):
    _, out = dots_run
    assert track(dots_video, "--animals", 3, "--contrast", "bright", "--background", out / "background.png",
                 "-o", tmp_path) == 0
    assert (tmp_path / "tracks.csv").read_bytes() == (out / "tracks.csv").read_bytes()
    assert not (tmp_path / "background.png").exists()


def test_with_a_calibration_positions_are_in_metres_too(dots_video, tmp_path):
    calibration = write_calibration(tmp_path / "camera.yaml", pixel_camera(160, 128, unit_per_px=0.005))
    assert track(dots_video, "--animals", 3, "--calibration", calibration, "-o", tmp_path / "out") == 0
    rows = rows_of(tmp_path / "out" / "tracks.csv")
    assert list(rows[0]) == ["frame", "time_s", "id", "x_px", "y_px", "x_m", "y_m", "status"]
    for r in rows[:20]:
        assert float(r["x_m"]) == pytest.approx((float(r["x_px"]) + 0.5) * 0.005, abs=1e-4)
        assert float(r["y_m"]) == pytest.approx((128 - float(r["y_px"]) - 0.5) * 0.005, abs=1e-4)


def test_progress_ends_with_one_line_when_not_on_a_terminal(dots_video, tmp_path, capsys):
    assert track(dots_video, "--animals", 3, "-o", tmp_path) == 0
    err = capsys.readouterr().err
    assert f"tracked {FRAMES} frames in" in err and "frames/s" in err
    assert err.count("\n") == 1  # no bar redrawn into a log


def test_on_a_terminal_the_bar_shows_frames_done_of_all_then_the_final_line():
    import io

    from poulbot.tooling.progress import Progress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    terminal = Terminal()
    progress = Progress(8, stream=terminal)
    for _ in range(8):
        progress.update()
    line = progress.close()
    text = terminal.getvalue()
    assert "8/8" in text and "frame/s" in text and text.rstrip().endswith(line)
    assert line.startswith("tracked 8 frames in")


def test_an_overlay_video_is_written_on_request(dots_video, tmp_path):
    assert track(dots_video, "--animals", 3, "-o", tmp_path, "--overlay-video", tmp_path / "overlay.avi") == 0
    capture = cv2.VideoCapture(str(tmp_path / "overlay.avi"))
    count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
    ok, frame = capture.read()
    capture.release()
    assert ok and frame.shape == (128, 160, 3) and count == FRAMES


def test_a_folder_of_frames_is_tracked_at_the_rate_given(tmp_path):
    folder = write_folder(tmp_path / "frames", dots_frames(20))
    assert track(folder, "--animals", 3, "--fps", 20, "-o", tmp_path / "out") == 0
    rows = rows_of(tmp_path / "out" / "tracks.csv")
    assert float([r for r in rows if r["frame"] == "19"][0]["time_s"]) == pytest.approx(19 / 20)


def _mixed_sizes(tmp_path: Path) -> Path:
    images = dots_frames(4)
    images[2] = cv2.resize(images[2], (80, 64))
    return write_folder(tmp_path / "mixed", images)


@pytest.mark.parametrize("case, words", [
    ("unreadable", "not a video OpenCV can read"),
    ("empty video", "holds no frame"),
    ("no images", "holds no images"),
    ("mixed sizes", "frame2.png is 80x64 px"),
    ("too many animals", "--animals 30, but at most 3 animals were seen"),
    ("unknown contrast", "--contrast 'purple': give dark"),
    ("roi outside", "0 <= x0 < x1 <= 160"),
    ("roi not numbers", "give four whole numbers"),
    ("bag options", "--recorded-corrections applies to a bag"),
    ("corrections file missing", "c.yaml: no such corrections file"),
    ("settings typo", "'threshhold' is not a setting of the detector (did you mean 'threshold'?)"),
    ("background size", "is 80x64 px, the camera's frames are 160x128"),
])
def test_errors_exit_with_2_and_say_what_is_wrong(case, words, dots_video, tmp_path, capsys):
    arguments = {
        "unreadable": [tmp_path / "clip.mp4"],
        "empty video": [tmp_path / "empty.avi"],
        "no images": [tmp_path / "nothing"],
        "mixed sizes": [tmp_path / "mixed", "--fps", 10],
        "too many animals": [dots_video, "--animals", 30],
        "unknown contrast": [dots_video, "--contrast", "purple"],
        "roi outside": [dots_video, "--roi", "10,10,200,100"],
        "roi not numbers": [dots_video, "--roi", "a,b,c,d"],
        "bag options": [dots_video, "--recorded-corrections"],
        "corrections file missing": [dots_video, "--corrections", tmp_path / "c.yaml"],
        "settings typo": [dots_video, "--settings", tmp_path / "s.yaml"],
        "background size": [dots_video, "--background", tmp_path / "mixed" / "frame2.png"],
    }[case]
    (tmp_path / "clip.mp4").write_bytes(b"not a video at all" * 50)
    cv2.VideoWriter(str(tmp_path / "empty.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48)).release()
    (tmp_path / "nothing").mkdir()
    _mixed_sizes(tmp_path)
    (tmp_path / "s.yaml").write_text("detector:\n  ros__parameters: {threshhold: 30}\n")
    assert track(*arguments, "-o", tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert err.startswith("poulbot track: ") and words in err, err
    assert "Traceback" not in err


def test_a_bag_with_footage_options_is_refused(tmp_path, capsys):
    bag = tmp_path / "run.mcap"
    bag.write_bytes(b"")
    assert track(bag, "--animals", 3) == 2
    assert "--animals apply to a video or an image folder" in capsys.readouterr().err


def _real_frames(tmp_path: Path, clip: str, frames: int) -> Path:
    if not DATA.is_dir():
        pytest.skip(f"no shared data at {DATA} (the real clips of ../shared/data)")
    if clip == "zebrafish":
        folder = tmp_path / "fish"
        folder.mkdir()
        for path in sorted((DATA / "fasttrack-14-zebrafish" / "frames").glob("*.pgm"))[:frames]:
            shutil.copy(path, folder)
        return folder
    capture = cv2.VideoCapture(str(DATA / "sleap-centered-pair-flies" / "video.mp4"))
    images = [capture.read()[1] for _ in range(frames)]
    capture.release()
    return write_video(tmp_path / "flies.avi", images, fps=15.0)


def test_real_zebrafish_frames_dark_fish_are_found_and_counted(tmp_path, capsys):
    folder = _real_frames(tmp_path, "zebrafish", 30)
    assert track(folder, "--animals", 14, "--fps", 25, "-o", tmp_path / "out") == 0
    out = capsys.readouterr().out
    assert "dark animals" in out  # found by itself: no --contrast given
    import yaml

    detector = yaml.safe_load((tmp_path / "out" / "settings.yaml").read_text())["detector"]["ros__parameters"]
    assert detector["contrast"] == "dark"
    # FastTrack's reference: fish of 50-170 px at threshold 60.
    assert 50 <= detector["animal_pixels"] <= 170 and 30 <= detector["threshold"] <= 90
    last = [r for r in rows_of(tmp_path / "out" / "tracks.csv") if r["frame"] == "29" and r["status"] == "confirmed"]
    assert 10 <= len(last) <= 14


def test_real_zebrafish_frames_are_reproduced_exactly_from_their_settings(tmp_path):
    folder = _real_frames(tmp_path, "zebrafish", 25)
    assert track(folder, "--animals", 14, "--fps", 25, "-o", tmp_path / "first") == 0
    assert track(folder, "--fps", 25, "--settings", tmp_path / "first" / "settings.yaml", "-o", tmp_path / "again") == 0
    first = (tmp_path / "first" / "tracks.csv").read_bytes()
    assert first.count(b"\n") > 14 * 20 and (tmp_path / "again" / "tracks.csv").read_bytes() == first


def test_real_fly_frames_bright_flies_two_at_most(tmp_path, capsys):
    video = _real_frames(tmp_path, "flies", 45)
    assert track(video, "--animals", 2, "-o", tmp_path / "out") == 0
    assert "bright animals" in capsys.readouterr().out
    rows = rows_of(tmp_path / "out" / "tracks.csv")
    per_frame = {}
    for r in rows:
        per_frame.setdefault(r["frame"], set()).add(r["id"]) if r["status"] == "confirmed" else None
    assert max(len(ids) for ids in per_frame.values()) == 2
    assert len({r["id"] for r in rows if r["status"] == "confirmed"}) == 2
