"""Corrections made while reviewing a recording: each with its audit trail (who, when, why), checked against
the tracks as the earlier corrections leave them, undoable, saved as the corrections YAML that the re-tracker
reads (`poulbot track BAG --corrections FILE`, `poulbot.tracking.retrack.read_corrections`), and applied to a
tracks table.

Every correction applies from its time on, in time order (as the tracker applies them):
- swap A B: the two identities are exchanged from t on (the tracker handed them over at a crossing);
- delete A: track A ends at t (a track on something that is not an animal);
- move A to (x, y): A's position at the frame at t (a track that slid off its animal). The re-tracker restarts
  its filter there and follows the animal on; applied to a table it fixes that one frame;
- split A: from t on, A's rows are a new track (the tracker went on with another animal under A's id);
- join A B: from t on, B's rows are A's (one animal that was lost and found again under a new id); refused
  where both are present at once.
The re-tracker knows move, swap and delete: they go in the file's `corrections:` list. Split and join change
the table only: they go in `table_corrections:`, which the re-tracker does not read. Positions x_m, y_m are in
the tracker's floor unit (metres when calibrated; on a pixel camera, its pixel units); x_px, y_px and frame
are kept beside them for the reader. Files without the audit fields (older ones) are read as well.
"""
from __future__ import annotations

import datetime
import getpass
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from poulbot.review.tracks import TracksTable

TRACKER_ACTIONS = ("move", "swap", "delete")  # the re-tracker's (poulbot.tracking.tracker.CorrectionAction)
TABLE_ACTIONS = ("split", "join")
ACTIONS = TRACKER_ACTIONS + TABLE_ACTIONS
PAIRED = ("swap", "join")


class CorrectionError(ValueError):
    """A correction that cannot be made: the message names the field, the track or the time, and what to do."""


@dataclass
class Edit:
    action: str
    from_s: float
    track_id: int
    other_track_id: int = -1  # swap, join
    x_m: float = float("nan")  # move: the tracker's floor unit
    y_m: float = float("nan")
    x_px: float = float("nan")  # move: the image pixel
    y_px: float = float("nan")
    new_track_id: int = -1  # split: the id the rows from t on take
    who: str = ""
    when: str = ""  # ISO 8601, UTC
    why: str = ""

    def describe(self) -> str:
        if self.action in PAIRED:
            return f"{self.action} {self.track_id} and {self.other_track_id} from {self.from_s:.3f} s"
        if self.action == "move":
            return f"move {self.track_id} to ({self.x_px:.1f}, {self.y_px:.1f}) px at {self.from_s:.3f} s"
        if self.action == "split":
            return f"split {self.track_id} into {self.new_track_id} from {self.from_s:.3f} s"
        return f"delete {self.track_id} from {self.from_s:.3f} s"


def now_iso() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def user_name() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # no user name in this container
        return ""


def edit_from_mapping(entry: dict, where: str) -> Edit:
    """An Edit from a YAML entry or a request's JSON; a bad one is refused naming the field."""
    if not isinstance(entry, dict):
        raise CorrectionError(f"{where}: expected a mapping with action, from_s and track_id")
    action = entry.get("action")
    if action not in ACTIONS:
        raise CorrectionError(f"{where}: action {action!r} is not one of {', '.join(ACTIONS)}")
    try:
        values: dict[str, Any] = {name: kind(entry[name]) for name, kind in (("from_s", float), ("track_id", int))}
        for name in ("other_track_id", "new_track_id"):
            values[name] = int(entry.get(name, -1))
        for name in ("x_m", "y_m", "x_px", "y_px"):
            values[name] = float(entry.get(name, "nan"))
    except KeyError as missing:
        raise CorrectionError(f"{where}: no {missing.args[0]} (each correction needs action, from_s, "
                              f"track_id)") from None
    except (TypeError, ValueError) as error:
        raise CorrectionError(f"{where}: {error}") from None
    if not np.isfinite(values["from_s"]):
        raise CorrectionError(f"{where}: from_s {values['from_s']} is not a time")
    if action in PAIRED and values["other_track_id"] < 0:
        raise CorrectionError(f"{where}: a {action} needs other_track_id (the second track)")
    if action in PAIRED and values["other_track_id"] == values["track_id"]:
        raise CorrectionError(f"{where}: a {action} needs two different tracks, got {values['track_id']} twice")
    if action == "move" and not np.isfinite([values["x_px"], values["y_px"]]).all() \
            and not np.isfinite([values["x_m"], values["y_m"]]).all():
        raise CorrectionError(f"{where}: a move needs the position: x_px and y_px (or x_m and y_m)")
    audit: dict[str, Any] = {name: str(entry.get(name) or "") for name in ("who", "when", "why")}
    return Edit(action, **values, **audit)


