"""`poulbot bag info`: a bag's files, size, storage, duration, times and topics, in `ros2 bag info`'s layout."""
from __future__ import annotations

import time
from pathlib import Path

from poulbot.bag.player import check_bag_dir
from poulbot.bag.writer import BagError

LABEL_WIDTH = 19  # ros2 bag info aligns values after "Topic information: "


def _size(count: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if count < 1024 or unit == "TiB":
            return f"{count:.0f} {unit}" if unit == "B" else f"{count:.1f} {unit}"
        count /= 1024
    raise AssertionError("not reached")


def _time(nanoseconds: int) -> str:
    seconds, milliseconds = nanoseconds // 1_000_000_000, (nanoseconds // 1_000_000) % 1000
    return f"{time.strftime('%b %e %Y %H:%M:%S', time.localtime(seconds))}.{milliseconds:03d} " \
           f"({seconds}.{milliseconds:03d})"


def _field(label: str, lines: list[str]) -> list[str]:
    head = f"{label}:".ljust(LABEL_WIDTH)
    return [head + (lines[0] if lines else "")] + [" " * LABEL_WIDTH + line for line in lines[1:]]


def bag_info_text(path: Path | str) -> str:
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError
    from ruamel.yaml import YAML

    path = check_bag_dir(path)
    try:
        with Reader(path) as reader:
            info = YAML(typ="safe").load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
            files = [path / Path(p).name for p in info["relative_file_paths"]]
            lines = _field("Files", [p.name for p in files])
            lines += _field("Bag size", [_size(sum(p.stat().st_size for p in files))])
            lines += _field("Storage id", [info["storage_identifier"]])
            lines += _field("ROS Distro", [info.get("ros_distro", "unknown")])
            count = reader.message_count
            duration = reader.duration if count else 0
            lines += _field("Duration", [f"{duration / 1e9:.3f}s"])
            if count:
                lines += _field("Start", [_time(reader.start_time)])
                lines += _field("End", [_time(reader.end_time)])
            lines += _field("Messages", [str(count)])
            topics = [f"Topic: {c.topic} | Type: {c.msgtype} | Count: {c.msgcount} | "
                      f"Serialization Format: {c.ext.serialization_format}" for c in reader.connections]
            lines += _field("Topic information", topics)
            lines += _field("Service", ["0"])
            lines += _field("Service information", [])
    except (ReaderError, KeyError) as error:
        raise BagError(f"{path}: not a readable bag: {error}") from None
    return "\n".join(lines)
