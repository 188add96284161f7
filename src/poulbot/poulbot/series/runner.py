"""Running a series: its trials one after another, each recorded in its own folder of the series folder with
its metadata, and the series' progress kept so that a run stopped by Ctrl-C (SIGINT) or SIGTERM resumes where
it stopped.

    SERIES_FOLDER/
      series.yaml            the series file as it was run (what `poulbot analyze SERIES_FOLDER` reads)
      series_state.json      the trials done (with a fingerprint of each), the one interrupted
      001_individual_C01/    one folder per trial: trial.yaml (the trial, its chicks' records, parameters,
        trial.yaml           seed, start and end), and bag/ (its recording, the metadata also as the first
        bag/                 experiment/events message)

A trial interrupted half way is thrown away (its folder is removed) and runs again on resume; a done trial is
never run twice. A trial edited in the file after it ran is refused on resume (use a new series folder).
"""
from __future__ import annotations

import datetime
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

from poulbot.series.schedule import PlannedTrial, Series, SeriesError

STATE_FILE = "series_state.json"
SERIES_COPY = "series.yaml"
TRIAL_FILE = "trial.yaml"
INTERRUPTED = 130


class SeriesInterrupted(Exception):
    """SIGINT or SIGTERM while a series runs."""


def trial_metadata(series: Series, trial: PlannedTrial) -> dict[str, Any]:
    """The trial's metadata columns and records (written to trial.yaml and into the bag)."""
    return {"series": series.name, "series_date": series.date.isoformat(), "trial": trial.number,
            "trial_key": trial.key, "entry": trial.entry, "repetition": trial.repetition, "type": trial.trial_type,
            "duration_s": trial.duration_s, "seed": trial.seed, "parameters": dict(trial.parameters),
            "backend": series.backend, "fingerprint": trial.fingerprint(),
            "chicks": [series.chicks[c].record(series.date) for c in trial.chicks]}


class SeriesRunner:
    """Runs `series` into `folder`; `log` gets one line per step."""

    def __init__(self, series: Series, folder: str | Path, skip_pauses: bool = False,
                 log: Callable[[str], None] = print):
        self.series, self.folder, self.skip_pauses, self.log = series, Path(folder), skip_pauses, log
        self.state: dict[str, Any] = {"series": series.name, "done": {}, "interrupted": None}

    # ------------------------------------------------------------------ state
    def _load_state(self) -> None:
        path = self.folder / STATE_FILE
        if not path.exists():
            return
        try:
            state = json.loads(path.read_text())
        except (OSError, ValueError) as error:
            raise SeriesError(f"{path}: cannot read the series' progress ({error})") from None
        if state.get("series") != self.series.name:
            raise SeriesError(f"{path}: this folder holds series {state.get('series')!r}, not "
                              f"{self.series.name!r}: give another output folder")
        self.state = state

    def _save_state(self) -> None:
        path = self.folder / STATE_FILE
        partial = path.with_suffix(".json.partial")
        partial.write_text(json.dumps(self.state, indent=1, sort_keys=True) + "\n")
        os.replace(partial, path)

    def _check_done(self, trial: PlannedTrial) -> bool:
        done = self.state["done"].get(trial.key)
        if done is None:
            return False
        if done.get("fingerprint") != trial.fingerprint():
            raise SeriesError(f"{self.series.path}: trials[{trial.entry}]: trial {trial.key} was run with other "
                              f"settings than the file now gives: run the edited series into a new folder")
        return True

    # ------------------------------------------------------------------ running
    def run(self) -> int:
        """0 when every trial is done, INTERRUPTED (130) after SIGINT/SIGTERM; raises SeriesError."""
        self.folder.mkdir(parents=True, exist_ok=True)
        self._load_state()
        shutil.copyfile(self.series.path, self.folder / SERIES_COPY)
        previous = {sig: signal.signal(sig, _raise_interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
        ran = 0
        try:
            for trial in self.series.trials:
                if self._check_done(trial):
                    self.log(f"trial {trial.key}: done before, skipped")
                    continue
                if ran and trial.pause_before_s > 0 and not self.skip_pauses:
                    self.log(f"pause {trial.pause_before_s:g} s")
                    _wait(trial.pause_before_s)
                self._run_one(trial)
                ran += 1
        except SeriesInterrupted:
            done = len(self.state["done"])
            self.log(f"interrupted: {done} of {len(self.series.trials)} trials done; the same command resumes")
            return INTERRUPTED
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
        self.log(f"series {self.series.name}: all {len(self.series.trials)} trials done in {self.folder}")
        return 0

    def _run_one(self, trial: PlannedTrial) -> None:
        final = self.folder / trial.key
        partial = self.folder / (trial.key + ".partial")
        for stale in (final, partial):
            if stale.exists():  # left by an interrupted or failed run: that trial is run again from the start
                shutil.rmtree(stale)
        partial.mkdir()
        metadata = trial_metadata(self.series, trial)
        metadata["started"] = _now()
        self.state["interrupted"] = trial.key
        self.log(f"trial {trial.key}: {trial.trial_type}, chicks {', '.join(trial.chicks)}, {trial.duration_s:g} s")
        try:
            if self.series.backend == "simulator":
                metadata["sim_class"] = self._simulate(trial, partial, metadata)
            else:
                self._launch(trial, partial)
        except SeriesInterrupted:
            shutil.rmtree(partial, ignore_errors=True)
            self._save_state()
            raise
        metadata["finished"] = _now()
        _write_yaml(partial / TRIAL_FILE, metadata)
        os.replace(partial, final)
        self.state["done"][trial.key] = {"fingerprint": trial.fingerprint(), "finished": metadata["finished"]}
        self.state["interrupted"] = None
        self._save_state()

    def _simulate(self, trial: PlannedTrial, folder: Path, metadata: dict) -> dict[str, str]:
        from poulbot.analysis.trajectories import RecordedEvent
        from poulbot.series.simulated import simulate_trial
        from poulbot.sim.recordings import write_bag

        recording, classes = simulate_trial(self.series, trial)
        flat = {key: json.dumps(value) if isinstance(value, (dict, list)) else str(value)
                for key, value in metadata.items()}
        recording.events.insert(0, RecordedEvent(float(recording.time_s[0]), "info", "series trial", flat))
        write_bag(recording, folder / "bag")
        return classes

    def _launch(self, trial: PlannedTrial, folder: Path) -> None:
        """`poulbot launch` of the trial type's launch YAML for the trial's duration, its run folder in `folder`;
        on SIGINT the launch is stopped (SIGTERM) and the trial thrown away."""
        launch = self.series.launch[trial.trial_type]
        command = [sys.executable, "-m", "poulbot.tooling.cli", "launch", launch, "--duration",
                   f"{trial.duration_s:g}", "--output-dir", str(folder)]
        process = subprocess.Popen(command, start_new_session=True)
        try:
            status = process.wait()
        except SeriesInterrupted:
            process.terminate()
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
            raise
        if status != 0:
            raise SeriesError(f"trial {trial.key}: `poulbot launch {launch}` ended with status {status}; fix it and "
                              f"run the series again (done trials are kept)")


def _raise_interrupt(signum, frame) -> None:
    raise SeriesInterrupted(signal.Signals(signum).name)


def _wait(seconds: float) -> None:
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        time.sleep(min(left, 0.1))


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _write_yaml(path: Path, document: dict) -> None:
    import yaml

    path.write_text(yaml.safe_dump(document, sort_keys=False))
