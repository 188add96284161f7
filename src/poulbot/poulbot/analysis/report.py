"""The analysis report of one recording or a folder of them: an index.html a biologist opens in a browser, the
plots as PNG, and every number as CSV and JSON beside it.

    report/
      index.html                  what was analysed, what was skipped and why, the figures, the scores
      summary.json                every number of the page
      features.csv                one row per chick of the individual-test recordings (+ predicted class)
      classification.json         accuracy and confusion matrix (when the chicks' classes are known), the model
      model.json                  the model used (trained here, or the one given)
      fig7_dm_vm.png              d_m against v_m (the paper's Fig. 7)
      recordings/NAME/            per recording: trajectories.csv / .parquet (+ events), features.csv, and for a
                                  group test fig8_diagonal.png, leadership.csv (the series), episodes.csv,
                                  leadership.json

A recording is a group test when its events name the leadership experiment or show the behaviour waiting,
fetching or leading; otherwise an individual test (or say which with `kind`). A recording that cannot be read is
named in the report and skipped.
"""
from __future__ import annotations

import csv
import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from poulbot.analysis import classify
from poulbot.analysis.features import FeatureSettings, FeatureTable, recording_features
from poulbot.analysis.leadership import Leadership, leadership, plot_diagonal
from poulbot.analysis.trajectories import RecordingError, Trajectories, load_recording
from poulbot.chicks import CLASS_CODES, CLASS_NAMES

GROUP_STATES = {"waiting", "fetching", "leading"}
MIN_TRACKED_S = 1.0  # a track shorter than this is a flicker, not a chick


@dataclass
class RecordingResult:
    name: str
    path: str
    kind: str
    chicks: int
    duration_s: float
    corrections_applied: int
    features: FeatureTable
    leadership: Leadership | None = None
    following: list[dict] = field(default_factory=list)  # several robots: who followed whom (analysis.following)


@dataclass
class Report:
    folder: Path
    results: list[RecordingResult] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)   # (recording, why)
    scores: classify.Scores | None = None
    model: classify.LdaModel | None = None
    summary: dict = field(default_factory=dict)
    chicks: FeatureTable | None = None          # the individual tests' chicks, and their predicted classes
    predicted: np.ndarray | None = None

    @property
    def index(self) -> Path:
        return self.folder / "index.html"


def find_recordings(inputs: Sequence[str | Path]) -> list[Path]:
    """Each input as is when it is a recording (a bag folder, a .csv, a .parquet), else the recordings inside
    it (one level down, and the bags two levels down); events side tables are not recordings."""
    found: list[Path] = []
    for item in map(Path, inputs):
        if item.is_dir() and not _is_bag_folder(item):
            # A run folder (`poulbot launch`, `make demo`: its bag in bag/) gives its bags; in a folder of
            # recordings every folder is one, so that one that is not a bag is named as skipped, not lost.
            run_folder = _is_bag_folder(item / "bag")
            for child in sorted(item.iterdir()):
                if (child.is_dir() and (not run_folder or _is_bag_folder(child))) or _is_table_of_tracks(child):
                    found.append(child)
        else:
            found.append(item)
    return found


def _is_bag_folder(path: Path) -> bool:
    return (path / "metadata.yaml").exists() or any(path.glob("*.mcap"))


def _is_table_of_tracks(path: Path) -> bool:
    """A .csv or .parquet in a folder of recordings, except a run folder's logs beside its bag (`poulbot launch`'s
    group.csv and behavior_trace.csv hold the group's statistics and the behaviour's trace, computed from what
    the bag holds). Any other table is taken, so that one that cannot be read is named as skipped, not lost."""
    if path.suffix not in (".csv", ".parquet") or ".events." in path.name or not path.is_file():
        return False
    return path.suffix == ".parquet" or not _is_run_log(path)


