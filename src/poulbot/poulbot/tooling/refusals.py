"""Counting refused inputs (a malformed message, a value out of range, a frame stamped in the future, an exception
in a callback) by kind, and deciding which of them to log: the first of each kind, then one in `log_every`, so that
a flood of garbage neither fills the log nor goes unseen. Plain Python: nodes wrap it (`tooling.node_health`),
servers and parsers use it directly."""
from __future__ import annotations

import dataclasses


@dataclasses.dataclass
class RefusalCounter:
    log_every: int = 100
    counts: dict[str, int] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if self.log_every < 1:
            raise ValueError(f"log_every must be at least 1, got {self.log_every}")

    def count(self, kind: str) -> bool:
        """Count one refusal of this kind; True when it should be logged."""
        n = self.counts.get(kind, 0) + 1
        self.counts[kind] = n
        return n == 1 or n % self.log_every == 0

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def summary(self) -> str:
        """'2 refused: bad json 1, too deep 1', or 'none refused'."""
        if not self.counts:
            return "none refused"
        return f"{self.total} refused: " + ", ".join(f"{kind} {n}" for kind, n in sorted(self.counts.items()))
