"""Progress of a long command (`track`, `analyze --simulate-series`, `calibrate --simulate`, a bag's re-tracking):
items done / total, rate and time left as a live bar (tqdm) on a terminal; elsewhere (a log, a pipe) silent until
one final line, so that logs are not filled with redrawn bars."""
from __future__ import annotations

import sys
import time


class Progress:
    """`Progress(total, "tracking", unit="frame", done="tracked")`; `update(n)` per item; `close()` prints and
    returns the final line ("tracked 8 frames in 1.2 s (6.7 frames/s)")."""

    def __init__(self, total: int, description: str = "tracking", stream=None, unit: str = "frame",
                 done: str = "tracked"):
        self.stream = stream if stream is not None else sys.stderr
        self.total, self.count, self.started = total, 0, time.monotonic()
        self.unit, self.done_word = unit, done
        self.bar = None
        if getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=description, unit=unit, file=self.stream, dynamic_ncols=True)

    @property
    def done(self) -> int:
        return self.count

    def set_total(self, total: int) -> None:
        """The total once known (a bag's message count, read after the bar was made)."""
        self.total = total
        if self.bar is not None:
            self.bar.total = total
            self.bar.refresh()

    def update(self, items: int = 1) -> None:
        self.count += items
        if self.bar is not None:
            if self.count > self.bar.total:  # a container that stated too few frames
                self.bar.total = self.count
            self.bar.update(items)

    def close(self) -> str:
        if self.bar is not None:
            self.bar.close()
        elapsed = time.monotonic() - self.started
        line = (f"{self.done_word} {self.count} {self.unit}s in {elapsed:.1f} s "
                f"({self.count / max(elapsed, 1e-9):.1f} {self.unit}s/s)")
        print(line, file=self.stream)
        return line