def _is_run_log(path: Path) -> bool:
    from poulbot.analysis.trajectories import LONG_COLUMNS

    with path.open(errors="replace") as handle:
        header = set(handle.readline().strip().split(","))
    if {"time_s", "track_id", "x_m", "y_m"} <= header or set(LONG_COLUMNS[:5]) <= header:
        return False  # tracks, even with extra columns
    return {"centre_x_m", "dispersion_m"} <= header or {"time_s", "robot_x_m", "robot_y_m"} <= header


def recording_kind(trajectories: Trajectories) -> str:
    if "leadership" in trajectories.experiment_name():
        return "group"
    states = {e.data.get("to") for e in trajectories.events if e.kind == "behavior_change"}
    return "group" if states & GROUP_STATES else "individual"


def _unique_name(path: Path, taken: set[str]) -> str:
    base = (path.name if path.is_dir() else path.stem) or "recording"
    name, index = base, 2
    while name in taken:
        name, index = f"{base}_{index}", index + 1
    taken.add(name)
    return name


def _clean(value):
    """JSON-safe: NaN and infinities as null, numpy scalars as Python numbers."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def _write_json(path: Path, document) -> Path:
    path.write_text(json.dumps(_clean(document), indent=1, sort_keys=True) + "\n")
    return path


def write_rows(path: Path, rows: list[dict], header: list[str] | None = None) -> Path:
    """A CSV of `rows` (floats to 6 significant digits); `header` defaults to every key, in first-seen order."""
    if header is None:
        header = list(dict.fromkeys(k for row in rows for k in row))
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=header)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    return path


def _load_labelled(paths, settings: FeatureSettings, skipped: list, progress) -> FeatureTable:
    tables = []
    for path in find_recordings(paths):
        try:
            tables.append(recording_features(load_recording(path), settings, min_tracked_s=MIN_TRACKED_S))
        except RecordingError as error:
            skipped.append((f"{path} (training)", str(error).removeprefix(f"{path}: ")))
        progress(1)
    return FeatureTable.concatenate(tables)


def analyze(inputs: list[str | Path], folder: str | Path, model: classify.LdaModel | None = None,
            train_inputs: Sequence[str | Path] = (), settings: FeatureSettings | None = None, kind: str = "auto",
            retrack: bool = False, show_progress: bool = False, jobs: int = 1, scheduler: str | None = None) -> Report:
    """Analyse every recording of `inputs` into the report folder. `train_inputs`: individual-test recordings
    with known classes to fit the classifier on (else `model`, else no classification). `jobs`: worker processes
    (0: all cores), `scheduler`: a Dask scheduler's address (poulbot.analysis.batch); the report is the same."""
    from tqdm import tqdm

    from poulbot.analysis.batch import RecordingJob, check_jobs, run_jobs

    if kind not in ("auto", "individual", "group"):
        raise ValueError(f"kind {kind!r}: choose auto, individual or group")
    settings = settings or FeatureSettings()
    check_jobs(jobs)
    report = Report(Path(folder))
    report.folder.mkdir(parents=True, exist_ok=True)
    own = report.folder.resolve()
    recordings = [r for r in find_recordings(inputs) if r.resolve() != own]  # a report written among its inputs
    training = find_recordings(train_inputs) if train_inputs else []
    bar = tqdm(total=len(recordings) + len(training), unit="recording", disable=not show_progress,
               desc="poulbot analyze")
    if training:
        bar.set_postfix_str("training")
        labelled = _load_labelled(training, settings, report.skipped, bar.update)
        try:
            model = classify.train(labelled)
        except classify.ModelError as error:
            report.skipped.append(("training", str(error)))
    taken: set[str] = set()
    work = [RecordingJob(path, _unique_name(path, taken), report.folder, settings, kind, retrack)
            for path in recordings]
    for outcome in run_jobs(work, jobs, scheduler, bar.update, show_progress):
        if outcome.result is None:
            report.skipped.append((str(outcome.path), outcome.skipped))
        else:
            report.results.append(outcome.result)
    bar.close()
    report.model = model
    _classification(report, settings)
    report.summary = _summary(report, settings)
    _write_json(report.folder / "summary.json", report.summary)
    report.index.write_text(_html(report))
    return report


