"""`poulbot analyze`: recordings -> behavioural measures, classification and leadership plots, as a report.

    poulbot analyze trial_03 -o report                    one recording (bag folder, .csv or .parquet)
    poulbot analyze recordings/ -o report                 every recording in a folder
    poulbot analyze series2/ series3/ --train series1/ --save-model lda.json -o report
                                                          fit Fisher's discriminant on series1's known classes,
                                                          classify and score series 2 and 3
    poulbot analyze new_chicks/ --model lda.json -o report   classify with a saved model
    poulbot analyze --simulate-series 3 -o sim_series     write simulated individual-test series (CSV) to try it
    poulbot analyze runs/week_51 -o report                a `poulbot series run` folder: the report per animal

Open report/index.html. A recording that cannot be read is named in the report and skipped; the exit status is
non-zero only when nothing could be analysed.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def _simulate(args: argparse.Namespace) -> int:
    from poulbot.sim.recordings import individual_series
    from poulbot.tooling.progress import Progress

    out = Path(args.output)
    progress = Progress(args.simulate_series * args.chicks, "simulating", unit="test", done="simulated",
                        stream=None if not args.quiet else open(os.devnull, "w"))
    try:
        for seed in range(1, args.simulate_series + 1):
            for trajectories in individual_series(seed, args.chicks, args.duration):
                trajectories.write_csv(out / f"series{seed}" / f"{trajectories.source}.csv")
                progress.update()
            print(f"wrote {out / f'series{seed}'} ({args.chicks} individual tests)")
    finally:
        progress.close()
    return 0


def _cmd_analyze(args: argparse.Namespace) -> int:
    from poulbot.analysis.batch import BatchError
    from poulbot.analysis.classify import LdaModel, ModelError
    from poulbot.analysis.features import FeatureSettings
    from poulbot.analysis.report import analyze

    if args.simulate_series:
        return _simulate(args)
    if not args.inputs:
        print("poulbot analyze: give recordings or folders of recordings (or --simulate-series N)", file=sys.stderr)
        return 2
    try:
        model = LdaModel.load(args.model) if args.model else None
        settings = FeatureSettings(args.active_speed, args.min_active, args.near_wall)
    except (ModelError, ValueError) as error:
        print(f"poulbot analyze: {error}", file=sys.stderr)
        return 2
    from poulbot.series.analysis import is_series_folder

    if len(args.inputs) == 1 and is_series_folder(args.inputs[0]):  # `poulbot series run`'s folder: per animal
        from poulbot.tooling.cli_series import analyze_series_folder

        return analyze_series_folder(args, model, settings)
    try:
        report = analyze(args.inputs, args.output, model=model, train_inputs=args.train or [], settings=settings,
                         kind=args.kind, retrack=args.retrack, show_progress=not args.quiet, jobs=args.jobs,
                         scheduler=args.dask_scheduler)
    except BatchError as error:
        print(f"poulbot analyze: {error}", file=sys.stderr)
        return 2
    for name, why in report.skipped:
        print(f"poulbot analyze: skipped {name}: {why}", file=sys.stderr)
    if args.save_model and report.model is not None:
        print(f"wrote the model to {report.model.save(args.save_model)}")
    if report.scores is not None:
        print(f"classification: {report.scores.accuracy:.1%} correct on {report.scores.count} chicks")
        print(report.scores.confusion_text())
    for result in report.results:
        if result.leadership is not None:
            lead = result.leadership
            print(f"{result.name}: {lead.headline()}")
    print(f"analysed {len(report.results)} recording(s), skipped {len(report.skipped)}: open {report.index}")
    return 0 if report.results else 1


def add_verbs(verbs) -> None:
    from poulbot.analysis.features import FeatureSettings

    defaults = FeatureSettings()
    parser = verbs.add_parser("analyze", help="turn recordings into behavioural measures, classification and "
                              "leadership plots (an HTML report)", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("inputs", nargs="*", help="recordings (bag folders, .csv, .parquet) or folders of them")
    parser.add_argument("-o", "--output", default="analysis_report", help="report folder to write")
    parser.add_argument("--train", action="append", metavar="PATH",
                        help="individual-test recordings with known classes to fit the classifier on (repeatable)")
    parser.add_argument("--model", help="a saved classifier (JSON) to classify with")
    parser.add_argument("--save-model", metavar="FILE", help="also write the classifier used to FILE")
    parser.add_argument("--kind", choices=("auto", "individual", "group"), default="auto",
                        help="what the recordings are (auto: from their experiment events)")
    parser.add_argument("--retrack", action="store_true",
                        help="re-track bags from vision/foreground instead of using their tracking/chicks")
    parser.add_argument("--active-speed", type=float, default=defaults.active_speed_mps, metavar="M/S",
                        help=f"speed above which a chick is active (default {defaults.active_speed_mps})")
    parser.add_argument("--min-active", type=float, default=defaults.min_active_s, metavar="S",
                        help=f"shortest activity bout counted (default {defaults.min_active_s} s)")
    parser.add_argument("--near-wall", type=float, default=defaults.near_wall_m, metavar="M",
                        help=f"distance to a wall under which a chick is near it (default {defaults.near_wall_m})")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--jobs", type=int, default=1, metavar="N",
                        help="analyse N recordings at once on this machine's cores (0: all cores; default 1)")
    parser.add_argument("--dask-scheduler", metavar="ADDRESS",
                        help="analyse on a Dask cluster, e.g. tcp://labserver:8786 (needs `distributed`; the report "
                             "folder and recordings on a file system its workers share)")
    parser.add_argument("--simulate-series", type=int, default=0, metavar="N",
                        help="instead: write N simulated individual-test series as CSV into the output folder")
    parser.add_argument("--chicks", type=int, default=20, help="chicks per simulated series (default 20)")
    parser.add_argument("--duration", type=float, default=45.0, help="seconds per simulated test (default 45)")
    parser.set_defaults(handler=_cmd_analyze)
