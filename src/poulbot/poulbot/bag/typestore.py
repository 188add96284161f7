"""The type store a bag is written and read with: rosbags' Jazzy store (the standard types) plus every other
type found in the ament index, parsed from the same `.msg` files that rosidl compiled (share/PKG/msg/NAME.msg),
so that definitions and RIHS01 hashes in the bag are exactly those of the running graph."""
from __future__ import annotations

import os
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

BASIC_NODETYPE = 1
NAME_NODETYPE = 2


class UnknownTypeError(LookupError):
    pass


def _ament_prefixes() -> list[Path]:
    return [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def find_msg_file(msgtype: str) -> Path:
    """The installed `.msg` of 'pkg/msg/Name' (the first prefix of AMENT_PREFIX_PATH that has it)."""
    try:
        package, kind, name = msgtype.split("/")
    except ValueError:
        raise UnknownTypeError(f"'{msgtype}' is not a message type name (expected pkg/msg/Name)") from None
    for prefix in _ament_prefixes():
        path = prefix / "share" / package / kind / f"{name}.msg"
        if path.is_file():
            return path
    raise UnknownTypeError(f"message type '{msgtype}' is neither a standard Jazzy type nor installed in "
                           f"AMENT_PREFIX_PATH (no share/{package}/{kind}/{name}.msg): build the workspace "
                           f"(make build) and source env.sh")


def _referenced_types(fields) -> list[str]:
    names = []
    for _field, (nodetype, detail) in fields:
        if nodetype == NAME_NODETYPE:
            names.append(detail)
        elif nodetype not in (BASIC_NODETYPE,):  # arrays and sequences: (element, size)
            (element_type, element_detail), _size = detail
            if element_type == NAME_NODETYPE:
                names.append(element_detail)
    return names


class BagTypestore:
    """A rosbags Typestore that registers missing types (and what they reference) on demand."""

    def __init__(self) -> None:
        self.store: Typestore = get_typestore(Stores.ROS2_JAZZY)
        self.registered_from_files: dict[str, Path] = {}

    def ensure(self, msgtype: str) -> None:
        if msgtype in self.store.fielddefs:
            return
        pending = [msgtype]
        found: dict[str, tuple] = {}
        while pending:
            name = pending.pop()
            if name in found or name in self.store.fielddefs:
                continue
            path = find_msg_file(name)
            types = get_types_from_msg(path.read_text(), name)
            found.update(types)
            self.registered_from_files[name] = path
            pending.extend(_referenced_types(types[name][1]))
        self.store.register(found)

    def hash_rihs01(self, msgtype: str) -> str:
        self.ensure(msgtype)
        return self.store.hash_rihs01(msgtype)

    def msgdef(self, msgtype: str) -> str:
        self.ensure(msgtype)
        return self.store.generate_msgdef(msgtype, ros_version=2)[0]

    def deserialize(self, data: bytes, msgtype: str):
        self.ensure(msgtype)
        return self.store.deserialize_cdr(data, msgtype)
