"""What the player decides without ROS: which recorded topics to play and under which names, when each message is
due (with pause, step and rate changes from the keyboard), and the progress line."""
from __future__ import annotations

import math
import re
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


CLOCK_TOPIC = "/clock"
RATE_STEP = 1.1  # up/down arrow: 10 % faster or slower, as rosbag2's player


def select_topics(recorded: list[str], wanted: list[str] | None, exclude: str | None = None) -> list[str]:
    """The recorded topics to play (all when `wanted` is empty), minus those matching the `exclude` regular
    expression; an unknown name is an error naming the bag's topics."""
    names = list(recorded)
    if wanted:
        names = [absolute_topic(t) for t in wanted]
        unknown = [t for t in names if t not in recorded]
        if unknown:
            raise BagError(f"topic(s) {', '.join(unknown)} not in the bag; it has: {', '.join(sorted(recorded))}")
    if exclude:
        try:
            pattern = re.compile(exclude)
        except re.error as error:
            raise BagError(f"--exclude {exclude!r} is not a valid regular expression: {error}") from None
        names = [t for t in names if not pattern.search(t)]
    return names


def parse_remaps(remaps: list[str] | None) -> dict[str, str]:
    """`--remap from:=to ...` as {absolute from: absolute to}."""
    mapping = {}
    for remap in remaps or []:
        source, separator, target = remap.partition(":=")
        if not separator or not source.strip() or not target.strip():
            raise BagError(f"--remap {remap!r}: expected FROM:=TO, e.g. camera/image_raw:=replay/image_raw")
        mapping[absolute_topic(source.strip())] = absolute_topic(target.strip())
    return mapping


@dataclass
class PlaybackClock:
    """Maps bag time to wall (monotonic) time: a message stamped `t` is due at
    wall_start + (t - bag_start) / rate. Pausing, stepping and rate changes re-anchor the mapping where bag time
    then is, so that bag time stays continuous (it never jumps back)."""

    bag_start_ns: int
    wall_start_s: float
    rate: float = 1.0
    paused: bool = False

    def __post_init__(self) -> None:
        if not self.rate > 0:
            raise BagError(f"--rate {self.rate:g}: must be > 0")

    def due(self, timestamp_ns: int) -> float:
        """Wall time the message stamped `timestamp_ns` is due (+inf while paused)."""
        if self.paused:
            return math.inf
        return self.wall_start_s + (timestamp_ns - self.bag_start_ns) / 1e9 / self.rate

    def bag_time_ns(self, wall_s: float) -> int:
        if self.paused or wall_s <= self.wall_start_s:
            return self.bag_start_ns
        return self.bag_start_ns + int(round((wall_s - self.wall_start_s) * self.rate * 1e9))

    def _anchor(self, wall_s: float) -> None:
        self.bag_start_ns, self.wall_start_s = self.bag_time_ns(wall_s), wall_s

    def pause(self, wall_s: float) -> None:
        if not self.paused:
            self._anchor(wall_s)
            self.paused = True

    def resume(self, wall_s: float) -> None:
        if self.paused:
            self.wall_start_s = wall_s
            self.paused = False

    def toggle(self, wall_s: float) -> None:
        self.resume(wall_s) if self.paused else self.pause(wall_s)

    def set_rate(self, rate: float, wall_s: float) -> None:
        if not rate > 0:
            raise BagError(f"rate {rate:g}: must be > 0")
        self._anchor(wall_s)
        self.rate = rate

    def step_to(self, timestamp_ns: int) -> None:
        """While paused: bag time moves on to the message just played (never back)."""
        self.bag_start_ns = max(self.bag_start_ns, timestamp_ns)


# Keys of `bag play` on a terminal, as rosbag2's player: space pauses and resumes, s or the right arrow plays
# the next message while paused, the up and down arrows change the rate by 10 %.
KEYS = {b" ": "pause", b"s": "step", b"\x1b[C": "step", b"\x1b[A": "faster", b"\x1b[B": "slower"}
KEY_HELP = "space: pause/resume, s or right arrow: next message, up/down arrow: rate +-10 %"


def key_commands(typed: bytes) -> list[str]:
    """The commands in what was typed (unknown keys ignored)."""
    commands, position = [], 0
    while position < len(typed):
        for key, command in KEYS.items():
            if typed.startswith(key, position):
                commands.append(command)
                position += len(key)
                break
        else:
            position += 3 if typed.startswith(b"\x1b[", position) else 1
    return commands


def apply_command(clock: PlaybackClock, command: str, wall_s: float) -> bool:
    """Apply a key's command to the clock; True when it asks for one message now (a step while paused)."""
    if command == "pause":
        clock.toggle(wall_s)
    elif command == "faster":
        clock.set_rate(clock.rate * RATE_STEP, wall_s)
    elif command == "slower":
        clock.set_rate(clock.rate / RATE_STEP, wall_s)
    elif command == "step":
        return clock.paused
    return False


def progress_line(bag_time_ns: int, bag_start_ns: int, duration_ns: int, clock: PlaybackClock, played: int) -> str:
    """`[play] 12.3 / 15.9 s (77 %), rate 1.00, 123 messages, playing`: where the replay is in the bag."""
    elapsed = min(max(bag_time_ns - bag_start_ns, 0), duration_ns)
    share = 100.0 * elapsed / duration_ns if duration_ns else 100.0
    state = "paused" if clock.paused else "playing"
    return (f"[play] {elapsed / 1e9:.1f} / {duration_ns / 1e9:.1f} s ({share:.0f} %), rate {clock.rate:.2f}, "
            f"{played} messages, {state}")
