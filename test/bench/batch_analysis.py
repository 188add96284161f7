"""Batch analysis throughput: `poulbot analyze` (poulbot.analysis.report.analyze) over many simulated
recordings (poulbot.sim.recordings: individual tests as `poulbot analyze --simulate-series` writes them, and
group tests, whose leadership analysis and figure are most of the cost), in this
process (1 worker), on a process pool of 2 workers, and on a Dask LocalCluster of 2 worker processes (the path a
lab cluster takes with --dask-scheduler). Prints recordings per second for each, and checks that the reports'
per-chick tables are the same.

    python test/bench/batch_analysis.py [--smoke] [--recordings N] [--group-tests G] [--duration S]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core per worker: the pool is the parallelism
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src" / "poulbot"))


def simulate(folder: Path, recordings: int, duration_s: float, group_tests: int = 0) -> None:
    """`recordings` in all: `group_tests` group tests (8 chicks), the rest individual tests, `duration_s` each."""
    from poulbot.sim.recordings import group_test, individual_series

    for seed in range(1, group_tests + 1):
        trajectories = group_test(seed, 8, duration_s=duration_s, name=f"group{seed:03d}")
        trajectories.write_csv(folder / f"{trajectories.source}.csv")
    recordings -= group_tests

    per_series = 10
    for seed in range(1, (recordings + per_series - 1) // per_series + 1):
        count = min(per_series, recordings - (seed - 1) * per_series)
        for trajectories in individual_series(seed, count, duration_s):
            trajectories.write_csv(folder / f"{trajectories.source}.csv")


def timed(label: str, run, count: int) -> list:
    """Wall time and throughput; the CPU seconds of this process and its finished children (the pool's workers,
    not the cluster's, which outlive the run) show how much of the wall time a loaded machine gave it."""
    start, cpu_start = time.perf_counter(), os.times()
    report = run()
    elapsed_s, cpu_end = time.perf_counter() - start, os.times()
    cpu_s = sum(cpu_end[:4]) - sum(cpu_start[:4])
    print(f"  {label:<34} {elapsed_s:7.1f} s   {count / elapsed_s:6.2f} recordings/s   CPU {cpu_s:6.1f} s   "
          f"({len(report.results)} analysed, {len(report.skipped)} skipped)")
    return json.loads((report.folder / "summary.json").read_text())["recordings"]


def main() -> None:
    from poulbot.analysis.report import analyze

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true",
                        help="a short run (CI): 4 recordings (1 group test) of 10 s, no warm-up")
    parser.add_argument("--group-tests", type=int, default=20, help="of which group tests (default 20)")
    parser.add_argument("--recordings", type=int, default=100, help="simulated recordings (default 100)")
    parser.add_argument("--duration", type=float, default=45.0, help="seconds per recording (default 45)")
    args = parser.parse_args()
    count, duration_s = (4, 10.0) if args.smoke else (args.recordings, args.duration)
    groups = 1 if args.smoke else args.group_tests
    if not 0 <= groups <= count:
        raise SystemExit(f"batch analysis: --group-tests {groups}: between 0 and --recordings ({count})")

    work = Path(tempfile.mkdtemp(prefix="poulbot_batch_"))
    recordings = work / "recordings"
    recordings.mkdir()
    simulate(recordings, count, duration_s, groups)
    # Two recordings through each path first (not in smoke runs): imports and first plots are not throughput.
    warm_up = work / "warm_up"
    warm_up.mkdir()
    if not args.smoke:
        simulate(warm_up, 2, duration_s, 1)
        analyze([warm_up], work / "warm_up_report", jobs=1)
    print(f"batch analysis of {count} simulated recordings ({groups} group tests) of {duration_s:g} s, load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores:")
    serial = timed("1 worker (this process)", lambda: analyze([recordings], work / "jobs1", jobs=1), count)
    pooled = timed("2 workers (process pool, --jobs 2)", lambda: analyze([recordings], work / "jobs2", jobs=2),
                   count)
    same = [serial == pooled]
    try:
        from distributed import LocalCluster
    except ImportError:
        print("  Dask cluster: skipped (pip install distributed)")
    else:
        with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
            if not args.smoke:
                analyze([warm_up], work / "warm_up_cluster", scheduler=cluster.scheduler_address)
            on_cluster = timed("Dask LocalCluster, 2 workers", lambda: analyze(
                [recordings], work / "cluster", scheduler=cluster.scheduler_address), count)
        same.append(serial == on_cluster)
    print(f"  per-chick tables the same on every path: {'yes' if all(same) else 'NO'}")
    if not all(same):
        raise SystemExit(f"batch analysis: the reports differ; see {work}")


if __name__ == "__main__":
    main()
