"""Broken bags (issue 21): each kind gives one line naming the file, the problem and what to do, exit 2 and no
traceback, in `bag info`, `bag play`, `poulbot track` and `poulbot analyze`; 200 flipped bytes are detected and
located; `bag reindex` names a missing file and rebuilds the rest; a full disk stops a recording cleanly and
keeps what was written."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from poulbot.bag.info import bag_info_text
from poulbot.bag.reading import open_bag
from poulbot.bag.reindex import reindex
from poulbot.bag.writer import BagError
from test.helpers.broken_bags import BROKEN_KINDS, flip_bytes, make_broken, write_small_bag


def run(*command: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(["poulbot", *command], capture_output=True, text=True, timeout=120, cwd=cwd)


def run_together(*commands: list[str]) -> list[subprocess.CompletedProcess]:
    """Several `poulbot` commands at once (each takes seconds to start on a loaded machine)."""
    started = [(c, subprocess.Popen(["poulbot", *c], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
               for c in commands]
    done = []
    for command, child in started:
        out, err = child.communicate(timeout=120)
        done.append(subprocess.CompletedProcess(command, child.returncode, out, err))
    return done


def one_clear_line(result: subprocess.CompletedProcess, pattern: str) -> str:
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    assert "Traceback" not in result.stderr and "Traceback" not in result.stdout, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    errors = [line for line in lines if "error" in line]
    assert len(errors) == 1, lines
    assert re.search(pattern, errors[0]), errors[0]
    return errors[0]


@pytest.mark.parametrize("kind", sorted(BROKEN_KINDS))
def test_every_broken_bag_is_one_bag_error_in_info_and_the_reader(tmp_path, kind):
    bag = make_broken(tmp_path, kind)
    with pytest.raises(BagError) as info_error:
        bag_info_text(bag)
    assert re.search(BROKEN_KINDS[kind], str(info_error.value)), str(info_error.value)
    assert "\n" not in str(info_error.value)
    with pytest.raises(BagError):  # the path play, track and analyze read through
        with open_bag(bag) as reader:
            for _ in reader.messages():
                pass


@pytest.mark.parametrize("kind", sorted(BROKEN_KINDS))
def test_bag_info_and_play_commands_on_a_broken_bag_say_one_line_and_exit_2(tmp_path, kind):
    bag = make_broken(tmp_path, kind)
    informed, played = run_together(["bag", "info", str(bag)], ["bag", "play", str(bag), "--rate", "100"])
    info = one_clear_line(informed, BROKEN_KINDS[kind])
    assert info.startswith("poulbot bag info: error: ")
    if kind == "flipped_sqlite3" and played.returncode == 0:
        pytest.fail("play published a damaged bag")  # no CRC in SQLite: the CDR check must stop it
    line = one_clear_line(played, r"\S")
    assert line.startswith("poulbot bag play: error: ") and bag.name in line, line


@pytest.mark.parametrize("kind", ["flipped_bytes", "truncated_mcap", "garbled_metadata"])
def test_track_and_analyze_on_a_broken_bag_say_why(tmp_path, kind):
    bag = make_broken(tmp_path, kind)
    tracked, analyzed = run_together(["track", str(bag), "-o", str(tmp_path / "tracks.csv")],
                                     ["analyze", str(bag), "-o", str(tmp_path / "report"), "--quiet"])
    assert tracked.returncode == 2 and "Traceback" not in tracked.stderr, tracked.stderr
    assert re.search(BROKEN_KINDS[kind], tracked.stderr), tracked.stderr
    assert "Traceback" not in analyzed.stderr, analyzed.stderr
    assert analyzed.returncode == 1  # nothing could be analysed: the bag is named and skipped
    assert re.search(BROKEN_KINDS[kind], analyzed.stderr), analyzed.stderr


def test_200_flipped_bytes_are_detected_and_located(tmp_path):
    bag = tmp_path / "trial"
    write_small_bag(bag, count=300, chunk_every=30)
    flip_bytes(bag / "trial_0.mcap", 200, seed=5)
    with pytest.raises(BagError, match=r"trial_0\.mcap: (chunk \d+ at byte \d+|record at byte|summary)") as error:
        bag_info_text(bag)
    assert "restore the bag from a copy" in str(error.value)


def test_a_changed_byte_inside_a_message_fails_its_chunks_crc_with_its_time(tmp_path):
    bag = tmp_path / "trial"
    written = write_small_bag(bag, count=30, chunk_every=10)
    mcap = bag / "trial_0.mcap"
    data = bytearray(mcap.read_bytes())
    where = data.find(written[15])  # the 16th message: in the second chunk
    data[where + len(written[15]) - 5] ^= 0x40  # a byte of its frame_number: still valid CDR
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError, match=r"chunk 1 at byte \d+ \(messages from 1700000000\.550 s since the epoch, "
                                       r"0\.550 s into the bag\): fails its CRC"):
        bag_info_text(bag)
    with pytest.raises(BagError, match=r"chunk 1 .*fails its CRC"):
        with open_bag(bag) as reader:
            for _ in reader.messages():
                pass


def test_a_whole_bag_is_reported_checked(tmp_path):
    write_small_bag(tmp_path / "trial", count=30, chunk_every=10)
    text = bag_info_text(tmp_path / "trial")
    assert "Integrity:         ok: 30 messages in 3 chunks (all with CRCs) read and checked" in text


def test_unknown_message_type_plays_no_topic_but_says_which(tmp_path):
    bag = make_broken(tmp_path, "unknown_type")
    assert "fake_msgs/msg/Thing" in bag_info_text(bag)  # info reads it, with the definition the bag carries
    one_clear_line(run("bag", "play", str(bag), "--rate", "100"),
                   r"topic /extra has type 'fake_msgs/msg/Thing', which is not installed here.*--topics")


def test_reindex_names_a_missing_file_and_keeps_the_others(tmp_path):
    bag = make_broken(tmp_path, "missing_file")
    lines = reindex(bag)
    assert any(re.match(r"missing_file_1\.mcap: listed in metadata\.yaml but missing \(it held \d+ messages\)", line)
               for line in lines), lines
    assert not any(line.startswith("nothing to do") for line in lines)
    with open_bag(bag) as reader:
        frames = [reader.deserialize(d, c.msgtype).frame_number for c, _t, d in reader.messages()]
    assert frames == sorted(frames) and 0 < len(frames) < 60 and frames[0] == 0 and frames[-1] == 59
    result = run("bag", "reindex", str(bag))
    assert result.returncode == 0 and "nothing to do" in result.stdout, result


@pytest.mark.parametrize("kind", ["garbled_metadata", "metadata_wrong_types", "wrong_storage_id", "truncated_mcap"])
def test_reindex_rebuilds_a_bag_whose_metadata_or_file_is_broken(tmp_path, kind):
    bag = make_broken(tmp_path, kind)
    lines = reindex(bag)
    assert lines and not lines[0].startswith("nothing to do"), lines
    bag_info_text(bag)  # readable again, every message checked
    with open_bag(bag) as reader:
        frames = [reader.deserialize(d, c.msgtype).frame_number for c, _t, d in reader.messages()]
    expected = 60 if kind != "truncated_mcap" else len(frames)
    assert frames == list(range(expected)) and frames


@pytest.mark.parametrize("kind", ["zero_length", "random_bytes"])
def test_reindex_of_a_bag_with_nothing_readable_changes_nothing_and_says_so(tmp_path, kind):
    bag = make_broken(tmp_path, kind)
    before = sorted(p.name for p in bag.iterdir())
    result = run("bag", "reindex", str(bag))
    one_clear_line(result, r"nothing was changed; restore the bag from a copy")
    assert sorted(p.name for p in bag.iterdir()) == before


FILL_DISK = textwrap.dedent("""
    import resource, signal, sys, time
    sys.path.insert(0, {root!r})
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # past the limit a write fails with EFBIG instead
    resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
    from test.helpers.broken_bags import chick_array_bytes, reliable_qos
    from poulbot.bag.typestore import BagTypestore
    from poulbot.bag.writer import BagError, DiskFullError, SplitBagWriter
    store = BagTypestore()
    writer = SplitBagWriter({bag!r}, {storage!r}, flush_interval_s=0.01, typestore=store)
    record = writer.add_topic("/tracking/chicks", "poulbot_msgs/msg/TrackedChickArray", [reliable_qos()])
    padding = b"\\0" * 4000
    written = 0
    try:
        for seq in range(100000):
            writer.write(record, 1_700_000_000_000_000_000 + seq * 10_000_000, chick_array_bytes(store, seq))
            writer.flush_due(now=time.monotonic() + seq)  # a commit (MCAP: a chunk) after every message
            written += 1
    except BagError as error:
        assert isinstance(error, DiskFullError), error
        print(written, file=sys.stdout)
        print(error, file=sys.stderr)
    writer.close()
