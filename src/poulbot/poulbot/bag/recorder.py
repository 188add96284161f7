"""What the recorder decides without ROS: which topics to take, and the status line it prints."""
from __future__ import annotations

import re
from dataclasses import dataclass

from poulbot.bag.writer import TopicRecord


def absolute_topic(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def _pattern(option: str, text: str | None) -> re.Pattern | None:
    try:
        return re.compile(text) if text else None
    except re.error as error:
        raise ValueError(f"{option} {text!r} is not a valid regular expression: {error}") from None


@dataclass
class TopicSelection:
    """`-a` (every topic), or named topics and those matching -e REGEX; minus those matching --exclude."""

    topics: tuple[str, ...] = ()
    all_topics: bool = False
    exclude: re.Pattern | None = None
    include: re.Pattern | None = None

    @classmethod
    def from_arguments(cls, topics: list[str], all_topics: bool, exclude: str | None,
                       regex: str | None = None) -> "TopicSelection":
        if all_topics and (topics or regex):
            raise ValueError("give either -a (every topic) or topic names / -e REGEX, not both")
        if not all_topics and not topics and not regex:
            raise ValueError("nothing to record: give topic names, -e REGEX or -a (every topic)")
        return cls(tuple(absolute_topic(t) for t in topics), all_topics, _pattern("--exclude", exclude),
                   _pattern("--regex", regex))

    def wants(self, topic: str) -> bool:
        if self.exclude is not None and self.exclude.search(topic):
            return False
        return self.all_topics or topic in self.topics or bool(self.include and self.include.search(topic))

    def never_seen(self, seen: set[str]) -> list[str]:
        return [t for t in self.topics if t not in seen]


def human_bytes(count: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if count < 1024 or unit == "GiB":
            return f"{count:.0f} {unit}" if unit == "B" else f"{count:.1f} {unit}"
        count /= 1024
    raise AssertionError("not reached")


def status_line(elapsed_s: float, records: list[TopicRecord], per_topic: bool = True, files: int = 1) -> str:
    """One line: elapsed time, totals (and the rate), then, with `per_topic`, messages and bytes per topic."""
    total_messages = sum(r.messages for r in records)
    total_bytes = sum(r.bytes for r in records)
    rate = f" ({human_bytes(total_bytes / elapsed_s)}/s)" if elapsed_s > 0 else ""
    in_files = f" in {files} files" if files > 1 else ""
    head = (f"[record] {elapsed_s:.1f} s, {len(records)} topics, {total_messages} msgs "
            f"{human_bytes(total_bytes)}{rate}{in_files}")
    if not per_topic:
        return head
    topics = " | ".join(f"{r.topic} {r.messages} msgs {human_bytes(r.bytes)}" for r in records)
    return f"{head}: {topics or 'waiting for publishers'}"
