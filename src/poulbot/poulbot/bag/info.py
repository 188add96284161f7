"""`poulbot bag info`: a bag's files, size, storage, duration, times and topics, in `ros2 bag info`'s layout."""
from __future__ import annotations

import time
from pathlib import Path

from poulbot.bag.writer import BagError
from poulbot.tooling.stamps import split_ns

LABEL_WIDTH = 19  # ros2 bag info aligns values after "Topic information: "


def _size(count: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if count < 1024 or unit == "TiB":
            return f"{count:.0f} {unit}" if unit == "B" else f"{count:.1f} {unit}"
        count /= 1024
    raise AssertionError("not reached")


def _time(nanoseconds: int) -> str:
    seconds, nanosec = split_ns(nanoseconds)
    milliseconds = nanosec // 1_000_000
    return f"{time.strftime('%b %e %Y %H:%M:%S', time.localtime(seconds))}.{milliseconds:03d} " \
           f"({seconds}.{milliseconds:03d})"


def _field(label: str, lines: list[str]) -> list[str]:
    head = f"{label}:".ljust(LABEL_WIDTH)
    return [head + (lines[0] if lines else "")] + [" " * LABEL_WIDTH + line for line in lines[1:]]


def integrity_lines(checks) -> list[str]:
    chunks = sum(c.chunks for c in checks)
    with_crc = sum(c.chunks_with_crc for c in checks)
    messages = sum(c.messages for c in checks)
    if chunks:
        crc = "all with CRCs" if with_crc == chunks else f"{with_crc} with CRCs" if with_crc else "no CRCs"
        return [f"ok: {messages} messages in {chunks} chunks ({crc}) read and checked"]
    return [f"ok: {messages} messages read and checked"]


def bag_info_text(path: Path | str, check: bool = True, typestore=None) -> str:
    """The report; BagError (one line: the file, the problem, what to do) for a broken bag. With `check`, every
    chunk and message is read and checked first (poulbot.bag.integrity), so that a damaged bag says where."""
    from poulbot.bag.integrity import check_file
    from poulbot.bag.reading import first_damage, open_bag

    bag = open_bag(path, check_cdr=False, typestore=typestore)
    start = bag.info["starting_time"]["nanoseconds_since_epoch"]
    checks = []
    if check:
        checks = [check_file(file, typestore, bag.info.get("compression_mode")) for file in bag.files]
        located = first_damage(checks, start)
        if located:
            raise BagError(f"{bag.path}: damaged: {located}; restore the bag from a copy")
    with bag as reader:
        info = bag.info
        files = bag.files
        lines = _field("Files", [p.name for p in files])
        lines += _field("Bag size", [_size(sum(p.stat().st_size for p in files))])
        lines += _field("Storage id", [info["storage_identifier"]])
        if info.get("compression_mode"):
            lines += _field("Compression", [f"{info.get('compression_format')} ({info['compression_mode']})"])
        lines += _field("ROS Distro", [str(info.get("ros_distro", "unknown"))])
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
        if check:
            lines += _field("Integrity", integrity_lines(checks))
    return "\n".join(lines)
