"""Test series: a file of 6 individual tests (5 chicks, one tested twice) and 2 leadership tests run by one
command in the simulator, interrupted once by SIGINT and resumed without running a done trial again; then the
per-animal report (tracks of one animal merged within a trial, its tests pooled), its metadata columns in every
CSV, and Fig. 7's classification over the animals with a classifier trained on another simulated series. Bad
series files exit 2 with the file and the key. Trials are short (30 s individual, 60 s leadership, 0.2 s step)."""
import csv
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from test.helpers.ros_testing import wait_for

from poulbot.series.analysis import merge_tracks
from poulbot.series.schedule import Series, SeriesError
from poulbot.tooling.cli import build_parser

CHICKS = [{"id": "C01", "hatch_date": "2026-12-18", "stimulus": "red_robot", "group": "A", "sim_class": "imprinted"},
          {"id": "C02", "hatch_date": "2026-12-18", "stimulus": "red_robot", "group": "A", "sim_class": "imprinted"},
          {"id": "C03", "hatch_date": "2026-12-19", "stimulus": "none", "group": "B", "sim_class": "non_imprinted"},
          {"id": "C04", "hatch_date": "2026-12-19", "stimulus": "none", "group": "B", "sim_class": "avoiding"},
          {"id": "C05", "hatch_date": "2026-12-17", "stimulus": "red_robot", "group": "A", "sim_class": "avoiding"}]
TRIALS = [{"type": "individual", "chicks": ["C01"], "duration_s": 30},
          {"type": "individual", "chicks": ["C02"], "duration_s": 30},
          {"type": "individual", "chicks": ["C03"], "duration_s": 30, "repeat": 2},
          {"type": "individual", "chicks": ["C04"], "duration_s": 30},
          {"type": "individual", "chicks": ["C05"], "duration_s": 30, "parameters": {"speed_mps": 0.07}},
          {"pause_s": 0.5},
          {"type": "leadership", "chicks": ["C01", "C02"], "duration_s": 60},
          {"type": "leadership", "chicks": ["C01", "C02", "C03", "C04"], "duration_s": 60}]
METADATA = ("series", "trial", "type")
ANIMAL_METADATA = ("chick_id", "hatch_date", "age_days", "stimulus", "group")


def series_file(folder: Path, **changes) -> Path:
    document = {"series": {"name": "test_week", "date": "2026-12-21", "seed": 3, "pause_s": 0.3,
                           "track_breaks_per_min": 6.0},
                "chicks": CHICKS, "trials": TRIALS}
    document.update(changes)
    path = folder / "series.yaml"
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def done_trials(folder: Path) -> dict:
    try:
        return json.loads((folder / "series_state.json").read_text())["done"]
    except (OSError, ValueError, KeyError):
        return {}


