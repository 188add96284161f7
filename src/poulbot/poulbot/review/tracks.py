"""A tracks table as `poulbot track` writes it (tracks.csv: frame, time_s, id, x_px, y_px[, x_m, y_m], status;
a `confidence` column is kept when present), held as numpy columns, read and written back with the same
columns and number formats, so that an uncorrected table is written back byte for byte."""
from __future__ import annotations

import csv
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

REQUIRED = ("frame", "time_s", "id", "x_px", "y_px", "status")
OPTIONAL = ("x_m", "y_m", "confidence")


class TracksTableError(ValueError):
    """A tracks table that cannot be reviewed: the message names the file, the line and what to do."""


@dataclass
class TracksTable:
    """One row per track per frame. `x_m`, `y_m` are NaN without a calibration; `confidence` NaN when absent."""
    frame: np.ndarray  # (N,) int
    time_s: np.ndarray  # (N,) float
    track_id: np.ndarray  # (N,) int
    x_px: np.ndarray
    y_px: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    status: np.ndarray  # (N,) str: tentative, confirmed, coasting, lost
    confidence: np.ndarray
    columns: tuple[str, ...]  # the columns of the file read, in its order

    @property
    def calibrated(self) -> bool:
        return "x_m" in self.columns

    @property
    def has_confidence(self) -> bool:
        return "confidence" in self.columns

    def __len__(self) -> int:
        return len(self.frame)

    def positions(self) -> np.ndarray:
        """(N, 2) positions in the tracker's unit: metres when calibrated, else pixels."""
        return np.column_stack([self.x_m, self.y_m] if self.calibrated else [self.x_px, self.y_px])

    def select(self, keep: np.ndarray) -> "TracksTable":
        return replace(self, **{name: getattr(self, name)[keep] for name in ARRAYS})

    def copy(self) -> "TracksTable":
        return replace(self, **{name: getattr(self, name).copy() for name in ARRAYS})

    def ids(self) -> list[int]:
        return sorted(int(i) for i in np.unique(self.track_id))

    def frame_times(self) -> dict[int, float]:
        frames, first = np.unique(self.frame, return_index=True)
        return {int(f): float(self.time_s[i]) for f, i in zip(frames, first)}


ARRAYS = ("frame", "time_s", "track_id", "x_px", "y_px", "x_m", "y_m", "status", "confidence")


def read_tracks_csv(path: str | Path) -> TracksTable:
    path = Path(path)
    if not path.is_file():
        raise TracksTableError(f"{path} does not exist: give the folder a `poulbot track VIDEO -o OUT/` wrote")
    with path.open(newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None or not set(REQUIRED) <= set(header):
            raise TracksTableError(f"{path}: expected the columns {', '.join(REQUIRED)} (as `poulbot track` writes), "
                                   f"found {header}")
        rows = list(reader)
    index = {name: header.index(name) for name in header}
    columns: dict[str, list] = {name: [] for name in ARRAYS}
    for line, row in enumerate(rows, start=2):
        try:
            columns["frame"].append(int(row[index["frame"]]))
            columns["time_s"].append(float(row[index["time_s"]]))
            columns["track_id"].append(int(row[index["id"]]))
            for name in ("x_px", "y_px", "x_m", "y_m", "confidence"):
                columns[name].append(float(row[index[name]]) if name in index else np.nan)
            columns["status"].append(row[index["status"]])
        except (ValueError, IndexError) as error:
            raise TracksTableError(f"{path}:{line}: {error} (each row: {', '.join(header)})") from None
    kinds = {"frame": int, "track_id": int, "status": str}
    arrays: dict[str, Any] = {name: np.array(values, dtype=kinds.get(name, float)) for name, values in columns.items()}
    return TracksTable(**arrays, columns=tuple(header))


def tracks_csv_text(table: TracksTable) -> str:
    """The table as CSV in its own columns, rows by frame then id (the order `poulbot track` writes)."""
    import io

    order = np.lexsort((table.track_id, table.frame))
    formats = {"frame": "{:d}", "time_s": "{:.6f}", "id": "{:d}", "x_px": "{:.2f}", "y_px": "{:.2f}",
               "x_m": "{:.5f}", "y_m": "{:.5f}", "confidence": "{:.3f}", "status": "{}"}
    source = {"id": "track_id"}
    handle = io.StringIO(newline="")
    writer = csv.writer(handle)
    writer.writerow(table.columns)
    arrays = [getattr(table, source.get(c, c)) for c in table.columns]
    for i in order:
        writer.writerow([formats.get(c, "{}").format(a[i].item()) for c, a in zip(table.columns, arrays)])
    return handle.getvalue()


def write_tracks_csv(table: TracksTable, path: str | Path) -> Path:
    """`tracks_csv_text` written to a temporary file first, then renamed: a failed write leaves no half table."""
    import os

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(path.name + ".part")
    with temporary.open("w", newline="") as handle:
        handle.write(tracks_csv_text(table))
    os.replace(temporary, path)
    return path


def tracks_parquet_bytes(table: TracksTable) -> bytes:
    """The table as Parquet (pyarrow: the `analysis` extra), its columns and row order those of the CSV."""
    import io

    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise TracksTableError("Parquet needs pyarrow: pip install 'poulbot[analysis]' (or export CSV)") from None
    order = np.lexsort((table.track_id, table.frame))
    source = {"id": "track_id"}
    data = {c: getattr(table, source.get(c, c))[order] for c in table.columns}
    buffer = io.BytesIO()
    pq.write_table(pa.table({c: (v.astype(str) if c == "status" else v) for c, v in data.items()}), buffer)
    return buffer.getvalue()
