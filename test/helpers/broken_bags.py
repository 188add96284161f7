"""Small real bags written with the project's writer, and every kind of broken bag made from one (issue 21)."""
from __future__ import annotations

import random
from pathlib import Path

START_NS = 1_700_000_000_000_000_000
PERIOD_NS = 55_000_000


def reliable_qos():
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE, zero, zero,
               QosLiveliness.AUTOMATIC, zero, False)


def chick_array_bytes(store, seq: int) -> bytes:
    types = store.store.types
    message = types["poulbot_msgs/msg/TrackedChickArray"](
        header=types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=seq, nanosec=0),
                                            frame_id="arena"), frame_number=seq, chicks=[])
    return bytes(store.store.serialize_cdr(message, "poulbot_msgs/msg/TrackedChickArray"))


def write_small_bag(path: Path, storage: str = "mcap", count: int = 30, max_duration_s: float = 0.0,
                    chunk_every: int = 10, store=None, extra_type: str | None = None) -> list[bytes]:
    """A bag of `count` TrackedChickArray messages on /tracking/chicks (and, with `extra_type`, one message of
    that type on /extra), MCAP chunks closed every `chunk_every` messages; returns the messages written."""
    from poulbot.bag.typestore import BagTypestore
    from poulbot.bag.writer import SplitBagWriter

    store = store or BagTypestore()
    writer = SplitBagWriter(path, storage, max_duration_s=max_duration_s, typestore=store)
    record = writer.add_topic("/tracking/chicks", "poulbot_msgs/msg/TrackedChickArray", [reliable_qos()])
    written = []
    for seq in range(count):
        data = chick_array_bytes(store, seq)
        writer.write(record, START_NS + seq * PERIOD_NS, data)
        written.append(data)
        if storage == "mcap" and (seq + 1) % chunk_every == 0:
            writer._file.writer.storage.close_chunk()
    if extra_type is not None:
        extra = writer.add_topic("/extra", extra_type, [reliable_qos()])
        data = bytes(store.store.serialize_cdr(store.store.types[extra_type](value=7), extra_type))
        writer.write(extra, START_NS + count * PERIOD_NS, data)
    writer.close()
    return written


def fake_type_store():
    """A type store that also knows 'fake_msgs/msg/Thing' (installed nowhere): a bag of an unknown type."""
    from rosbags.typesys import get_types_from_msg

    from poulbot.bag.typestore import BagTypestore

    store = BagTypestore()
    store.store.register(get_types_from_msg("int32 value", "fake_msgs/msg/Thing"))
    return store


def flip_bytes(file: Path, count: int, seed: int) -> None:
    data = bytearray(file.read_bytes())
    rng = random.Random(seed)
    for _ in range(count):
        data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
    file.write_bytes(bytes(data))


def _edit_metadata(bag: Path, old: str, new: str) -> None:
    metadata = bag / "metadata.yaml"
    text = metadata.read_text()
    assert old in text, old
    metadata.write_text(text.replace(old, new))


def make_broken(root: Path, kind: str) -> Path:
    """One bag broken the way `kind` says (see BROKEN_KINDS)."""
    bag = root / kind
    storage = "sqlite3" if kind in ("truncated_sqlite3", "flipped_sqlite3") else "mcap"
    extension = ".db3" if storage == "sqlite3" else ".mcap"
    write_small_bag(bag, storage, count=60, max_duration_s=1.0 if kind == "missing_file" else 0.0,
                    store=fake_type_store() if kind == "unknown_type" else None,
                    extra_type="fake_msgs/msg/Thing" if kind == "unknown_type" else None)
    first = bag / f"{kind}_0{extension}"
    if kind == "missing_metadata":
        (bag / "metadata.yaml").unlink()
    elif kind == "garbled_metadata":
        (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [1, 2\n  version: }\n")
    elif kind == "metadata_wrong_types":
        _edit_metadata(bag, "storage_identifier: mcap", "storage_identifier: [mcap]")
    elif kind == "missing_file":
        (bag / f"{kind}_1{extension}").unlink()
    elif kind in ("truncated_mcap", "truncated_sqlite3"):
        first.write_bytes(first.read_bytes()[:first.stat().st_size * 2 // 3])
    elif kind == "wrong_storage_id":
        _edit_metadata(bag, "storage_identifier: mcap", "storage_identifier: sqlite3")
    elif kind == "zero_length":
        first.write_bytes(b"")
    elif kind == "random_bytes":
        first.write_bytes(random.Random(1).randbytes(first.stat().st_size))
    elif kind in ("flipped_bytes", "flipped_sqlite3"):
        flip_bytes(first, 200, seed=2)
    elif kind != "unknown_type":
        raise ValueError(kind)
    return bag


# What each kind's one line must say (a regular expression, searched).
BROKEN_KINDS = {
    "missing_metadata": r"no metadata\.yaml.*bag reindex",
    "garbled_metadata": r"metadata\.yaml: not valid YAML.*bag reindex",
    "metadata_wrong_types": r"metadata\.yaml: .*'storage_identifier' is list.*expected str.*bag reindex",
    "missing_file": r"missing_file_1\.mcap: metadata\.yaml lists it but it is missing.*bag reindex",
    "truncated_mcap": r"truncated_mcap_0\.mcap: cut short.*bag reindex",
    "truncated_sqlite3": r"truncated_sqlite3_0\.db3: cut short.*bag reindex",
    "wrong_storage_id": r"wrong_storage_id_0\.mcap: an MCAP file, but metadata\.yaml says storage_identifier "
                        r"'sqlite3'.*set storage_identifier to mcap",
    "zero_length": r"zero_length_0\.mcap: empty \(0 bytes\)",
    "random_bytes": r"random_bytes_0\.mcap: neither an MCAP file nor an SQLite database.*restore it",
    "flipped_bytes": r"damaged: flipped_bytes_0\.mcap: (chunk \d+ at byte \d+ \(messages from [\d.]+ s since the "
                     r"epoch, [\d.]+ s into the bag\)|record at byte \d+|summary).*restore the bag from a copy",
    "flipped_sqlite3": r"damaged: flipped_sqlite3_0\.db3: .*restore the bag from a copy",
}
