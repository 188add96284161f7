"""`poulbot track BAG`: re-track a recording with the live tracker's configuration (the bag's tracking/config,
or `--settings FILE`), its corrections matched to the live ids; and the corrections of a review applied to a
`poulbot track VIDEO` run's table (`--corrections`). cli.py parses the arguments and calls these."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def retrack_bag(args: argparse.Namespace) -> int:
    from poulbot.bag.writer import BagError
    from poulbot.tooling.progress import Progress
    from poulbot.tracking.retrack import RetrackError, read_corrections, retrack, write_tracks_csv
    from poulbot.tracking.settings_file import SettingsFileError
    from poulbot.tracking.tracker_configuration import TrackerConfigurationError, configuration_from_settings

    try:
        configuration = configuration_from_settings(args.settings) if args.settings else None
        corrections = read_corrections(args.corrections) if args.corrections else []
        progress = Progress(0, "re-tracking", unit="frame", done="re-tracked")
        try:
            result = retrack(args.input, corrections, use_recorded_corrections=args.recorded_corrections,
                             configuration=configuration, all_frames=bool(getattr(args, "all_frames", False)),
                             progress=progress)
        finally:
            progress.close()
    except (RetrackError, BagError, SettingsFileError, TrackerConfigurationError, OSError) as error:
        print(f"poulbot track: {error}", file=sys.stderr)
        return 2
    path = write_tracks_csv(result.frames, args.output or "tracks.csv")
    settings = path.with_name(path.stem + "_tracker_config.yaml")
    tracker = result.configuration
    if tracker is not None:
        tracker.write_params_file(settings, f"The tracker configuration `poulbot track {args.input}` ran with "
                                            f"({result.configuration_source}).\nGive it back with --settings.")
    ids = {t.track_id for frame in result.frames for t in frame.tracks}
    print(f"re-tracked {len(result.frames)} frames with {result.configuration_source}: {len(ids)} tracks; "
          f"{len(result.applied) - len(result.refused)} of {len(result.applied)} corrections applied")
    if result.live_id_agreement is not None:
        renamed = {ours: live for ours, live in result.relabelled.items() if ours != live}
        print(f"ids matched to the live tracks: {100 * result.live_id_agreement:.2f} % of the live chick-frames "
              f"under the same id" + (f" (re-tracked ids renamed: {renamed})" if renamed else ""))
    if result.not_answered:
        print(f"{result.not_answered} foreground frames the live tracker gave no tracks for were not replayed "
              f"(--all-frames replays them)")
    if result.skipped:
        number, reason = result.skipped[0]
        print(f"poulbot track: skipped {len(result.skipped)} unusable frames (the first, frame {number}: {reason})",
              file=sys.stderr)
    for _, reason in result.refused:
        print(f"poulbot track: not applied: {reason}", file=sys.stderr)
    print(f"wrote {path}" + (f", {settings}" if tracker is not None else ""))
    return 1 if result.refused else 0


def check_footage_corrections(args: argparse.Namespace) -> str | None:
    """Before a footage run: the corrections file must read (its entries checked one by one); the problem, else
    None. The table-level checks (known ids, times inside the run) come once the table is written."""
    from poulbot.review.corrections import CorrectionError, read_edits

    if args.recorded_corrections:
        return f"--recorded-corrections applies to a bag; {args.input} is not one"
    if not args.corrections:
        return None
    try:
        read_edits(args.corrections)
    except CorrectionError as error:
        return str(error)
    return None


def after_footage(args: argparse.Namespace, status: int) -> int:
    """After `poulbot track VIDEO -o OUT/`: OUT/run.yaml names the footage by its absolute path (so that
    `poulbot review OUT/` finds it from anywhere), and `--corrections FILE` (a review's corrections.yaml) is
    applied to OUT/tracks.csv into OUT/tracks_corrected.csv. A correction that does not fit the table (an
    unknown id, a time outside the run) is refused naming it, exit code 2, and nothing more is written."""
    from poulbot.review.corrections import CorrectionError, CorrectionLog
    from poulbot.review.tracks import TracksTableError, read_tracks_csv, write_tracks_csv
    from poulbot.tracking.footage_output import RUN_FILE, write_run_file

    if status != 0:
        return status
    out = Path(args.output or f"{Path(args.input).stem}_tracks")
    write_run_file(out / RUN_FILE, args.input, args.fps)
    if not args.corrections:
        return 0
    try:
        log = CorrectionLog(read_tracks_csv(out / "tracks.csv"))
        count = log.load(args.corrections)
    except (CorrectionError, TracksTableError, OSError) as error:
        print(f"poulbot track: {error}", file=sys.stderr)
        return 2
    path = write_tracks_csv(log.corrected, out / "tracks_corrected.csv")
    print(f"applied {count} corrections of {args.corrections}: wrote {path}")
    return 0


def bag_of_run_folder(path: Path) -> Path:
    """The bag of a run folder (`make demo`'s, or any folder holding one bag folder, RUN/bag), else `path`: so that
    `poulbot track RUN/` re-tracks the run's recording."""
    if not path.is_dir() or (path / "metadata.yaml").is_file():
        return path
    bags = [child for child in sorted(path.iterdir()) if child.is_dir() and (child / "metadata.yaml").is_file()]
    return bags[0] if len(bags) == 1 else path
