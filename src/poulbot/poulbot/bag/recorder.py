"""What the recorder decides without ROS: which topics to take, and the status line it prints."""
from __future__ import annotations

import re
from dataclasses import dataclass

from poulbot.bag.writer import TopicRecord


def absolute_topic(name: str) -> str:
    return name if name.startswith("/") else "/" + name


@dataclass
class TopicSelection:
    """`-a` (every topic) or named topics, minus those matching --exclude."""

    topics: tuple[str, ...] = ()
    all_topics: bool = False
    exclude: re.Pattern | None = None

    @classmethod
    def from_arguments(cls, topics: list[str], all_topics: bool, exclude: str | None) -> "TopicSelection":
        if all_topics and topics:
            raise ValueError("give either -a (every topic) or topic names, not both")
        if not all_topics and not topics:
            raise ValueError("nothing to record: give topic names or -a (every topic)")
        try:
            pattern = re.compile(exclude) if exclude else None
        except re.error as error:
            raise ValueError(f"--exclude {exclude!r} is not a valid regular expression: {error}") from None
        return cls(tuple(absolute_topic(t) for t in topics), all_topics, pattern)

    def wants(self, topic: str) -> bool:
        if self.exclude is not None and self.exclude.search(topic):
            return False
        return self.all_topics or topic in self.topics

    def never_seen(self, seen: set[str]) -> list[str]:
        return [t for t in self.topics if t not in seen]


def human_bytes(count: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if count < 1024 or unit == "GiB":
            return f"{count:.0f} {unit}" if unit == "B" else f"{count:.1f} {unit}"
        count /= 1024
    raise AssertionError("not reached")


def status_line(elapsed_s: float, records: list[TopicRecord]) -> str:
    """One line: elapsed time, totals, then messages and bytes per topic."""
    total_messages = sum(r.messages for r in records)
    total_bytes = sum(r.bytes for r in records)
    per_topic = " | ".join(f"{r.topic} {r.messages} msgs {human_bytes(r.bytes)}" for r in records)
    return (f"[record] {elapsed_s:.1f} s, {len(records)} topics, {total_messages} msgs "
            f"{human_bytes(total_bytes)}: {per_topic or 'waiting for publishers'}")