def edit_mapping(edit: Edit) -> dict:
    """The YAML entry of an edit: the re-tracker's fields first, unset ones left out, the audit trail last."""
    entry = {"action": edit.action, "from_s": float(edit.from_s), "track_id": int(edit.track_id)}
    if edit.action in PAIRED:
        entry["other_track_id"] = int(edit.other_track_id)
    if edit.action == "move":
        entry.update(x_m=float(edit.x_m), y_m=float(edit.y_m), x_px=round(float(edit.x_px), 2),
                     y_px=round(float(edit.y_px), 2))
    if edit.action == "split":
        entry["new_track_id"] = int(edit.new_track_id)
    entry.update(who=edit.who, when=edit.when, why=edit.why)
    return entry


def in_time_order(edits: list[Edit]) -> list[Edit]:
    return sorted(edits, key=lambda e: e.from_s)  # stable: edits at one time in the order they were made


def _rows_from(table: TracksTable, track_id: int, from_s: float, tolerance_s: float) -> np.ndarray:
    return (table.track_id == track_id) & (table.time_s >= from_s - tolerance_s)


def apply_edit(table: TracksTable, edit: Edit, tolerance_s: float = 1e-6) -> TracksTable:
    """`table` with one edit applied (a new table); refused when a track it names has no row from its time on."""
    if edit.action == "join" and not (table.track_id == edit.track_id).any():
        raise CorrectionError(f"{edit.describe()}: no track {edit.track_id} in the tracks (known: {table.ids()})")
    named = {"swap": (edit.track_id, edit.other_track_id), "join": (edit.other_track_id,)}
    for track_id in named.get(edit.action, (edit.track_id,)):  # a join's first track may have ended before
        if not _rows_from(table, track_id, edit.from_s, tolerance_s).any():
            present = sorted({int(i) for i in table.track_id[np.abs(table.time_s - edit.from_s) <= tolerance_s]})
            raise CorrectionError(f"{edit.describe()}: no track {track_id} at or after {edit.from_s:.3f} s (tracks "
                                  f"then: {present or 'none'})")
    out = table.copy()
    rows = _rows_from(out, edit.track_id, edit.from_s, tolerance_s)
    if edit.action == "swap":
        others = _rows_from(out, edit.other_track_id, edit.from_s, tolerance_s)
        out.track_id[rows], out.track_id[others] = edit.other_track_id, edit.track_id
    elif edit.action == "delete":
        out = out.select(~rows)
    elif edit.action == "split":
        out.track_id[rows] = edit.new_track_id
    elif edit.action == "join":
        others = _rows_from(out, edit.other_track_id, edit.from_s, tolerance_s)
        overlap = np.intersect1d(out.frame[rows], out.frame[others])
        if len(overlap):
            raise CorrectionError(f"{edit.describe()}: both tracks are present at frame {int(overlap[0])}: they are "
                                  f"two animals (a join needs one to end before the other goes on)")
        out.track_id[others] = edit.track_id
    else:
        _move(out, edit, rows)
    return out


def _move(table: TracksTable, edit: Edit, rows: np.ndarray) -> None:
    first = np.flatnonzero(rows)[np.argmin(table.time_s[rows])]  # the track's frame at (or just after) from_s
    table.x_px[first], table.y_px[first] = edit.x_px, edit.y_px
    if table.calibrated:
        table.x_m[first], table.y_m[first] = edit.x_m, edit.y_m


