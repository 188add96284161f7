"""The one way a bag is opened for reading (`bag info`, `bag play`, `poulbot track`, `poulbot analyze`): every
broken bag becomes a BagError whose one line names the file, the problem and what to do, never a traceback.

`open_bag` first checks what rosbags takes on trust: metadata.yaml (safe YAML, the fields and types rosbags
reads, a known storage, files inside the bag), that each listed file exists, is not empty, is of the storage
metadata.yaml names and, for MCAP, ends with its footer (else it was cut short: `bag reindex`). Then it opens
rosbags' AnyReader, and while reading, rosbags' errors (a chunk that fails its CRC, a malformed record, SQLite's
"malformed" and any other) become BagErrors that say where the damage is (integrity.check_file finds the chunk
or row and its time), and each message is checked to be valid CDR of its topic's type before it is handed out.
"""
from __future__ import annotations

from pathlib import Path, PurePath
from typing import TYPE_CHECKING

from poulbot.bag.integrity import MCAP_MAGIC, SQLITE_MAGIC, _CdrChecker, check_file, sqlite_cut_short
from poulbot.bag.player import check_bag_dir
from poulbot.bag.storage import ZSTD_MAGIC
from poulbot.bag.writer import BagError

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader

MAX_METADATA_BYTES = 16 << 20  # metadata.yaml of a long, split bag is tens of KiB; past this it is not one
EXTENSION_OF = {"mcap": ".mcap", "sqlite3": ".db3"}


def _reindex_hint(path: Path) -> str:
    return f"run `poulbot bag reindex {path}`"


def _expect(mapping: dict, key: str, kinds, where: str, path: Path):
    if key not in mapping:
        raise BagError(f"{path / 'metadata.yaml'}: {where} has no '{key}': the file is damaged; move it away and "
                       f"{_reindex_hint(path)} to rebuild it from the bag's files")
    value = mapping[key]
    if not isinstance(value, kinds) or (isinstance(value, bool) and kinds is not bool):
        raise BagError(f"{path / 'metadata.yaml'}: {where}'s '{key}' is {type(value).__name__} {value!r:.60}, "
                       f"expected {kinds.__name__}: the file is damaged; move it away and {_reindex_hint(path)} to "
                       f"rebuild it from the bag's files")
    return value


def read_metadata(path: Path | str) -> dict:
    """metadata.yaml's rosbag2_bagfile_information, checked field by field (BagError naming the field)."""
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    path = check_bag_dir(path)
    metadata_path = path / "metadata.yaml"
    size = metadata_path.stat().st_size
    if size > MAX_METADATA_BYTES:
        raise BagError(f"{metadata_path}: {size} bytes, far too large for a bag's metadata: not a bag's metadata.yaml")
    try:
        text = metadata_path.read_bytes().decode("utf-8")
        document = YAML(typ="safe").load(text)
    except (YAMLError, UnicodeDecodeError, ValueError, RecursionError) as error:
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise BagError(f"{metadata_path}: not valid YAML ({first}): the file is damaged; move it away and "
                       f"{_reindex_hint(path)} to rebuild it from the bag's files") from None
    if not isinstance(document, dict) or not isinstance(document.get("rosbag2_bagfile_information"), dict):
        raise BagError(f"{metadata_path}: no 'rosbag2_bagfile_information' mapping: not a rosbag2 metadata file; "
                       f"move it away and {_reindex_hint(path)} to rebuild it from the bag's files")
    info = document["rosbag2_bagfile_information"]
    where = "rosbag2_bagfile_information"
    version = _expect(info, "version", int, where, path)
    if not 1 <= version <= 9:
        raise BagError(f"{metadata_path}: bag version {version}: this reader knows versions 1 to 9")
    storage = _expect(info, "storage_identifier", str, where, path)
    if storage not in EXTENSION_OF:
        raise BagError(f"{metadata_path}: storage_identifier '{storage:.40}' is not one of "
                       f"{', '.join(EXTENSION_OF)}: fix it to the storage of the bag's files")
    files = _expect(info, "relative_file_paths", list, where, path)
    if not files:
        raise BagError(f"{metadata_path}: lists no file: {_reindex_hint(path)} to list the files the bag folder holds")
    for name in files:
        if not isinstance(name, str) or not name or PurePath(name).name in ("", ".", ".."):
            raise BagError(f"{metadata_path}: relative_file_paths holds {name!r:.60}, not a file name")
    for key, kind in (("message_count", int), ("topics_with_message_count", list), ("duration", dict),
                      ("starting_time", dict)):
        _expect(info, key, kind, where, path)
    for entry in info["topics_with_message_count"]:
        if not isinstance(entry, dict):
            raise BagError(f"{metadata_path}: a topics_with_message_count entry is {entry!r:.60}, not a mapping")
        topic = _expect(entry, "topic_metadata", dict, "a topics_with_message_count entry", path)
        for key in ("name", "type", "serialization_format"):
            _expect(topic, key, str, "a topic_metadata", path)
        _expect(entry, "message_count", int, f"topic {topic['name']:.60}", path)
    _expect(info["duration"], "nanoseconds", int, "duration", path)
    _expect(info["starting_time"], "nanoseconds_since_epoch", int, "starting_time", path)
    return info