def _analyse_one(trajectories: Trajectories, path: Path, name: str, folder: Path, settings: FeatureSettings,
                 kind: str) -> RecordingResult:
    out = folder / "recordings" / name
    out.mkdir(parents=True, exist_ok=True)
    trajectories.write_csv(out / "trajectories.csv")
    trajectories.write_parquet(out / "trajectories.parquet")
    table = recording_features(trajectories, settings, min_tracked_s=MIN_TRACKED_S)
    table.recording = [name] * len(table)
    table.write_csv(out / "features.csv")
    result = RecordingResult(name, str(path), recording_kind(trajectories) if kind == "auto" else kind,
                             len(table), trajectories.duration_s, trajectories.corrections_applied, table)
    if result.kind == "group":
        lead = leadership(trajectories)
        result.leadership = lead
        plot_diagonal(lead, out / "fig8_diagonal.png", title=f"{name}: {lead.headline()}")
        write_rows(out / "leadership.csv",
                    [{"time_s": float(t), "robot_diagonal_m": float(r), "group_diagonal_m": float(g),
                      "dispersion_m": float(d), "robot_group_distance_m": float(q)}
                     for t, r, g, d, q in zip(lead.time_s, lead.robot_diagonal_m, lead.group_diagonal_m,
                                              lead.dispersion_m, lead.robot_group_distance_m)],
                    ["time_s", "robot_diagonal_m", "group_diagonal_m", "dispersion_m", "robot_group_distance_m"])
        write_rows(out / "episodes.csv", lead.episodes_rows(), ["state", "start_s", "end_s", "duration_s"])
        _write_json(out / "leadership.json", {**lead.summary(), "cross_correlation": {
            "lags_s": lead.lags_s.tolist(), "correlation": lead.correlations.tolist()}})
    if len(trajectories.robot_ids) > 1:  # several robots: which one each chick followed
        from poulbot.analysis.following import COLUMNS, following_table

        result.following = following_table(trajectories)
        write_rows(out / "who_follows_whom.csv", result.following, list(COLUMNS))
    return result


def _classification(report: Report, settings: FeatureSettings) -> None:
    individual = FeatureTable.concatenate([r.features for r in report.results if r.kind == "individual"])
    predicted = np.zeros(len(individual), dtype=int)
    if report.model is not None and len(individual):
        predicted = classify.predict(report.model, individual)
        report.model.save(report.folder / "model.json")
        if np.any(np.isin(individual.true_class, CLASS_CODES)):
            report.scores = classify.score(individual.true_class, predicted)
        _write_json(report.folder / "classification.json", {
            "scores": report.scores.as_dict() if report.scores else None,
            "model": json.loads((report.folder / "model.json").read_text())})
    report.chicks, report.predicted = individual, predicted
    if len(individual):
        individual.write_csv(report.folder / "features.csv",
                             {"predicted_class": [CLASS_NAMES.get(int(c), "") for c in predicted]})
        shown = predicted if report.model is not None else individual.true_class
        classify.scatter_plot(individual, shown, report.folder / "fig7_dm_vm.png",
                              title="" if report.model is not None else "individual test: known classes "
                              "(no classifier given)")


def _summary(report: Report, settings: FeatureSettings) -> dict:
    return {
        "settings": settings.__dict__,
        "recordings": [{"name": r.name, "path": r.path, "kind": r.kind, "chicks": r.chicks,
                        "duration_s": r.duration_s, "corrections_applied": r.corrections_applied,
                        "chick_features": r.features.rows(),
                        "leadership": r.leadership.summary() if r.leadership else None} for r in report.results],
        "skipped": [{"recording": name, "reason": why} for name, why in report.skipped],
        "classification": report.scores.as_dict() if report.scores else None,
        "model_trained_on": report.model.trained_on if report.model else None,
    }


