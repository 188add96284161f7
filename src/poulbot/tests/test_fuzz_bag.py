"""Fuzzing the bag reader (issue 21): a small real bag written with the project's writer, its MCAP file mutated
(flipped, truncated, inserted bytes) or its metadata.yaml mutated, into the integrity check, the checked open
path (`open_bag` + reading every message, which `bag play`, `track` and `analyze` use) and `bag info`. No
exception but BagError escapes; every corruption is either detected (a BagError, or a damage the integrity check
reports) or harmless: every message handed out is valid CDR of its declared type."""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from poulbot.bag.info import bag_info_text
from poulbot.bag.integrity import check_mcap
from poulbot.bag.reading import open_bag
from poulbot.bag.typestore import BagTypestore
from poulbot.bag.writer import BagError, SplitBagWriter

# The full run (POULBOT_FUZZ_EXAMPLES=10000): an example of the open path parses YAML and a message definition
# (pure Python, about 0.06 s, up to 0.15 s on a loaded machine), so the test timeout follows the count.
FUZZ_TIMEOUT_S = max(300.0, 0.3 * int(os.environ.get("POULBOT_FUZZ_EXAMPLES", "200")))
pytestmark = [pytest.mark.fuzz, pytest.mark.timeout(FUZZ_TIMEOUT_S)]
STORE = BagTypestore()  # one store: its CDR deserializers are compiled once for every example
TYPE = "poulbot_msgs/msg/TrackedChickArray"


def _message(seq: int) -> bytes:
    types = STORE.store.types
    message = types[TYPE](header=types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=seq, nanosec=0), frame_id="arena"), frame_number=seq, chicks=[])
    return bytes(STORE.store.serialize_cdr(message, TYPE))


def _write_tiny_bag(path: Path) -> list[bytes]:
    """6 messages in 3 CRC'd chunks, no QoS profiles (a small metadata.yaml: each example parses it)."""
    writer = SplitBagWriter(path, "mcap", typestore=STORE)
    record = writer.add_topic("/tracking/chicks", TYPE, [])
    written = []
    for seq in range(6):
        written.append(_message(seq))
        writer.write(record, 1_700_000_000_000_000_000 + seq * 50_000_000, written[-1])
        if seq % 2:
            writer._file.writer.storage.close_chunk()
    writer.close()
    return written


@pytest.fixture(scope="module")
def tiny_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "tiny"
    written = _write_tiny_bag(path)
    return path, (path / "tiny_0.mcap").read_bytes(), (path / "metadata.yaml").read_text(), written


def _valid_cdr(data: bytes) -> bool:
    try:
        STORE.store.deserialize_cdr(data, TYPE)
    except Exception:  # noqa: BLE001 - any failure means: not valid CDR of the type
        return False
    return True


mutations = st.one_of(
    st.tuples(st.just("flip"), st.lists(st.tuples(st.integers(0, 1 << 20), st.integers(0, 7)), min_size=1,
                                        max_size=200)),
    st.tuples(st.just("truncate"), st.integers(0, 1 << 20)),
    st.tuples(st.just("insert"), st.tuples(st.integers(0, 1 << 20), st.binary(min_size=1, max_size=64))),
    st.tuples(st.just("overwrite"), st.tuples(st.integers(0, 1 << 20), st.binary(min_size=1, max_size=64))),
)


def _mutate(data: bytes, mutation) -> bytes:
    kind, detail = mutation
    buffer = bytearray(data)
    if kind == "flip":
        for position, bit in detail:
            buffer[position % len(buffer)] ^= 1 << bit
    elif kind == "truncate":
        del buffer[detail % len(buffer):]
    elif kind == "insert":
        position, inserted = detail
        buffer[position % (len(buffer) + 1):position % (len(buffer) + 1)] = inserted
    else:
        position, replacement = detail
        position %= len(buffer)
        buffer[position:position + len(replacement)] = replacement
    return bytes(buffer)


@contextlib.contextmanager
def _copy_of(bag: Path):
    """A copy of the bag folder `bag` in a temporary folder, to mutate one of its files; removed on exit."""
    with tempfile.TemporaryDirectory() as folder:
        copy = Path(folder) / bag.name
        shutil.copytree(bag, copy)
        yield copy


