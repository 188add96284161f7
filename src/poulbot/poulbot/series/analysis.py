"""`poulbot analyze SERIES_FOLDER`: a test series' recordings analysed per animal, with every trial's and every
chick's metadata (series, trial, type, repetition, chick id, hatch date, age, stimulus, group) in each CSV.

    REPORT/
      index.html        the animals, their classes (Fig. 7 over the animals), the leadership trials (Fig. 8)
      trials.csv        one row per trial: metadata, duration, tracks, and for a leadership test its measures
      animal_trials.csv one row per chick per individual test: the tracks of the chick merged (the tracker may
                        lose a chick and give it a new id), d_m, v_m, delta_m, time active..., predicted class
      animals.csv       one row per chick: its record, its individual tests pooled (features averaged over
                        them, weighted by tracked time), its class, its leadership trials
      leadership.csv    one row per leadership trial: metadata, correlation, lag (+ who followed which robot
                        when several robots ran)
      fig7_animals.png  d_m against v_m, one point per animal, coloured by class
      fig8_TRIAL.png    per leadership trial

The class comes from a saved model (`--model`), a model fitted on labelled series (`--train`), or else, when the
animals' classes are known (a simulated series), a model fitted on these animals (said so: that is a training
accuracy, not a test).
"""
from __future__ import annotations

import html
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from poulbot.analysis.features import FEATURE_COLUMNS, FeatureSettings, FeatureTable, recording_features
from poulbot.analysis.report import write_rows
from poulbot.analysis.trajectories import Trajectories
from poulbot.chicks import CLASS_CODES, CLASS_CODES_BY_NAME, CLASS_NAMES
from poulbot.series.runner import SERIES_COPY, STATE_FILE, TRIAL_FILE

TRIAL_COLUMNS = ("series", "series_date", "trial", "trial_key", "type", "repetition", "duration_s", "seed")
CHICK_COLUMNS = ("chick_id", "hatch_date", "age_days", "stimulus", "group")


def is_series_folder(path: str | Path) -> bool:
    path = Path(path)
    return path.is_dir() and (path / SERIES_COPY).is_file() and (path / STATE_FILE).is_file()


def merge_tracks(trajectories: Trajectories, animal_id: str) -> Trajectories:
    """All the tracks of a recording as one animal's: at each frame the mean of the tracks seen (one, where the
    tracker lost and re-found it; pieces may overlap by a frame). Its class: the tracks' most common."""
    xy = trajectories.chick_xy
    seen = np.all(np.isfinite(xy), axis=2)
    count = seen.sum(axis=1)
    with np.errstate(invalid="ignore"):
        merged = np.where(seen[..., None], xy, 0.0).sum(axis=1) / count[:, None]
    merged[count == 0] = np.nan
    classes = [trajectories.chick_classes[i] for i in trajectories.chick_ids if i in trajectories.chick_classes]
    known = {animal_id: max(set(classes), key=classes.count)} if classes else {}
    return Trajectories(trajectories.time_s, [animal_id], merged[:, None, :], list(trajectories.robot_ids),
                        trajectories.robot_xy, trajectories.robot_heading, list(trajectories.events), known,
                        trajectories.source, trajectories.corrections_applied)


@dataclass
class TrialRecord:
    folder: Path
    metadata: dict[str, Any]
    trajectories: Trajectories

    @property
    def columns(self) -> dict[str, Any]:
        return {c: self.metadata.get(c, "") for c in TRIAL_COLUMNS}

    def chick(self, chick_id: str) -> dict[str, Any]:
        for record in self.metadata.get("chicks", []):
            if str(record.get("chick_id")) == chick_id:
                return {c: record.get(c, "") for c in CHICK_COLUMNS}
        return {c: "" for c in CHICK_COLUMNS}


@dataclass
class SeriesReport:
    folder: Path
    trials: list[TrialRecord] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    animal_trials: FeatureTable | None = None
    animals: FeatureTable | None = None
    predicted: np.ndarray = field(default_factory=lambda: np.empty(0, int))
    model_note: str = ""
    accuracy: float = float("nan")
    leadership_rows: list[dict] = field(default_factory=list)

    @property
    def index(self) -> Path:
        return self.folder / "index.html"


