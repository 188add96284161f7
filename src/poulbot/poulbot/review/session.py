"""One review: a source, its corrections (loaded from the run folder's corrections.yaml when there is one, saved
there after every change), the tracks with the corrections applied, and the moments to check on them.

Applying the corrections to a footage run rewrites its tracks table (tracks_corrected.csv beside tracks.csv,
which is kept): `poulbot track VIDEO` takes no corrections, and the table is exact for swap, delete, split and
join (a move fixes the one frame; re-tracking a bag with the file also follows the animal from there)."""
from __future__ import annotations

import threading
from pathlib import Path

import numpy as np

from poulbot.review.corrections import (
    TRACKER_ACTIONS,
    CorrectionError,
    CorrectionLog,
    Edit,
    as_dict,
    edit_from_mapping,
    in_time_order,
)
from poulbot.review.moments import find_moments
from poulbot.review.source import ReviewSource
from poulbot.review.tracks import write_tracks_csv

CORRECTIONS_FILE = "corrections.yaml"
CORRECTED_TRACKS_FILE = "tracks_corrected.csv"
HEADER = """Corrections made in `poulbot review {folder}`: from_s in the recording's time (the tracks' time_s),
track ids as the tracks show them, x_m/y_m in the tracker's floor unit ({unit}).
corrections: the re-tracker's (`poulbot track BAG --corrections FILE`); table_corrections: split and join,
applied to the tracks table only. Each with who made it, when (UTC) and why."""