def _read_through_open_path(bag: Path) -> list[bytes] | None:
    """Every message the checked open path hands out, or None when it refused the bag with a BagError."""
    try:
        with open_bag(bag, typestore=STORE) as reader:
            return [bytes(data) for _connection, _stamp, data in reader.messages()]
    except BagError as error:
        assert str(error) and "\n" not in str(error)
        return None


@settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(mutation=mutations)
def test_fuzz_mutated_mcap_is_detected_by_the_integrity_check_or_harmless(tiny_bag, mutation):
    _path, original, _metadata, written = tiny_bag
    with tempfile.TemporaryDirectory() as folder:
        file = Path(folder) / "tiny_0.mcap"
        mutated = _mutate(original, mutation)
        file.write_bytes(mutated)
        check = check_mcap(file, STORE)  # must not raise
        if mutated != original and check.ok:
            # Undetected: then the bytes that changed carried nothing a reader uses (e.g. the library name in
            # the header); the messages are the ones written.
            from mcap.stream_reader import StreamReader
            from mcap.records import Message

            with file.open("rb") as stream:
                messages = [r.data for r in StreamReader(stream).records if isinstance(r, Message)]
            assert messages == written


@settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(mutation=mutations)
def test_fuzz_mutated_mcap_through_the_open_path_and_info(tiny_bag, mutation):
    path, original, metadata, _written = tiny_bag
    with _copy_of(path) as bag:
        (bag / "tiny_0.mcap").write_bytes(_mutate(original, mutation))
        messages = _read_through_open_path(bag)
        if messages is None:
            return  # detected (bag info takes the same open path, and its integrity check is fuzzed above)
        assert all(_valid_cdr(data) for data in messages)
        try:
            text = bag_info_text(bag, typestore=STORE)
        except BagError as error:  # the integrity check found what reading did not need
            assert "\n" not in str(error)
        else:
            assert "Integrity:" in text


metadata_mutations = st.one_of(
    st.tuples(st.just("replace"), st.tuples(st.integers(0, 4000), st.integers(0, 40), st.text(max_size=40))),
    st.tuples(st.just("value"), st.tuples(st.sampled_from(
        ["version", "storage_identifier", "relative_file_paths", "message_count", "duration", "starting_time",
         "topics_with_message_count", "nanoseconds", "name", "type", "serialization_format", "offered_qos_profiles",
         "files", "path", "compression_format"]),
        st.sampled_from(["", "~", "-1", "1e400", "[]", "{}", "[a, [b]]", "'../../etc/passwd'", "*x", "&x a",
                         "!!python/object:os.system x", "9999999999999999999999", "true", "\"\\ud800\"",
                         "{a: [1, {b: 2}]}", "tiny_9.mcap", "sqlite3", "mcap", "0"]))),
    st.tuples(st.just("drop_line"), st.integers(0, 200)),
)


def _mutate_metadata(text: str, mutation) -> str:
    kind, detail = mutation
    if kind == "replace":
        start, length, replacement = detail
        start %= len(text) + 1
        return text[:start] + replacement + text[start + length:]
    if kind == "value":
        key, value = detail
        lines = text.splitlines()
        for number, line in enumerate(lines):
            if line.strip().lstrip("- ").startswith(f"{key}:"):
                indent = line[:len(line) - len(line.lstrip())]
                lines[number] = f"{indent}{'- ' if line.strip().startswith('- ') else ''}{key}: {value}"
                break
        return "\n".join(lines) + "\n"
    lines = text.splitlines()
    del lines[detail % max(1, len(lines))]
    return "\n".join(lines) + "\n"


@settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(mutation=metadata_mutations)
def test_fuzz_mutated_metadata_yaml_is_one_clear_error_or_reads_valid_messages(tiny_bag, mutation):
    path, _original, metadata, _written = tiny_bag
    with _copy_of(path) as bag:
        (bag / "metadata.yaml").write_text(_mutate_metadata(metadata, mutation), errors="surrogatepass")
        messages = _read_through_open_path(bag)
        if messages is not None:
            assert all(_valid_cdr(data) for data in messages)