def load_trials(series_folder: Path, skipped: list) -> list[TrialRecord]:
    """The done trials of a series folder, in their order, with their recordings."""
    import yaml

    from poulbot.analysis.trajectories import RecordingError, load_recording

    state = json.loads((series_folder / STATE_FILE).read_text())
    trials = []
    for key in sorted(state.get("done", {})):
        folder = series_folder / key
        try:
            metadata = yaml.safe_load((folder / TRIAL_FILE).read_text())
            recording = load_recording(folder / "bag")
        except (OSError, yaml.YAMLError, RecordingError) as error:
            skipped.append((key, str(error)))
            continue
        recording.source = key
        trials.append(TrialRecord(folder, metadata, recording))
    return trials


def _animal_trials(trials: list[TrialRecord], settings: FeatureSettings) -> tuple[FeatureTable, list[dict]]:
    """One row per individual test (its chick's tracks merged), and each row's metadata columns."""
    tables, columns = [], []
    for trial in trials:
        if trial.metadata.get("type") != "individual":
            continue
        animal = str(trial.metadata["chicks"][0]["chick_id"])
        merged = merge_tracks(trial.trajectories, animal)
        table = recording_features(merged, settings)
        sim_class = (trial.metadata.get("sim_class") or {}).get(animal, "")
        if sim_class:  # the simulator's truth for this animal
            table.true_class = np.array([CLASS_CODES_BY_NAME[sim_class]])
        tables.append(table)
        columns.append({**trial.columns, **trial.chick(animal), "tracks_merged": len(trial.trajectories.chick_ids)})
    return FeatureTable.concatenate(tables), columns


def pool_animals(table: FeatureTable) -> FeatureTable:
    """One row per chick: its tests' features averaged, weighted by tracked time (its tracked time summed)."""
    ids = list(dict.fromkeys(table.chick_id))
    values: dict[str, list[float]] = {c: [] for c in FEATURE_COLUMNS}
    truth = []
    for animal in ids:
        rows = np.array([i for i, c in enumerate(table.chick_id) if c == animal])
        weight = table.values["tracked_s"][rows]
        for column in FEATURE_COLUMNS:
            v = table.values[column][rows]
            ok = np.isfinite(v) & (weight > 0)
            if column == "tracked_s" or column.endswith("_s"):
                values[column].append(float(np.nansum(v)))
            else:
                values[column].append(float(np.average(v[ok], weights=weight[ok])) if ok.any() else float("nan"))
        known = table.true_class[rows]
        truth.append(int(known[known > 0][0]) if np.any(known > 0) else 0)
    return FeatureTable(["series"] * len(ids), ids, {c: np.array(v) for c, v in values.items()},
                        np.array(truth, dtype=int))


def _classify(report: SeriesReport, model) -> None:
    from poulbot.analysis import classify

    animals = report.animals
    assert animals is not None
    if model is None and np.all(np.isin(animals.true_class, CLASS_CODES)) and len(set(animals.true_class)) >= 2:
        model = classify.train(animals)
        report.model_note = ("classifier fitted on these animals' known (simulated) classes: the accuracy is a "
                             "training accuracy; give --model or --train for a test")
    elif model is not None:
        trained = model.trained_on
        report.model_note = (f"classifier trained on {len(trained)} other recordings ({Path(trained[0]).parent})"
                             if trained else "classifier: the given model")
    else:
        report.model_note = "no classifier (give --model or --train): the classes shown are the known ones"
    if model is None:
        report.predicted = animals.true_class.copy()
        return
    report.predicted = classify.predict(model, animals)
    if np.any(np.isin(animals.true_class, CLASS_CODES)):
        report.accuracy = classify.score(animals.true_class, report.predicted).accuracy
    model.save(report.folder / "model.json")


def _leadership(report: SeriesReport) -> None:
    from poulbot.analysis.leadership import leadership, plot_diagonal

    for trial in report.trials:
        if trial.metadata.get("type") != "leadership":
            continue
        traj = trial.trajectories
        for index, robot in enumerate(traj.robot_ids or ["robot"]):
            lead = leadership(traj, robot_index=index)
            name = trial.metadata.get("trial_key", trial.folder.name)
            suffix = f"_{robot}" if len(traj.robot_ids) > 1 else ""
            plot_diagonal(lead, report.folder / f"fig8_{name}{suffix}.png", title=f"{name}{suffix}: {lead.headline()}")
            chicks = [str(c.get("chick_id")) for c in trial.metadata.get("chicks", [])]
            report.leadership_rows.append({
                **trial.columns, "chick_ids": " ".join(chicks),
                "groups": " ".join(sorted({str(c.get("group", "")) for c in trial.metadata.get("chicks", [])})),
                "robot": robot, "tracks": len(traj.chick_ids), "correlation": lead.correlation,
                "following_lag_s": lead.lag_s, "why_no_correlation": lead.no_correlation_why})


