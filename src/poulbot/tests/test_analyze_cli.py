"""`poulbot analyze` (a real process) on a folder of recordings: simulated individual tests as bags and CSV, a
simulated group test as a bag, a truncated bag, a garbage CSV and a folder that is no bag. The report opens
(index.html with the figures, every number in CSV / JSON), the bad recordings are named and skipped, the
classifier trained on a separate series scores the individual tests; nothing readable at all is an error."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from poulbot.sim.recordings import group_test, individual_test, write_bag
from poulbot.sim.chick_model import AVOIDING, IMPRINTED, NON_IMPRINTED

POULBOT = str(Path(sys.executable).parent / "poulbot")


def poulbot(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([POULBOT, *args], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("analyze")
    recordings, training = root / "recordings", root / "training"
    recordings.mkdir()
    for index, cls in enumerate((IMPRINTED, NON_IMPRINTED, AVOIDING) * 2):
        individual_test(cls, 500 + index, duration_s=20.0, dt_s=0.25).write_csv(training / f"chick{index}.csv")
    write_bag(individual_test(IMPRINTED, 11, duration_s=20.0, dt_s=0.25), recordings / "chick_a")
    write_bag(individual_test(AVOIDING, 12, duration_s=20.0, dt_s=0.25), recordings / "chick_b")
    individual_test(NON_IMPRINTED, 13, duration_s=20.0, dt_s=0.25).write_csv(recordings / "chick_c.csv")
    write_bag(group_test(seed=2, chick_count=6, imprinted_fraction=1.0, duration_s=60.0, dt_s=0.1, trials=1),
              recordings / "group")
    shutil.copytree(recordings / "chick_a", recordings / "truncated")
    (data,) = (recordings / "truncated").glob("*.mcap")
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])   # cut mid-file, as a full disk would
    (recordings / "garbage.csv").write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00 not a table at all \xff\xfe")
    (recordings / "not_a_bag").mkdir()
    return root


def test_a_folder_of_recordings_gives_a_report_and_the_bad_ones_are_named_and_skipped(folders):
    report = folders / "report"
    model = folders / "lda.json"
    run = poulbot("analyze", str(folders / "recordings"), "--train", str(folders / "training"), "--save-model",
                  str(model), "-o", str(report))
    print(run.stdout, run.stderr[-2000:])
    assert run.returncode == 0, run.stderr
    for bad in ("truncated", "garbage.csv", "not_a_bag"):
        assert f"skipped {folders / 'recordings' / bad}" in run.stderr
    assert "13/13" in run.stderr                              # the progress bar reached its end (6 + 7 inputs)
    summary = json.loads((report / "summary.json").read_text())
    analysed = {r["name"]: r for r in summary["recordings"]}
    assert set(analysed) == {"chick_a", "chick_b", "chick_c", "group"}
    assert {r["recording"].rsplit("/", 1)[-1] for r in summary["skipped"]} == {"truncated", "garbage.csv",
                                                                                 "not_a_bag"}
    assert analysed["group"]["kind"] == "group" and analysed["chick_a"]["kind"] == "individual"
    assert analysed["group"]["leadership"]["correlation_zero_lag"] > 0.8
    classification = summary["classification"]
    assert classification["count"] == 3 and classification["accuracy"] == 1.0
    page = (report / "index.html").read_text()
    for needed in ("truncated", "garbage.csv", "fig7_dm_vm.png", "recordings/group/fig8_diagonal.png",
                   "Accuracy 100.0%"):
        assert needed in page
    for figure in ("fig7_dm_vm.png", "recordings/group/fig8_diagonal.png"):
        assert (report / figure).stat().st_size > 10_000
    table = pq.read_table(report / "recordings" / "group" / "trajectories.parquet")
    frames = len(set(table.column("time_s").to_pylist()))
    series = len((report / "recordings" / "group" / "leadership.csv").read_text().splitlines()) - 1
    assert frames - 2 <= series <= frames                           # the session: all but the frame after its end
    assert set(table.column("agent").to_pylist()) == {"chick", "robot"}
    assert frames > 300 and table.num_rows == frames * (6 + 1)      # six chicks and the robot in every frame
    assert "predicted_class" in (report / "features.csv").read_text().splitlines()[0]
    assert json.loads(model.read_text())["format"] == "poulbot-lda-1"

    again = poulbot("analyze", str(folders / "recordings" / "chick_b"), "--model", str(model), "-o",
                    str(folders / "report2"), "--quiet")
    assert again.returncode == 0, again.stderr
    rows = (folders / "report2" / "features.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].endswith(",avoiding,avoiding")   # true class, then predicted


def test_nothing_readable_is_an_error_that_names_each_recording(folders):
    run = poulbot("analyze", str(folders / "recordings" / "garbage.csv"), str(folders / "recordings" / "truncated"),
                  "-o", str(folders / "report_bad"), "--quiet")
    assert run.returncode == 1
    assert "garbage.csv" in run.stderr and "truncated" in run.stderr
    assert "analysed 0 recording(s), skipped 2" in run.stdout
    assert (folders / "report_bad" / "index.html").exists()