def apply_edits(table: TracksTable, edits: list[Edit]) -> TracksTable:
    for edit in in_time_order(edits):
        table = apply_edit(table, edit)
    return table


@dataclass
class CorrectionLog:
    """The corrections of one review: `add` checks a new one against the table with all the others applied
    (in time order) and refuses it, changing nothing, when it cannot be placed; `undo` takes back the last;
    `save` writes the YAML (temporary file, then renamed: never half a file)."""
    table: TracksTable  # the tracks as the tracker wrote them
    edits: list[Edit] = field(default_factory=list)
    undone: list[Edit] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.start_s, self.end_s = float(self.table.time_s.min()), float(self.table.time_s.max())
        self.corrected = apply_edits(self.table, self.edits)

    def add(self, edit: Edit) -> Edit:
        if not self.start_s - 1e-6 <= edit.from_s <= self.end_s + 1e-6:
            raise CorrectionError(f"{edit.describe()}: {edit.from_s:.3f} s is outside the recording "
                                  f"({self.start_s:.3f} s to {self.end_s:.3f} s)")
        if edit.action == "split" and edit.new_track_id < 0:
            edit.new_track_id = max([*self.table.ids(), *[e.new_track_id for e in self.edits]]) + 1
        edit.when = edit.when or now_iso()
        edit.who = edit.who or user_name()
        self.corrected = apply_edits(self.table, [*self.edits, edit])  # raises before anything changes
        self.edits.append(edit)
        self.undone.clear()
        return edit

    def load(self, path: str | Path) -> int:
        """Add the edits of a corrections file (each checked as `add` does); the number added."""
        edits = read_edits(path)
        for edit in edits:
            try:
                self.add(edit)
            except CorrectionError as error:
                raise CorrectionError(f"{path}: {error}") from None
        return len(edits)

    def undo(self) -> Edit:
        if not self.edits:
            raise CorrectionError("nothing to undo: no correction made")
        edit = self.edits.pop()
        self.corrected = apply_edits(self.table, self.edits)
        self.undone.append(edit)
        return edit

    def redo(self) -> Edit:
        if not self.undone:
            raise CorrectionError("nothing to redo")
        edit = self.undone.pop()
        self.corrected = apply_edits(self.table, [*self.edits, edit])
        self.edits.append(edit)
        return edit

    def save(self, path: str | Path, header: str = "") -> Path:
        return write_corrections(path, self.edits, header)


def write_corrections(path: str | Path, edits: list[Edit], header: str = "") -> Path:
    import os

    import yaml

    document = {"corrections": [edit_mapping(e) for e in edits if e.action in TRACKER_ACTIONS],
                "table_corrections": [edit_mapping(e) for e in edits if e.action in TABLE_ACTIONS]}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    comment = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    temporary = path.with_name(path.name + ".part")
    temporary.write_text(comment + yaml.safe_dump(document, sort_keys=False, default_flow_style=False))
    os.replace(temporary, path)
    return path


def read_edits(path: str | Path) -> list[Edit]:
    """The edits of a corrections file: its `corrections:` (the re-tracker's; audit fields optional) and its
    `table_corrections:` (split, join), in the file's order."""
    from poulbot.yaml_files import read_yaml

    document = read_yaml(path, CorrectionError, "corrections") or {}
    if not isinstance(document, dict) or not isinstance(document.get("corrections"), list):
        raise CorrectionError(f"{path}: expected a top-level 'corrections:' list (see `poulbot track --help`)")
    edits = []
    for key, allowed in (("corrections", TRACKER_ACTIONS), ("table_corrections", TABLE_ACTIONS)):
        for i, entry in enumerate(document.get(key) or []):
            edit = edit_from_mapping(entry, f"{path}: {key}[{i}]")
            if edit.action not in allowed:
                raise CorrectionError(f"{path}: {key}[{i}]: {edit.action} belongs in "
                                      f"{'table_corrections' if key == 'corrections' else 'corrections'}")
            edits.append(edit)
    return edits


def as_dict(edit: Edit) -> dict:
    """JSON-safe (NaN as None)."""
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in asdict(edit).items()}
