"""rosbags' writers, made to write what rosbag2 (Jazzy) writes: MCAP channels carry `topic_type_hash` (the
RIHS01 hash rosbag2_storage_mcap puts next to `offered_qos_profiles` in each channel's metadata), metadata says
`ros_distro: jazzy` (rosbags says `rosbags`) and names the compression mode as rosbag2 does (FILE, MESSAGE).

File compression (`--compression-mode file`) is done here, not by rosbags' Writer, because the split writer
moves each MCAP file to its final place as soon as it is opened (rosbags would look for it where it made it):
a closed file is compressed to NAME.zstd next to it, as rosbag2 does, and the original removed."""
from __future__ import annotations

import os
import re
import shutil
from io import BytesIO
from pathlib import Path
from typing import Any, cast

from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, write_channel, write_string
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

try:  # Python 3.14 has zstd in the standard library; before, rosbags depends on the backport
    from compression import zstd
except ImportError:  # pragma: no cover - depends on the Python version
    from backports import zstd

ROS_DISTRO = os.environ.get("ROS_DISTRO") or "jazzy"
COMPRESSION_MODES = ("none", "file", "message")
COMPRESSION_FORMATS = ("zstd",)
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
ZSTD_SUFFIX = ".zstd"


def rosbag2_metadata_text(metadata: str) -> str:
    """The serialized metadata a storage file embeds, with rosbag2's distro and compression-mode spelling."""
    metadata = re.sub(r"(?m)^(\s*)ros_distro: rosbags$", rf"\1ros_distro: {ROS_DISTRO}", metadata)
    return re.sub(r"(?m)^(\s*compression_mode: )(file|message)$", lambda m: m[1] + m[2].upper(), metadata)


def rosbag2_information(info: dict) -> dict:
    """One file's rosbag2_bagfile_information as rosbag2 writes it (distro, compression mode's spelling)."""
    info = dict(info, ros_distro=ROS_DISTRO)
    if info.get("compression_mode"):
        info["compression_mode"] = str(info["compression_mode"]).upper()
    return info


class Rosbag2McapWriter(McapWriter):
    """rosbags' MCAP storage writer whose channels carry `topic_type_hash` as rosbag2's do."""

    def add_connection(self, connection: Any, offered_qos_profiles: str) -> None:
        metadata = BytesIO()
        for key, value in (("offered_qos_profiles", offered_qos_profiles), ("topic_type_hash", connection.digest)):
            write_string(metadata, key)
            write_string(metadata, value)
        channel = Channel(connection.id, connection.msgtype, connection.topic, connection.ext.serialization_format,
                          metadata.getvalue())
        self.channels.append(channel)
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, channel, self.schemas)

    def close(self, version: int, metadata: str) -> None:
        super().close(version, rosbag2_metadata_text(metadata))


class Rosbag2Sqlite3Writer(Sqlite3Writer):
    def close(self, version: int, metadata: str) -> None:
        super().close(version, rosbag2_metadata_text(metadata))


class Rosbag2Writer(Writer):
    STORAGE_PLUGINS = cast(Any, {StoragePlugin.SQLITE3: Rosbag2Sqlite3Writer, StoragePlugin.MCAP: Rosbag2McapWriter})


def open_writer(path: Path, plugin: StoragePlugin, compression_mode: str) -> Writer:
    """An open rosbags Writer of one file; message compression is rosbags' (each message a zstd frame)."""
    if compression_mode not in COMPRESSION_MODES:
        raise ValueError(f"--compression-mode {compression_mode!r}: choose one of {', '.join(COMPRESSION_MODES)}")
    writer = Rosbag2Writer(path, version=9, storage_plugin=plugin)
    if compression_mode == "message":
        writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    writer.open()
    return writer


def compress_file(path: Path, info: dict) -> dict:
    """Compress a closed bag file to PATH.zstd (rosbag2's file mode) and return its information, renamed."""
    target = path.with_name(path.name + ZSTD_SUFFIX)
    temporary = path.with_name(target.name + ".tmp")
    with path.open("rb") as source, zstd.open(temporary, "wb") as sink:
        shutil.copyfileobj(source, sink, 1 << 20)
    os.replace(temporary, target)
    path.unlink()
    files = [dict(entry, path=target.name) for entry in info.get("files", [])]
    return dict(info, relative_file_paths=[target.name], files=files, compression_format="zstd",
                compression_mode="FILE")


def decompressed_copy(path: Path, folder: Path) -> Path:
    """A file-compressed bag file (NAME.zstd) decompressed into `folder` as NAME (for the integrity check)."""
    target = folder / path.name.removesuffix(ZSTD_SUFFIX)
    with zstd.open(path, "rb") as source, target.open("wb") as sink:
        shutil.copyfileobj(source, sink, 1 << 20)
    return target


def decompress_message(data: bytes | memoryview) -> bytes:
    return zstd.decompress(bytes(data))