def bag_files(path: Path, info: dict) -> list[Path]:
    """The files metadata.yaml lists, each checked to exist, to be non-empty and of the named storage."""
    storage = info["storage_identifier"]
    files = []
    for name in info["relative_file_paths"]:
        file = path / PurePath(name).name  # as rosbags: the file's name, inside the bag folder
        if not file.is_file():
            present = sorted(p.name for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
            raise BagError(f"{file}: metadata.yaml lists it but it is missing (the folder has "
                           f"{', '.join(present) or 'no bag file'}): restore it from a copy, or "
                           f"{_reindex_hint(path)} to keep the other files")
        size = file.stat().st_size
        if size == 0:
            raise BagError(f"{file}: empty (0 bytes): its recorder died before writing it, or a copy failed; "
                           f"restore it from a copy, or {_reindex_hint(path)} to keep the other files")
        with file.open("rb") as stream:
            head = stream.read(len(SQLITE_MAGIC))
            stream.seek(max(0, size - len(MCAP_MAGIC)))
            tail = stream.read(len(MCAP_MAGIC))
        if file_compressed(info):
            if not head.startswith(ZSTD_MAGIC):
                raise BagError(f"{file}: not a zstd file, but metadata.yaml says compression_mode FILE (its first "
                               f"bytes are {head[:8].hex()}): restore it from a copy")
            files.append(file)
            continue
        kind = "mcap" if head.startswith(MCAP_MAGIC) else "sqlite3" if head == SQLITE_MAGIC else None
        if kind is None:
            raise BagError(f"{file}: neither an MCAP file nor an SQLite database (its first bytes are "
                           f"{head[:8].hex()}): not a bag file, or overwritten; restore it from a copy")
        if kind != storage:
            raise BagError(f"{file}: an {kind.upper()} file, but metadata.yaml says storage_identifier '{storage}': "
                           f"set storage_identifier to {kind} in {path / 'metadata.yaml'}")
        if kind == "mcap" and tail != MCAP_MAGIC:
            raise BagError(f"{file}: cut short (no MCAP footer): its recorder was killed or a copy stopped early; "
                           f"{_reindex_hint(path)} to recover its complete chunks")
        if kind == "sqlite3" and sqlite_cut_short(file):
            raise BagError(f"{file}: cut short (shorter than its SQLite header says): a copy stopped early or the "
                           f"disk filled; {_reindex_hint(path)} to recover its readable messages")
        files.append(file)
    return files


def file_compressed(info: dict) -> bool:
    """Each file of the bag is zstd-compressed as a whole (rosbag2's compression_mode FILE)."""
    return str(info.get("compression_mode") or "").lower() == "file"


def messages_compressed(info: dict) -> bool:
    """Each message of the bag is a zstd frame (rosbag2's compression_mode MESSAGE)."""
    return str(info.get("compression_mode") or "").lower() == "message"


def first_damage(checks, start_ns: int | None = None) -> str | None:
    """The first damage of the files' integrity.FileChecks, as one line; None if they are whole."""
    for check in checks:
        if check.damages:
            more = f" (and {len(check.damages) - 1} more)" if len(check.damages) > 1 else ""
            return check.damages[0].line(start_ns) + more
    return None


def locate_damage(files: list[Path], start_ns: int | None = None, typestore=None,
                  compression_mode: str | None = "") -> str | None:
    """The first damage integrity.check_file finds in `files`, file by file, as one line; None if none."""
    for file in files:
        try:
            located = first_damage([check_file(file, typestore, compression_mode)], start_ns)
        except OSError:
            continue
        if located:
            return located
    return None


class Bag:
    """An open bag: rosbags' AnyReader behind it, its errors turned into BagErrors (see the module docstring).
    Attributes the code reads from an AnyReader (connections, topics, start_time, ...) pass through."""

    def __init__(self, path: Path, info: dict, files: list[Path], check_cdr: bool = True, typestore=None,
                 installed_types: bool = True):
        self.path, self.info, self.files, self.check_cdr = path, info, files, check_cdr
        self.typestore = typestore  # a BagTypestore for the CDR check (None: one of its own)
        # False: check with the bag's own definitions only (one open of one bag, as `bag play`: no second type
        # store to build and compile; the result is the same, the installed type's hash being the bag's).
        self.installed_types = installed_types
        self._reader: AnyReader | None = None
        self._cdr: _CdrChecker | None = None
        self._installed: dict[str, bool] = {}  # per type: checked with the installed definition

    def __enter__(self) -> "Bag":
        from rosbags.highlevel import AnyReader

        try:
            self._reader = AnyReader([self.path])
            self._reader.open()
        except Exception as error:  # noqa: BLE001 - rosbags' many errors for a damaged file: named and located
            self._reader = None
            raise self._failure("cannot be opened", error) from None
        return self

    def __exit__(self, *_exc) -> None:
        if self._reader is not None:
            try:
                self._reader.close()
            except Exception:  # noqa: BLE001 - closing a damaged file: nothing more to say about it
                pass
            self._reader = None

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._reader, name)

    def _open_reader(self) -> AnyReader:
        if self._reader is None:
            raise BagError(f"{self.path}: the bag is not open: read it inside `with open_bag(...) as bag:`")
        return self._reader

    def _failure(self, what: str, error: BaseException, after_ns: int | None = None) -> BagError:
        start = self.info["starting_time"]["nanoseconds_since_epoch"]
        located = locate_damage(self.files, start, compression_mode=self.info.get("compression_mode"))
        if located:
            return BagError(f"{self.path}: damaged: {located}; restore the bag from a copy")
        when = f" after the message at {(after_ns - start) / 1e9:.3f} s into the bag" if after_ns is not None else ""
        detail = str(error).strip().splitlines()[0] if str(error).strip() else ""
        return BagError(f"{self.path}: {what}{when} ({type(error).__name__}{': ' + detail[:200] if detail else ''}): "
                        f"the bag is damaged; if its recorder was killed, {_reindex_hint(self.path)}, else restore it "
                        f"from a copy")

    def messages(self, connections=None, start=None, stop=None):
        """(connection, timestamp_ns, data) in time order, as AnyReader's; BagError at a damaged place."""
        last = None
        reader = self._open_reader()
        iterator = reader.messages(connections=connections or (), start=start, stop=stop) \
            if connections is not None else reader.messages(start=start, stop=stop)
        while True:
            try:
                connection, timestamp, data = next(iterator)
            except StopIteration:
                return
            except Exception as error:  # noqa: BLE001 - see _failure
                raise self._failure("cannot be read", error, last) from None
            if self.check_cdr:
                why = self._cdr_problem(connection, data)
                if why:
                    raise self._failure(f"holds a message on {connection.topic} that is {why}", ValueError(why),
                                        timestamp) from None
            last = timestamp
            yield connection, timestamp, data

    def _cdr_problem(self, connection, data) -> str | None:
        """Why `data` is not valid CDR of the connection's type (None: it is). With the installed definition
        when the bag's type hash is that of the installed type (its deserializers compiled once per type
        store); else (an older definition, a type not installed) with the bag's own, as AnyReader reads it."""
        msgtype = connection.msgtype
        if self._cdr is None and self.installed_types:
            self._cdr = _CdrChecker(self.typestore)
        if self._cdr is not None and msgtype not in self._installed:
            try:
                self._installed[msgtype] = bool(connection.digest) and \
                    self._cdr.store.hash_rihs01(msgtype) == connection.digest
            except Exception:  # noqa: BLE001 - not installed, or its definition unusable: use the bag's
                self._installed[msgtype] = False
        if self._cdr is not None and self._installed[msgtype]:
            return self._cdr.problem(data, msgtype)
        try:
            self._open_reader().deserialize(data, msgtype)
        except Exception as error:  # noqa: BLE001 - any failure: not valid CDR of the bag's definition
            return f"not valid CDR of {msgtype} ({type(error).__name__}: {error})"
        return None

    def prepare(self, msgtypes) -> None:
        """Build the deserializers of these types now (rosbags builds each on its type's first message): a
        player that starts its clock after this plays every type's first message on time."""
        reader = self._open_reader()
        for msgtype in msgtypes:
            try:
                reader.typestore.get_msgdef(msgtype)
            except Exception:  # noqa: BLE001 - an unusable definition is reported by the message's own check
                pass

    def deserialize(self, data, msgtype: str):
        reader = self._open_reader()
        try:
            return reader.deserialize(data, msgtype)
        except Exception as error:  # noqa: BLE001 - see _failure
            raise self._failure(f"holds a message that is not valid {msgtype}", error) from None


def connections_on(connections, topic: str) -> list:
    """The connections of a bag on `topic` (relative: "/topic" or any namespace's ".../topic")."""
    return [c for c in connections if c.topic == "/" + topic or c.topic.endswith("/" + topic)]


def open_bag(path: Path | str, check_cdr: bool = True, typestore=None, installed_types: bool = True) -> Bag:
    """A checked bag, to use as `with open_bag(path) as bag:` (BagError: one line, what is wrong and what to do)."""
    path = check_bag_dir(path)
    info = read_metadata(path)
    files = bag_files(path, info)
    return Bag(path, info, files, check_cdr, typestore, installed_types)


def verify_bag(path: Path | str, typestore=None) -> list:
    """Every file's integrity.FileCheck (every chunk and message read and checked)."""
    path = check_bag_dir(path)
    info = read_metadata(path)
    return [check_file(file, typestore, info.get("compression_mode")) for file in bag_files(path, info)]