def _fmt(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:.{digits}f}" if isinstance(value, float) else html.escape(str(value))


def _chick_table(report: Report, limit: int = 300) -> str:
    table, predicted = report.chicks, report.predicted
    if table is None or predicted is None or not len(table):  # both set together
        return ""
    v = table.values
    rows = ["<table><tr><th>recording</th><th>chick</th><th>d_m (m)</th><th>v_m (m/s)</th><th>&delta;_m (rad)</th>"
            "<th>active (s)</th><th>near walls (s)</th><th>wall distance (m)</th><th>known class</th>"
            "<th>predicted</th></tr>"]
    for i in range(min(len(table), limit)):
        known, guess = CLASS_NAMES.get(int(table.true_class[i]), ""), CLASS_NAMES.get(int(predicted[i]), "")
        flag = " class='bad'" if known and guess and known != guess else ""
        rows.append(f"<tr{flag}><td class='l'>{html.escape(table.recording[i])}</td>"
                    f"<td>{html.escape(table.chick_id[i])}"
                    f"</td><td>{_fmt(v['d_m'][i])}</td><td>{_fmt(v['v_m'][i])}</td><td>{_fmt(v['delta_m_rad'][i], 2)}"
                    f"</td><td>{_fmt(v['time_active_s'][i], 1)}</td><td>{_fmt(v['time_near_walls_s'][i], 1)}</td>"
                    f"<td>{_fmt(v['mean_wall_distance_m'][i])}</td><td class='l'>{known}</td>"
                    f"<td class='l'>{guess}</td></tr>")
    rows.append("</table>")
    if len(table) > limit:
        rows.append(f"<p>... {len(table) - limit} more chicks in <a href='features.csv'>features.csv</a>.</p>")
    return "\n".join(rows)


def _html(report: Report) -> str:
    """The report's index page: what was analysed and skipped, then the individual and the group tests."""
    parts = _html_head(report) + _html_recordings(report)
    if any(r.kind == "individual" for r in report.results):
        parts += _html_individual(report)
    for r in report.results:
        if r.leadership is not None:
            parts += _html_group_test(r)
    parts.append("</body></html>\n")
    return "\n".join(parts)


def _html_head(report: Report) -> list[str]:
    """Page head and style, the counts, and the skipped recordings with why."""
    e = html.escape
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>PoulBot analysis</title><style>",
             "body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}"
             "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:3px 8px;"
             "text-align:right}th{background:#eee}td.l{text-align:left}.bad{color:#b00}img{max-width:100%}",
             "</style></head><body><h1>PoulBot analysis</h1>",
             f"<p>{len(report.results)} recording(s) analysed, {len(report.skipped)} skipped. Every number on this "
             "page is in <a href='summary.json'>summary.json</a>; per-recording tables are under "
             "<a href='recordings/'>recordings/</a>.</p>"]
    if report.skipped:
        parts.append("<h2 class='bad'>Skipped</h2><ul>")
        parts += [f"<li class='bad'><b>{e(name)}</b>: {e(why)}</li>" for name, why in report.skipped]
        parts.append("</ul>")
    return parts


def _html_recordings(report: Report) -> list[str]:
    """The table of the analysed recordings, with links to their files."""
    e = html.escape
    parts = ["<h2>Recordings</h2><table><tr><th>name</th><th>kind</th><th>chicks</th><th>duration (s)</th>"
             "<th>corrections applied</th><th>files</th></tr>"]
    for r in report.results:
        parts.append(f"<tr><td class='l'>{e(r.name)}</td><td class='l'>{r.kind}</td><td>{r.chicks}</td>"
                     f"<td>{r.duration_s:.1f}</td><td>{r.corrections_applied}</td><td class='l'>"
                     f"<a href='recordings/{e(r.name)}/trajectories.csv'>trajectories.csv</a> "
                     f"<a href='recordings/{e(r.name)}/trajectories.parquet'>.parquet</a> "
                     f"<a href='recordings/{e(r.name)}/features.csv'>features.csv</a></td></tr>")
    parts.append("</table>")
    return parts


