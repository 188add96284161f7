"""A run folder as `make demo` leaves it (RUN/bag beside the group logger's group.csv, the behaviour's
behavior_trace.csv, logs/ and frames/): `poulbot track RUN/` re-tracks its bag, and `poulbot analyze RUN/`
analyses the bag and takes the two CSV logs for what they are (not recordings of tracks), skipping nothing."""
import csv
import subprocess
import sys

import pytest

from poulbot.analysis.report import find_recordings
from test_retrack import FRAMES, write_bag

pytest.importorskip("rosbags")


@pytest.fixture
def run_folder(tmp_path):
    run = tmp_path / "2026-12-21T10-00-00_demo"
    run.mkdir()
    write_bag(run / "bag", live_ids={"a": 7, "b": 3})
    (run / "group.csv").write_text("stamp_s,count,centre_x_m,centre_y_m,dispersion_m,max_distance_to_centre_m,"
                                   "robot_id,robot_group_distance_m\n0.400,2,1.2,1.3,0.3,0.4,poulbot1,0.5\n")
    (run / "behavior_trace.csv").write_text("time_s,robot_x_m,robot_y_m,robot_heading_rad,group_x_m,group_y_m\n"
                                            "0.1,0.3,0.3,0.78,1.2,1.3\n")
    for folder in ("logs", "frames"):
        (run / folder).mkdir()
    (run / "logs" / "tracker.log").write_text("[tracker] started\n")
    return run


def test_track_re_tracks_the_bag_of_a_run_folder(run_folder, tmp_path):
    out = tmp_path / "tracks.csv"
    done = subprocess.run([sys.executable, "-m", "poulbot.tooling.cli", "track", str(run_folder), "-o", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "100.00 % of the live chick-frames under the same id" in done.stdout
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert {r["track_id"] for r in rows} == {"7", "3"} and len({r["frame"] for r in rows}) == FRAMES


def test_analyze_takes_the_bag_of_a_run_folder_and_not_its_logs(run_folder, tmp_path):
    assert find_recordings([run_folder]) == [run_folder / "bag"]
    done = subprocess.run([sys.executable, "-m", "poulbot.tooling.cli", "analyze", str(run_folder), "-o",
                           str(tmp_path / "report"), "--quiet"], capture_output=True, text=True, timeout=300)
    assert "analysed 1 recording(s), skipped 0" in done.stdout, done.stdout + done.stderr
    assert "group.csv" not in done.stderr and "behavior_trace.csv" not in done.stderr
    assert (tmp_path / "report" / "index.html").is_file()
