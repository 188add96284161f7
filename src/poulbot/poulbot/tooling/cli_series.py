"""`poulbot series`: run a test series (a schedule of trials with the animals' records) one trial after another.

    poulbot series check week_51.yaml                 read the file, print the plan (errors: exit 2)
    poulbot series run week_51.yaml [-o runs/week_51] run it; Ctrl-C stops it, the same command resumes it
    poulbot analyze runs/week_51 -o report            the per-animal report

The series file's format is poulbot.series.schedule's (below). Each trial is recorded in its own folder of the
series folder (trial.yaml with its metadata, bag/); the series folder keeps its progress in series_state.json.
Exit status: 0 all trials done, 130 interrupted (resume with the same command), 2 bad input, 1 a trial failed.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _load(path: str):
    from poulbot.series.schedule import Series, SeriesError

    try:
        return Series.load(path)
    except SeriesError as error:
        print(f"poulbot series: {error}", file=sys.stderr)
        return None


def _cmd_check(args: argparse.Namespace) -> int:
    series = _load(args.file)
    if series is None:
        return 2
    print(f"series {series.name} ({series.date.isoformat()}, backend {series.backend}): {len(series.chicks)} chicks, "
          f"{len(series.trials)} trials")
    for trial in series.trials:
        pause = f" after a {trial.pause_before_s:g} s pause" if trial.pause_before_s else ""
        print(f"  {trial.key}: {trial.duration_s:g} s{pause}" + (f", {trial.parameters}" if trial.parameters else ""))
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from poulbot.series.runner import SeriesRunner
    from poulbot.series.schedule import SeriesError

    series = _load(args.file)
    if series is None:
        return 2
    folder = Path(args.output) if args.output else Path("runs") / series.name
    try:
        return SeriesRunner(series, folder, skip_pauses=args.skip_pauses,
                            log=lambda line: print(line, flush=True)).run()
    except SeriesError as error:
        print(f"poulbot series: {error}", file=sys.stderr)
        return 2 if "trials[" in str(error) or "holds series" in str(error) else 1


def add_verbs(verbs) -> None:
    from poulbot.series import schedule

    series = verbs.add_parser("series", help="run a test series: trials one after another, with the animals' "
                              "records; resumable", description=__doc__ + schedule.__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    actions = series.add_subparsers(dest="series_verb", metavar="VERB")
    actions.required = True
    check = actions.add_parser("check", help="read a series file and print its plan")
    check.add_argument("file")
    check.set_defaults(handler=_cmd_check)
    run = actions.add_parser("run", help="run (or resume) a series")
    run.add_argument("file")
    run.add_argument("-o", "--output", default=None, metavar="DIR", help="the series folder (default runs/NAME)")
    run.add_argument("--skip-pauses", action="store_true", help="no pauses between trials (simulations)")
    run.set_defaults(handler=_cmd_run)


def analyze_series_folder(args: argparse.Namespace, model, settings) -> int:
    """`poulbot analyze SERIES_FOLDER`: the per-animal report (poulbot.series.analysis)."""
    from poulbot.analysis.classify import ModelError, train
    from poulbot.analysis.features import FeatureTable, recording_features
    from poulbot.analysis.report import find_recordings
    from poulbot.analysis.trajectories import RecordingError, load_recording
    from poulbot.series.analysis import analyze_series

    if args.train:
        try:
            tables = [recording_features(load_recording(p), settings) for p in find_recordings(args.train)]
            model = train(FeatureTable.concatenate(tables))
        except (RecordingError, ModelError) as error:
            print(f"poulbot analyze: --train: {error}", file=sys.stderr)
            return 2
    report = analyze_series(args.inputs[0], args.output, model, settings)
    for name, why in report.skipped:
        print(f"poulbot analyze: skipped {name}: {why}", file=sys.stderr)
    animals = report.animals
    print(f"series: {len(report.trials)} trials, {0 if animals is None else len(animals)} animals; "
          f"{report.model_note}")
    if animals is not None:
        from poulbot.chicks import CLASS_NAMES

        for animal, code, truth in zip(animals.chick_id, report.predicted, animals.true_class):
            known = f" (known: {CLASS_NAMES[int(truth)]})" if truth else ""
            print(f"  {animal}: {CLASS_NAMES.get(int(code), 'unclassified')}{known}")
    if report.accuracy == report.accuracy:
        print(f"classification: {report.accuracy:.1%} of the animals with a known class")
    for row in report.leadership_rows:
        print(f"  leadership {row['trial_key']} ({row['robot']}): correlation {row['correlation']:.3f}")
    if args.save_model and model is not None:
        print(f"wrote the model to {model.save(args.save_model)}")
    print(f"open {report.index}")
    return 0 if report.trials else 1
