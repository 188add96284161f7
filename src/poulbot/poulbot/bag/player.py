"""What the player decides without ROS: which recorded topics to play, and when each message is due."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from poulbot.bag.recorder import absolute_topic
from poulbot.bag.writer import BagError


def check_bag_dir(path: Path | str) -> Path:
    path = Path(path)
    if not path.exists():
        raise BagError(f"no bag at {path}: give the folder that `poulbot bag record -o` wrote")
    if not path.is_dir():
        raise BagError(f"{path} is a file: give the bag's folder (the one holding metadata.yaml)")
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"{path} has no metadata.yaml: not a bag, or its recorder was killed before closing a file; "
                       f"`poulbot bag reindex {path}` recovers what it wrote")
    return path


def select_topics(recorded: list[str], wanted: list[str] | None) -> list[str]:
    """The recorded topics to play (all when `wanted` is empty); an unknown name is an error naming the
    bag's topics."""
    if not wanted:
        return list(recorded)
    names = [absolute_topic(t) for t in wanted]
    unknown = [t for t in names if t not in recorded]
    if unknown:
        raise BagError(f"topic(s) {', '.join(unknown)} not in the bag; it has: {', '.join(sorted(recorded))}")
    return names


@dataclass
class PlaybackClock:
    """Maps bag time to wall (monotonic) time: a message stamped `t` is due at
    wall_start + (t - bag_start) / rate."""

    bag_start_ns: int
    wall_start_s: float
    rate: float = 1.0

    def __post_init__(self) -> None:
        if not self.rate > 0:
            raise BagError(f"--rate {self.rate:g}: must be > 0")

    def due(self, timestamp_ns: int) -> float:
        return self.wall_start_s + (timestamp_ns - self.bag_start_ns) / 1e9 / self.rate

    def bag_time_ns(self, wall_s: float) -> int:
        return self.bag_start_ns + int(round((wall_s - self.wall_start_s) * self.rate * 1e9))