def analyze_series(series_folder: str | Path, folder: str | Path, model=None,
                   settings: FeatureSettings | None = None) -> SeriesReport:
    """The per-animal report of a series folder (written by `poulbot series run`) into `folder`."""
    from poulbot.analysis import classify

    settings = settings or FeatureSettings()
    report = SeriesReport(Path(folder))
    report.folder.mkdir(parents=True, exist_ok=True)
    report.trials = load_trials(Path(series_folder), report.skipped)
    per_trial, columns = _animal_trials(report.trials, settings)
    report.animal_trials = per_trial
    report.animals = pool_animals(per_trial)
    if len(report.animals):
        _classify(report, model)
        classify.scatter_plot(report.animals, report.predicted, report.folder / "fig7_animals.png",
                              title="individual tests, one point per animal (Fig. 7)")
    _leadership(report)
    _write_tables(report, columns)
    report.index.write_text(_html(report))
    return report


def _write_tables(report: SeriesReport, columns: list[dict]) -> None:
    assert report.animal_trials is not None and report.animals is not None
    animal_rows = {r["chick_id"]: r for r in (columns[i] for i in range(len(columns)))}
    predicted = {c: CLASS_NAMES.get(int(p), "") for c, p in zip(report.animals.chick_id, report.predicted)}
    trial_rows = [{**meta, **{k: v for k, v in row.items() if k not in ("recording", "chick_id")},
                   "predicted_class_of_animal": predicted.get(row["chick_id"], "")}
                  for meta, row in zip(columns, report.animal_trials.rows())]
    write_rows(report.folder / "animal_trials.csv", trial_rows)
    led: dict[str, list[str]] = {}
    for row in report.leadership_rows:
        for chick in row["chick_ids"].split():
            led.setdefault(chick, []).append(str(row["trial"]))
    chick_columns = {c: animal_rows[c] for c in animal_rows}
    rows = []
    for row, animal in zip(report.animals.rows(), report.animals.chick_id):
        record = {k: chick_columns[animal].get(k, "") for k in ("series", "series_date", *CHICK_COLUMNS)}
        rows.append({**record, "individual_tests": sum(c == animal for c in report.animal_trials.chick_id),
                     **{k: v for k, v in row.items() if k not in ("recording", "chick_id")},
                     "predicted_class": predicted.get(animal, ""), "leadership_trials": " ".join(led.get(animal, []))})
    write_rows(report.folder / "animals.csv", rows)
    write_rows(report.folder / "trials.csv", [
        {**t.columns, "chick_ids": " ".join(str(c.get("chick_id")) for c in t.metadata.get("chicks", [])),
         "groups": " ".join(sorted({str(c.get("group", "")) for c in t.metadata.get("chicks", [])})),
         "tracks": len(t.trajectories.chick_ids), "recorded_s": t.trajectories.duration_s} for t in report.trials])
    if report.leadership_rows:
        write_rows(report.folder / "leadership.csv", report.leadership_rows)


def _html(report: SeriesReport) -> str:
    e = html.escape
    lines = ["<!doctype html><meta charset='utf-8'><title>series report</title>",
             "<style>body{font-family:sans-serif;margin:2em}td,th{padding:2px 8px;border-bottom:1px solid #ddd}"
             "</style>", f"<h1>Test series: {len(report.trials)} trials</h1>"]
    if report.skipped:
        lines.append("<h2>Skipped</h2><ul>" + "".join(f"<li>{e(k)}: {e(w)}</li>" for k, w in report.skipped) + "</ul>")
    if report.animals is not None and len(report.animals):
        accuracy = "" if not np.isfinite(report.accuracy) else f" — {report.accuracy:.0%} of the known classes"
        lines += [f"<h2>Animals ({len(report.animals)})</h2><p>{e(report.model_note)}{accuracy}</p>",
                  "<img src='fig7_animals.png'>", "<p>Every number: animals.csv, animal_trials.csv.</p>"]
    for row in report.leadership_rows:
        name = row["trial_key"] + (f"_{row['robot']}" if row["robot"] != "robot" and
                                   sum(r["trial_key"] == row["trial_key"] for r in report.leadership_rows) > 1 else "")
        lines.append(f"<h3>{e(str(name))}: chicks {e(row['chick_ids'])}, correlation {row['correlation']:.3f}</h3>"
                     f"<img src='fig8_{e(str(name))}.png' width=640>")
    return "\n".join(lines)