def read_csv(path: Path) -> list[dict]:
    with path.open() as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def series_run(tmp_path_factory):
    """The series run by `poulbot series run`, stopped by SIGINT after two trials, then resumed."""
    root = tmp_path_factory.mktemp("series")
    path, out = series_file(root), root / "week"
    command = [sys.executable, "-m", "poulbot.tooling.cli", "series", "run", str(path), "-o", str(out)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    first = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        wait_for(lambda: len(done_trials(out)) >= 2, 240, "two trials done")
        first.send_signal(signal.SIGINT)
        output, _ = first.communicate(timeout=60)
    finally:
        if first.poll() is None:
            first.kill()
    done_before = done_trials(out)
    bags_before = {key: sorted((out / key / "bag").iterdir())[0].stat().st_mtime_ns for key in done_before}
    leftovers = sorted(p.name for p in out.iterdir() if p.name.endswith(".partial"))
    second = subprocess.run(command, capture_output=True, text=True, env=env, timeout=600)
    return {"root": root, "out": out, "first_status": first.returncode, "first_output": output,
            "done_before": done_before, "bags_before": bags_before, "leftovers": leftovers, "second": second}


def test_an_interrupted_series_resumes_without_running_a_done_trial_again(series_run):
    out, second = series_run["out"], series_run["second"]
    assert series_run["first_status"] == 130, series_run["first_output"]
    assert "interrupted" in series_run["first_output"] and "resumes" in series_run["first_output"]
    assert 2 <= len(series_run["done_before"]) < 8 and series_run["leftovers"] == []
    assert second.returncode == 0, second.stdout + second.stderr
    for key, mtime in series_run["bags_before"].items():
        assert f"trial {key}: done before, skipped" in second.stdout
        assert sorted((out / key / "bag").iterdir())[0].stat().st_mtime_ns == mtime
    done = done_trials(out)
    assert len(done) == 8
    assert sum(k.split("_")[1] == "individual" for k in done) == 6
    metadata = yaml.safe_load((out / "004_individual_C03" / "trial.yaml").read_text())
    assert metadata["repetition"] == 2 and metadata["chicks"][0]["age_days"] == 2
    assert metadata["chicks"][0]["stimulus"] == "none" and metadata["sim_class"] == {"C03": "non_imprinted"}
    assert yaml.safe_load((out / "006_individual_C05" / "trial.yaml").read_text())["parameters"] == {
        "speed_mps": 0.07}


def test_the_bag_carries_the_trial_metadata(series_run):
    from poulbot.analysis.trajectories import load_recording

    recording = load_recording(series_run["out"] / "007_leadership_C01-C02" / "bag")
    first = [e for e in recording.events if e.description == "series trial"]
    assert first and first[0].data["trial_key"] == "007_leadership_C01-C02"
    assert [c["chick_id"] for c in json.loads(first[0].data["chicks"])] == ["C01", "C02"]


@pytest.fixture(scope="module")
def series_report(series_run):
    from poulbot.sim.recordings import individual_series

    training = series_run["root"] / "training"
    for recording in individual_series(seed=11, count=15, duration_s=30.0):
        recording.write_csv(training / f"{recording.source}.csv")
    report = series_run["root"] / "report"
    args = build_parser().parse_args(["analyze", str(series_run["out"]), "--train", str(training),
                                      "-o", str(report)])
    assert args.handler(args) == 0
    return report


def test_the_report_is_per_animal_with_the_metadata_in_every_csv(series_report):
    animals = read_csv(series_report / "animals.csv")
    assert [a["chick_id"] for a in animals] == ["C01", "C02", "C03", "C04", "C05"]
    assert {a["chick_id"]: int(a["individual_tests"]) for a in animals}["C03"] == 2
    c05 = next(a for a in animals if a["chick_id"] == "C05")
    assert (c05["hatch_date"], c05["age_days"], c05["stimulus"], c05["group"]) == ("2026-12-17", "4", "red_robot", "A")
    per_trial = read_csv(series_report / "animal_trials.csv")
    assert len(per_trial) == 6
    assert max(int(r["tracks_merged"]) for r in per_trial) > 1  # the tracker's pieces of one chick, merged
    assert all(float(r["tracked_s"]) > 0.6 * 30 for r in per_trial)  # the pieces together: most of the test
    for name, columns in (("animals.csv", ("series", *ANIMAL_METADATA)),
                          ("animal_trials.csv", (*METADATA, *ANIMAL_METADATA)),
                          ("trials.csv", METADATA + ("chick_ids", "groups")),
                          ("leadership.csv", METADATA + ("chick_ids", "groups"))):
        header = read_csv(series_report / name)[0].keys()
        assert set(columns) <= set(header), (name, header)


def test_fig7_classifies_the_animals_and_fig8_the_leadership_trials(series_report):
    animals = read_csv(series_report / "animals.csv")
    right = sum(a["predicted_class"] == a["true_class"] for a in animals)
    assert right >= 4, [(a["chick_id"], a["true_class"], a["predicted_class"]) for a in animals]
    assert (series_report / "fig7_animals.png").stat().st_size > 10_000
    leadership = read_csv(series_report / "leadership.csv")
    assert [r["chick_ids"] for r in leadership] == ["C01 C02", "C01 C02 C03 C04"]
    assert all(float(r["correlation"]) > 0.5 for r in leadership)
    assert len(list(series_report.glob("fig8_*.png"))) == 2


def test_tracks_of_one_animal_are_merged_frame_by_frame():
    import numpy as np

    from poulbot.analysis.trajectories import Trajectories

    xy = np.full((6, 2, 2), np.nan)
    xy[:3, 0] = [[0.1, 0.1], [0.2, 0.1], [0.3, 0.1]]
    xy[4:, 1] = [[0.5, 0.1], [0.6, 0.1]]
    merged = merge_tracks(Trajectories(np.arange(6.0), ["4", "9"], xy, chick_classes={"4": 3, "9": 3}), "C07")
    assert merged.chick_ids == ["C07"] and merged.chick_classes == {"C07": 3}
    np.testing.assert_allclose(merged.chick_xy[:, 0, 0], [0.1, 0.2, 0.3, np.nan, 0.5, 0.6])


@pytest.mark.parametrize("change, words", [
    ({"chicks": CHICKS + [dict(CHICKS[1])]}, ["chicks[5].id", "'C02' is listed twice"]),
    ({"trials": [{"chicks": ["C01"], "duration_s": 30}]}, ["trials[0].type", "missing trial type"]),
    ({"trials": [{"type": "grouptest", "chicks": ["C01"], "duration_s": 30}]}, ["trials[0].type", "grouptest"]),
    ({"trials": [{"type": "individual", "chicks": ["C09"], "duration_s": 30}]}, ["trials[0].chicks", "C09"]),
    ({"trials": [{"type": "individual", "chicks": ["C01", "C02"], "duration_s": 30}]}, ["trials[0].chicks"]),
    ({"trials": [{"type": "leadership", "chicks": ["C01", "C01"], "duration_s": 30}]}, ["listed twice"]),
    ({"trials": [{"type": "individual", "chicks": ["C01"]}]}, ["trials[0].duration_s"]),
    ({"chicks": [{"id": "C01", "hatch_date": "yesterday"}]}, ["chicks[0].hatch_date"]),
])
def test_a_bad_series_file_is_refused_naming_the_file_and_key_exit_2(tmp_path, capsys, change, words):
    path = series_file(tmp_path, **change)
    with pytest.raises(SeriesError) as caught:
        Series.load(path)
    for word in (str(path), *words):
        assert word in str(caught.value)
    for verb in ("check", "run"):
        args = build_parser().parse_args(["series", verb, str(path), *(["-o", str(tmp_path / "o")] if verb == "run"
                                                                        else [])])
        assert args.handler(args) == 2
        assert words[0] in capsys.readouterr().err
