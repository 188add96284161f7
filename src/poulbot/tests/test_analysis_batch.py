"""Batch analysis (poulbot.analysis.batch): the report over several recordings is the same analysed in this
process, on a process pool, and on a Dask cluster; bad worker counts and unreachable schedulers are refused."""
from __future__ import annotations

import json

import pytest

from poulbot.analysis.batch import BatchError
from poulbot.analysis.report import analyze
from poulbot.sim.recordings import individual_series


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    folder = tmp_path_factory.mktemp("recordings")
    for trajectories in individual_series(3, 4, 20.0):
        trajectories.write_csv(folder / f"{trajectories.source}.csv")
    (folder / "broken.csv").write_text("time_s,track_id,x_m,y_m\n0.0,a,nan\n")  # unreadable: skipped, named
    return folder


def _per_chick(report) -> tuple[list, list]:
    summary = json.loads((report.folder / "summary.json").read_text())
    chicks = [(r["name"], r["kind"], r["chicks"], r["chick_features"]) for r in summary["recordings"]]
    return chicks, [s["recording"] for s in summary["skipped"]]


def test_pool_gives_the_same_report_as_one_process(recordings, tmp_path):
    one = analyze([recordings], tmp_path / "one", jobs=1)
    two = analyze([recordings], tmp_path / "two", jobs=2)
    assert len(one.results) == 4
    assert _per_chick(one) == _per_chick(two)
    assert (tmp_path / "one" / "features.csv").read_text() == (tmp_path / "two" / "features.csv").read_text()
    assert sorted(p.name for p in (tmp_path / "two" / "recordings").iterdir()) == sorted(r.name for r in two.results)


def test_dask_cluster_gives_the_same_report(recordings, tmp_path):
    distributed = pytest.importorskip("distributed", reason="Dask's `distributed` is not installed")
    one = analyze([recordings], tmp_path / "one", jobs=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        on_cluster = analyze([recordings], tmp_path / "cluster", scheduler=c.scheduler_address)
    assert _per_chick(one) == _per_chick(on_cluster)
    assert (tmp_path / "one" / "features.csv").read_text() == (tmp_path / "cluster" / "features.csv").read_text()


@pytest.mark.parametrize("jobs", [-1, 1.5])
def test_bad_worker_count_is_refused(recordings, tmp_path, jobs):
    with pytest.raises(BatchError, match="worker count"):
        analyze([recordings], tmp_path / "out", jobs=jobs)
    assert not (tmp_path / "out").exists()  # refused before anything is written


def test_unreachable_scheduler_is_refused(recordings, tmp_path):
    pytest.importorskip("distributed", reason="Dask's `distributed` is not installed")
    with pytest.raises(BatchError, match="no Dask scheduler answers"):
        analyze([recordings], tmp_path / "out", scheduler="tcp://127.0.0.1:9")