class ReviewSession:
    def __init__(self, source: ReviewSource):
        self.source = source
        self.lock = threading.Lock()
        self.log = CorrectionLog(source.table)
        self.corrections_path = source.run_folder / CORRECTIONS_FILE
        if self.corrections_path.is_file():
            self.log.load(self.corrections_path)
        self._moments: list[dict] | None = None

    # -- reading -----------------------------------------------------------------------------------------------
    def info(self) -> dict:
        s, footage = self.source, self.source.footage
        return {"run_folder": str(s.run_folder), "source": str(footage.path), "frames": footage.frame_count,
                "fps": footage.fps, "width_px": footage.width_px,
                "height_px": footage.height_px, "unit": s.unit, "body_length": s.body_length,
                "start_s": self.log.start_s, "end_s": self.log.end_s,
                "corrections_file": str(self.corrections_path), "left_out": s.left_out,
                "bag": None if s.bag is None else str(s.bag)}

    def tracks(self) -> dict:
        """Per frame number, its tracks as the corrections leave them: [id, x_px, y_px, status]."""
        table = self.log.corrected
        frames: dict[str, list] = {}
        for f, i, x, y, status in zip(table.frame, table.track_id, table.x_px, table.y_px, table.status):
            frames.setdefault(str(int(f)), []).append([int(i), round(float(x), 2), round(float(y), 2), str(status)])
        times = {str(f): t for f, t in table.frame_times().items()}
        return {"frames": frames, "ids": table.ids(), "times": times}

    def moments(self) -> list[dict]:
        if self._moments is None:
            self._moments = [m.as_dict() for m in find_moments(self.log.corrected, self.source.body_length,
                                                               robots=self.source.robots)]
        return self._moments

    def corrections(self) -> list[dict]:
        times = self.source.table.frame_times()
        frames, stamps = np.array(list(times), dtype=int), np.array(list(times.values()))
        return [dict(as_dict(e), description=e.describe(), frame=int(frames[np.argmin(np.abs(stamps - e.from_s))]))
                for e in self.log.edits]

    # -- changing ----------------------------------------------------------------------------------------------
    def add(self, request: dict) -> Edit:
        """A correction from the page: `frame` (or `from_s`), action, ids, for a move the pixel x_px, y_px."""
        entry = dict(request, when="")  # the time it is made, set here (not taken from the page)
        if "from_s" not in entry and "frame" in entry:
            try:
                entry["from_s"] = self.source.frame_time_s(int(entry["frame"]))
            except (TypeError, ValueError):
                raise CorrectionError(f"frame {entry['frame']!r} is not a frame number") from None
        edit = edit_from_mapping(entry, "correction")
        if edit.action == "move" and not np.isfinite([edit.x_m, edit.y_m]).all():
            edit.x_m, edit.y_m = self.source.floor_position(edit.x_px, edit.y_px)
        self.log.add(edit)
        self._changed()
        return edit

    def undo(self) -> Edit:
        edit = self.log.undo()
        self._changed()
        return edit

    def redo(self) -> Edit:
        edit = self.log.redo()
        self._changed()
        return edit

    def _changed(self) -> None:
        self._moments = None
        unit = ("metres" if self.source.unit == "m" else "the pixel camera's: x = column + 0.5, y = image height - "
                                                         "row - 0.5")
        self.log.save(self.corrections_path, HEADER.format(folder=self.source.run_folder, unit=unit))

    def apply(self) -> dict:
        """Write the corrected tracks table; what was written."""
        path = write_tracks_csv(self.log.corrected, self.source.run_folder / CORRECTED_TRACKS_FILE)
        table = self.log.corrected
        return {"tracks_csv": str(path), "rows": len(table), "ids": table.ids(), "corrections": len(self.log.edits),
                "corrections_file": str(self.corrections_path)}

    def report(self) -> dict:
        """Run `poulbot analyze` on the corrected tracks (RUN_FOLDER/report/index.html); what it wrote. The
        analysis is in metres: a table without them (footage tracked without a calibration) is refused."""
        from poulbot.analysis.report import analyze

        table = self.log.corrected
        if not table.calibrated:
            raise CorrectionError("the analysis needs positions in metres: track the footage with --calibration "
                                  "FILE (`poulbot track VIDEO --calibration camera.yaml -o OUT/`), then review OUT/")
        path = write_analysis_table(table, self.source.run_folder / ANALYSIS_TRACKS_FILE)
        report = analyze([path], self.source.run_folder / REPORT_FOLDER)
        return {"index": str(report.index),
                "recordings": len(report.results), "skipped": [f"{name}: {why}" for name, why in report.skipped],
                "corrections": len(self.log.edits), "tracks_csv": str(path)}

    def retrack(self) -> dict:
        """Re-track a bag's review with its corrections (the live tracker's recorded configuration, the live
        corrections, the ids matched to the live ones: `poulbot.tracking.retrack`); RETRACKED_TRACKS_FILE."""
        from poulbot.bag.writer import BagError
        from poulbot.tracking.retrack import RetrackError, retrack, write_tracks_csv
        from poulbot.tracking.tracker import Correction

        if self.source.bag is None:
            raise CorrectionError("re-tracking needs a bag: a footage run's corrections are applied to its table "
                                  "(apply), or given to `poulbot track VIDEO --corrections corrections.yaml`")
        edits = [e for e in in_time_order(self.log.edits) if e.action in TRACKER_ACTIONS]
        corrections = [Correction(e.action, e.from_s, e.track_id, e.other_track_id, (e.x_m, e.y_m)) for e in edits]
        try:
            result = retrack(self.source.bag, corrections, use_recorded_corrections=True)
        except (RetrackError, BagError) as error:
            raise CorrectionError(str(error)) from None
        path = write_tracks_csv(result.frames, self.source.run_folder / RETRACKED_TRACKS_FILE)
        return {"tracks_csv": str(path), "frames": len(result.frames), "corrections": len(corrections),
                "not_retracked": len(self.log.edits) - len(edits), "refused": [r for _, r in result.refused],
                "live_id_agreement": result.live_id_agreement, "configuration": result.configuration_source}


RETRACKED_TRACKS_FILE = "tracks_retracked.csv"
ANALYSIS_TRACKS_FILE = "tracks_corrected_analysis.csv"
REPORT_FOLDER = "report"


def write_analysis_table(table, path) -> Path:
    """The corrected tracks in the columns `poulbot analyze` reads (time_s, frame, track_id, x_m, y_m, status)."""
    import csv

    path = Path(path)
    order = np.lexsort((table.track_id, table.frame))
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time_s", "frame", "track_id", "x_m", "y_m", "status"])
        for i in order:
            writer.writerow([f"{table.time_s[i]:.6f}", int(table.frame[i]), int(table.track_id[i]),
                             f"{table.x_m[i]:.5f}", f"{table.y_m[i]:.5f}", table.status[i]])
    return path