def _html_individual(report: Report) -> list[str]:
    """The individual test: feature settings, the classifier and its confusion table, Fig. 7, the chicks."""
    e, settings = html.escape, report.summary["settings"]
    parts = ["<h2>Individual test</h2><p>Per-chick features (time active above "
             f"{settings['active_speed_mps']} m/s for at least {settings['min_active_s']} s; near walls = within "
             f"{settings['near_wall_m']} m): <a href='features.csv'>features.csv</a>.</p>"]
    if report.model is not None:
        parts.append(f"<p>Fisher's linear discriminant on (d_m, v_m, &delta;_m), trained on "
                     f"{e(', '.join(report.model.trained_on[:5]))}"
                     f"{' ...' if len(report.model.trained_on) > 5 else ''}"
                     f" (training accuracy {report.model.training_accuracy:.1%}); "
                     "<a href='model.json'>model.json</a>.</p>")
    if report.scores is not None:
        s = report.scores
        parts.append(f"<p><b>Accuracy {s.accuracy:.1%}</b> on {s.count} chicks of known class.</p>"
                     "<table><tr><th>true \\ predicted</th>"
                     + "".join(f"<th>{CLASS_NAMES[c]}</th>" for c in CLASS_CODES) + "</tr>")
        for code, row in zip(CLASS_CODES, s.confusion):
            parts.append(f"<tr><th>{CLASS_NAMES[code]}</th>" + "".join(f"<td>{int(v)}</td>" for v in row)
                         + "</tr>")
        parts.append("</table>")
    parts.append("<img src='fig7_dm_vm.png' alt='d_m against v_m'>")
    parts.append(_chick_table(report))
    return parts


def _html_group_test(r: RecordingResult) -> list[str]:
    """One group test: Fig. 8 and the leadership numbers (correlation, lag, dispersion, episodes)."""
    if r.leadership is None:  # not a group test
        return []
    e, s = html.escape, r.leadership.summary()
    parts = [f"<h2>Group test: {e(r.name)}</h2><img src='recordings/{e(r.name)}/fig8_diagonal.png' "
             "alt='positions on the A-B diagonal'><table>"
             f"<tr><th class='l'>correlation robot / group centre on the diagonal (zero lag)</th>"
             f"<td>{_fmt(s['correlation_zero_lag'])}"
             f"{' (' + e(s['no_correlation_why']) + ')' if s['no_correlation_why'] else ''}</td></tr>"
             f"<tr><th class='l'>following lag (group behind robot, s)</th><td>{_fmt(s['following_lag_s'], 1)}"
             f"</td></tr><tr><th class='l'>velocity correlation at that lag</th>"
             f"<td>{_fmt(s['velocity_correlation_at_lag'])}</td></tr>"
             f"<tr><th class='l'>group dispersion mean / max (m)</th><td>{_fmt(s['dispersion_mean_m'])} / "
             f"{_fmt(s['dispersion_max_m'])}</td></tr><tr><th class='l'>mean robot-group distance (m)</th>"
             f"<td>{_fmt(s['robot_group_distance_mean_m'])}</td></tr>"]
    for state, entry in sorted(s["episodes"].items()):
        parts.append(f"<tr><th class='l'>{e(state)}: episodes, total time (s)</th><td>{entry['count']}, "
                     f"{entry['total_s']:.1f}</td></tr>")
    parts.append(f"</table><p><a href='recordings/{e(r.name)}/leadership.csv'>series</a>, "
                 f"<a href='recordings/{e(r.name)}/episodes.csv'>episodes</a>, "
                 f"<a href='recordings/{e(r.name)}/leadership.json'>numbers</a></p>")
    from poulbot.analysis.following import html_table

    return parts + html_table(r.following, r.name)