""")


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_a_full_disk_stops_the_recording_with_one_line_and_keeps_what_was_written(tmp_path, storage):
    # A full disk, without root: the file size limit (RLIMIT_FSIZE) gives EFBIG as ENOSPC would (SQLite: "database
    # or disk is full"); a 2 MiB tmpfs (`mount -t tmpfs -o size=2m`) gave the same result by hand.
    bag = tmp_path / "full"
    script = FILL_DISK.format(root=str(Path(__file__).parents[1]), limit=64 * 1024, bag=str(bag), storage=storage)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    assert re.fullmatch(r"\S+: the disk is full \(or the file size limit is reached\) while writing full_0\.\w+: "
                        r"recording stopped; the messages written until then are kept .*free some space, then run "
                        r"`poulbot bag reindex \S+`\n", result.stderr), result.stderr
    written = int(result.stdout)
    assert written > 50
    lines = reindex(bag)  # "free some space": the limit was the child's only
    assert any("recovered" in line for line in lines), lines
    with open_bag(bag) as reader:
        frames = [reader.deserialize(d, c.msgtype).frame_number for c, _t, d in reader.messages()]
    assert frames == list(range(len(frames)))
    assert len(frames) >= written * 0.8  # at most the last flush interval's messages are lost


@pytest.mark.graph
def test_poulbot_bag_record_sqlite3_on_a_full_disk_stops_with_one_line_and_keeps_what_it_wrote(tmp_path):
    """The real recorder on the live graph, its file size limited (prlimit: EFBIG, as a full disk's ENOSPC; CPython
    ignores SIGXFSZ): it was a traceback. Now one error line, exit 2, and `bag reindex` recovers the messages
    committed before the disk filled."""
    from test.helpers.bag_live import PEER, TOPICS, wait_for
    from test.helpers.ros_testing import process

    if shutil.which("prlimit") is None:
        pytest.skip("prlimit (util-linux) is not installed")
    bag, log, counts = tmp_path / "bag", tmp_path / "record.log", tmp_path / "sent.json"
    command = ["prlimit", f"--fsize={3_000_000}", "poulbot", "bag", "record", "-o", str(bag), "--storage", "sqlite3",
               "--flush-interval", "0.2", *TOPICS]
    with process(command, log) as recorder:
        wait_for(lambda: "recording to" in log.read_text(), 30, "the recorder to start")
        peer = [sys.executable, str(PEER), "--duration", "6", "--counts", str(counts),
                "--image-size", "516x389"]
        with process(peer, tmp_path / "peer.log"):
            wait_for(lambda: recorder.poll() is not None, 60, f"the recorder to stop on the full disk ({log})")
    text = log.read_text()
    assert recorder.returncode == 2, text
    assert "Traceback" not in text, text
    # (The limit also refuses Fast DDS's shared-memory segments: its "[RTPS_... Error]" lines are the middleware's.)
    errors = [line for line in text.splitlines() if "error" in line.lower() and "RTPS_" not in line]
    assert len(errors) == 1, errors
    assert re.search(r"poulbot bag record: error: \S+: the disk is full \(or the file size limit is reached\) while "
                     r"writing bag_0\.db3: recording stopped; the messages written until then are kept .*"
                     r"`poulbot bag reindex \S+`", errors[0]), errors[0]
    lines = reindex(bag)
    assert any(re.match(r"bag_0\.db3: recovered [1-9]\d* messages", line) for line in lines), lines
    with open_bag(bag) as reader:
        assert reader.message_count > 0
        assert sum(1 for _ in reader.messages()) == reader.message_count


def test_play_of_a_bag_damaged_late_plays_up_to_the_damage_then_says_where(tmp_path):
    bag = tmp_path / "late"
    written = write_small_bag(bag, count=100, chunk_every=10)
    mcap = bag / "late_0.mcap"
    data = bytearray(mcap.read_bytes())
    where = data.find(written[85])  # in chunk 8 (messages 80-89)
    data[where + len(written[85]) - 5] ^= 0x40
    mcap.write_bytes(bytes(data))
    played = run("bag", "play", str(bag), "--rate", "20")
    one_clear_line(played, r"^poulbot bag play: error: \S+: damaged: late_0\.mcap: chunk 8 at byte \d+ \(messages from "
                           r"1700000004\.400 s since the epoch, 4\.400 s into the bag\): fails its CRC")
    assert "[play] published 80 messages before the damage" in played.stderr, played.stderr
