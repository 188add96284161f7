"""Many recordings analysed at once: each recording's part of the report (its folder under recordings/NAME and
its RecordingResult) is independent of the others, so it runs in a worker: in this process (`jobs=1`), on a
process pool of this machine's cores (`jobs=N`), or on a Dask cluster (`scheduler="tcp://host:8786"`). The
results come back in the recordings' order, so the report is the same whichever way it ran.

On a cluster every worker writes the recording folders itself: the report folder and the recordings must be on
a file system the workers share (the lab's NFS share, say), at the same paths.
"""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterator, Sequence

from poulbot.analysis.features import FeatureSettings

if TYPE_CHECKING:
    from poulbot.analysis.report import RecordingResult


class BatchError(ValueError):
    """A batch that cannot be run as asked (bad worker count, no reachable scheduler, Dask not installed)."""


@dataclass(frozen=True)
class RecordingJob:
    """One recording to analyse into `folder`/recordings/`name`."""
    path: Path
    name: str
    folder: Path
    settings: FeatureSettings
    kind: str
    retrack: bool = False


@dataclass
class RecordingOutcome:
    """The result of one job: a RecordingResult, or why the recording was skipped."""
    path: Path
    result: RecordingResult | None = None
    skipped: str = ""


def analyse_job(job: RecordingJob, show_progress: bool = False) -> RecordingOutcome:
    """Load and analyse one recording; an unreadable or odd recording is an outcome, not an exception (one
    recording must not end the analysis of the others)."""
    from poulbot.analysis.report import _analyse_one
    from poulbot.analysis.trajectories import RecordingError, load_recording

    try:
        trajectories = load_recording(job.path, retrack=job.retrack, progress=show_progress)
        return RecordingOutcome(job.path, _analyse_one(trajectories, job.path, job.name, job.folder, job.settings,
                                                       job.kind))
    except RecordingError as error:
        return RecordingOutcome(job.path, skipped=str(error).removeprefix(f"{job.path}: "))
    except Exception as error:  # noqa: BLE001 - one odd recording must not end the analysis of the others
        return RecordingOutcome(job.path, skipped=f"cannot be analysed ({type(error).__name__}: {error})")


def _quiet_job(job: RecordingJob) -> RecordingOutcome:
    return analyse_job(job, show_progress=False)


def check_jobs(jobs: int) -> int:
    """The worker count: `jobs` >= 1, or 0 for every core of this machine."""
    if not isinstance(jobs, int) or jobs < 0:
        raise BatchError(f"jobs {jobs!r}: give a worker count >= 1, or 0 for all {os.cpu_count()} cores")
    return jobs or (os.cpu_count() or 1)


def run_jobs(jobs_list: Sequence[RecordingJob], jobs: int = 1, scheduler: str | None = None,
             progress: Callable[[int], object] = lambda n: None, show_progress: bool = False
             ) -> Iterator[RecordingOutcome]:
    """The outcome of every job, in the jobs' order. `jobs`: worker processes on this machine (1: this process;
    0: all cores); `scheduler`: a Dask scheduler's address (then `jobs` is ignored: the cluster's workers run)."""
    if scheduler:
        yield from _on_dask(jobs_list, scheduler, progress)
        return
    workers = min(check_jobs(jobs), max(len(jobs_list), 1))
    if workers == 1:
        for job in jobs_list:
            yield analyse_job(job, show_progress)
            progress(1)
        return
    # Workers import the analysis once each; chunks of a few recordings keep the pickling overhead small.
    chunk = max(1, len(jobs_list) // (workers * 4))
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for outcome in pool.map(_quiet_job, jobs_list, chunksize=chunk):
            progress(1)
            yield outcome


def _on_dask(jobs_list: Sequence[RecordingJob], scheduler: str, progress: Callable[[int], object]
             ) -> Iterator[RecordingOutcome]:
    try:
        from distributed import Client
    except ImportError:
        raise BatchError("--dask-scheduler needs Dask's `distributed` package: pip install distributed "
                         "(or run on this machine's cores with --jobs N)") from None
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError) as error:
        raise BatchError(f"no Dask scheduler answers at {scheduler!r} ({error}): start one with "
                         f"`dask scheduler` and workers with `dask worker {scheduler}`, or use --jobs N") from None
    try:
        futures = client.map(_quiet_job, list(jobs_list), pure=False)
        for future in futures:  # in the jobs' order, whichever finishes first
            outcome = future.result()
            progress(1)
            yield outcome
    finally:
        client.close()
