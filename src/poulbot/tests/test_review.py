"""The review's core: the moments to check on a synthetic tracks table whose crossing, jump, birth and loss are
known; corrections checked against the tracks, applied in time order, undone and redone, saved as the YAML the
re-tracker reads (with their audit trail) and read back; bad corrections refused naming the problem."""
import numpy as np
import pytest

from poulbot.review.corrections import CorrectionError, CorrectionLog, Edit, apply_edits, as_dict, read_edits
from poulbot.review.moments import find_moments
from poulbot.review.tracks import TracksTable, read_tracks_csv, write_tracks_csv
from poulbot.tracking.retrack import read_corrections

FPS = 10.0
BODY_PX = 10.0


def synthetic_table(jump_frame: int = 15) -> TracksTable:
    """Track 0 runs right along y = 50 and track 1 left along y = 52: they cross at frame 20 (x = 60). Track 2
    is born at frame 5 far from them, jumps 5 body lengths at `jump_frame` and is lost at frame 30."""
    rows = []
    for k in range(40):
        rows.append((k, 0, 20.0 + 2 * k, 50.0))
        rows.append((k, 1, 100.0 - 2 * k, 52.0))
        if 5 <= k <= 30:
            rows.append((k, 2, 150.0 + k * 0.5 + (5 * BODY_PX if k >= jump_frame else 0.0), 150.0))
    frame, ids, x, y = (np.array(c) for c in zip(*rows))
    status = np.where((ids == 2) & (frame == 30), "lost", "confirmed")
    nan = np.full(len(frame), np.nan)
    return TracksTable(frame.astype(int), frame / FPS, ids.astype(int), x.astype(float), y.astype(float), nan, nan,
                       status, nan.copy(), ("frame", "time_s", "id", "x_px", "y_px", "status"))


def test_the_crossing_is_found_at_its_closest_frame_and_outranks_births_and_losses():
    moments = find_moments(synthetic_table(), BODY_PX)
    close = [m for m in moments if m.reason == "close"]
    assert len(close) == 1 and close[0].ids == [0, 1] and close[0].frame == 20 and close[0].time_s == 2.0
    # within a body length (2 px apart in y, closing 4 px a frame in x) from frame 18 to 22
    assert "5 frames" in close[0].detail
    jump = [m for m in moments if m.reason == "jump"]
    assert [(m.ids, m.frame) for m in jump] == [([2], 15)] and jump[0].score == pytest.approx(5.05, abs=0.01)
    assert {(m.reason, m.frame) for m in moments if m.ids == [2] and m.reason != "jump"} == {("born", 5), ("lost", 30)}
    assert len(moments) == 4
    order = [m.reason for m in moments]
    assert order.index("close") < order.index("born") and order[0] == "jump"  # 5 body lengths in a frame first
    assert all(a.score >= b.score for a, b in zip(moments, moments[1:]))


def test_no_crossing_without_contact_and_the_body_length_sets_the_contact():
    table = synthetic_table()
    table.y_px[table.track_id == 1] += 30.0  # the two now pass 32 px apart
    assert not [m for m in find_moments(table, BODY_PX) if m.reason == "close"]
    assert [m.frame for m in find_moments(table, 40.0) if m.reason == "close"] == [20]
    with pytest.raises(ValueError, match="body length"):
        find_moments(table, 0.0)


def test_low_confidence_stretches_are_moments_when_the_table_has_confidence():
    table = synthetic_table()
    table.columns = (*table.columns, "confidence")
    table.confidence[:] = 0.9
    table.confidence[(table.track_id == 0) & (table.frame >= 8) & (table.frame <= 10)] = [0.4, 0.2, 0.45]
    low = [m for m in find_moments(table, BODY_PX) if m.reason == "low confidence"]
    assert [(m.ids, m.frame) for m in low] == [([0], 9)] and low[0].score == pytest.approx(1.6)


def test_a_swap_exchanges_the_two_ids_from_its_time_on_only():
    table = synthetic_table()
    corrected = apply_edits(table, [Edit("swap", 2.0, 0, 1)])
    before, after = table.time_s < 2.0, table.time_s >= 2.0
    assert np.array_equal(corrected.track_id[before], table.track_id[before])
    swapped = {0: 1, 1: 0, 2: 2}
    assert np.array_equal(corrected.track_id[after], [swapped[i] for i in table.track_id[after]])
    assert np.array_equal(corrected.x_px, table.x_px)  # the positions stay: the identities move


def test_delete_split_join_and_move_change_only_what_they_name():
    table = synthetic_table()
    deleted = apply_edits(table, [Edit("delete", 1.0, 2)])
    assert deleted.frame[deleted.track_id == 2].max() == 9 and len(deleted) == len(table) - 21
    split = apply_edits(table, [Edit("split", 1.5, 2, new_track_id=7)])
    assert split.frame[split.track_id == 7].min() == 15 and split.frame[split.track_id == 2].max() == 14
    joined = apply_edits(split, [Edit("join", 1.5, 2, 7)])
    assert np.array_equal(joined.track_id, table.track_id)
    moved = apply_edits(table, [Edit("move", 1.0, 0, x_px=33.0, y_px=44.0)])
    changed = np.flatnonzero((moved.x_px != table.x_px) | (moved.y_px != table.y_px))
    assert len(changed) == 1 and moved.frame[changed[0]] == 10 and moved.track_id[changed[0]] == 0
    with pytest.raises(CorrectionError, match="both tracks are present at frame 0"):
        apply_edits(table, [Edit("join", 0.0, 0, 1)])


def test_corrections_apply_in_time_order_each_on_the_ids_the_earlier_ones_leave():
    table = synthetic_table()
    # Track 1 is deleted at 3 s, after a swap at 2 s: the animal labelled 1 from then on is the one first called 0.
    corrected = apply_edits(table, [Edit("delete", 3.0, 1), Edit("swap", 2.0, 0, 1)])
    late = (corrected.time_s >= 3.0) & (corrected.track_id != 2)
    assert set(corrected.track_id[late]) == {0} and np.all(corrected.x_px[late] < 60)  # 1's animal, going left


def test_undo_and_redo_restore_the_tables(tmp_path):
    table = synthetic_table()
    log = CorrectionLog(table)
    log.add(Edit("swap", 2.0, 0, 1, why="crossing"))
    log.add(Edit("delete", 1.0, 2))
    assert len(log.corrected) < len(table)
    assert log.undo().action == "delete"
    swapped = log.corrected
    assert log.undo().action == "swap" and np.array_equal(log.corrected.track_id, table.track_id)
    with pytest.raises(CorrectionError, match="nothing to undo"):
        log.undo()
    assert log.redo().action == "swap" and np.array_equal(log.corrected.track_id, swapped.track_id)


def test_corrections_round_trip_through_the_yaml_the_retracker_reads(tmp_path):
    log = CorrectionLog(synthetic_table())
    for edit in (Edit("swap", 2.0, 0, 1, who="ana", why="ids exchanged at the crossing"),
                 Edit("move", 0.5, 0, x_m=31.5, y_m=77.5, x_px=31.0, y_px=50.0, why="slid off"),
                 Edit("delete", 1.0, 2, why="a speck"), Edit("split", 2.5, 1, why="two animals"),
                 Edit("join", 2.5, 1, 3)):
        log.add(edit)
    assert log.edits[3].new_track_id == 3 and all(e.when.endswith("+00:00") for e in log.edits)
    path = log.save(tmp_path / "corrections.yaml", "made by a test")
    assert [as_dict(e) for e in read_edits(path)] == [as_dict(e) for e in log.edits]  # as_dict: NaN as None
    again = CorrectionLog(synthetic_table())
    assert again.load(path) == 5 and np.array_equal(again.corrected.track_id, log.corrected.track_id)
    tracker = read_corrections(path)  # the re-tracker's reader: move, swap, delete, with the same values
    assert [(c.action, c.from_s, c.track_id, c.other_track_id) for c in tracker] == [
        ("swap", 2.0, 0, 1), ("move", 0.5, 0, -1), ("delete", 1.0, 2, -1)]
    assert tracker[1].position == (31.5, 77.5)


def test_an_older_corrections_file_without_audit_fields_is_read(tmp_path):
    path = tmp_path / "old.yaml"
    path.write_text("corrections:\n  - {action: swap, from_s: 2.0, track_id: 0, other_track_id: 1}\n")
    edits = read_edits(path)
    assert len(edits) == 1 and edits[0].who == "" and edits[0].why == ""


@pytest.mark.parametrize("edit, message", [
    (Edit("swap", 2.0, 0, 9), "no track 9 at or after 2.000 s"),
    (Edit("delete", 3.5, 2), "no track 2 at or after 3.500 s"),  # lost at 3.0 s
    (Edit("swap", 7.0, 0, 1), "7.000 s is outside the recording \\(0.000 s to 3.900 s\\)"),
    (Edit("delete", -1.0, 0), "outside the recording"),
])
def test_bad_corrections_are_refused_and_change_nothing(edit, message, tmp_path):
    log = CorrectionLog(synthetic_table())
    log.add(Edit("swap", 1.0, 0, 1))
    before = log.corrected
    with pytest.raises(CorrectionError, match=message):
        log.add(edit)
    assert len(log.edits) == 1 and log.corrected is before


@pytest.mark.parametrize("text, message", [
    ("corrections:\n  - {action: rename, from_s: 1, track_id: 0}\n", "action 'rename' is not one of"),
    ("corrections:\n  - {action: swap, from_s: 1, track_id: 0}\n", "a swap needs other_track_id"),
    ("corrections:\n  - {action: swap, track_id: 0, other_track_id: 1}\n", "no from_s"),
    ("corrections:\n  - {action: split, from_s: 1, track_id: 0}\n", "split belongs in table_corrections"),
    ("corrections:\n  - {action: swap, from_s: 1, track_id: 0, other_track_id: 9}\n", "no track 9"),
    ("tracks: []\n", "expected a top-level 'corrections:' list"),
])
def test_bad_corrections_files_are_refused_naming_the_entry(text, message, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(CorrectionError, match=message):
        CorrectionLog(synthetic_table()).load(path)


def test_a_tracks_table_is_written_back_byte_for_byte(tmp_path):
    from poulbot.tracking.footage_output import TracksCsv
    from poulbot.tracking.footage_tracking import TrackedFrame, TrackPoint

    table = TracksCsv(tmp_path / "tracks.csv", calibrated=True)
    for k in range(3):
        table.add(TrackedFrame(k, k / FPS, [TrackPoint(0, "confirmed", 10.0 + k, 20.0, 0.1 * k, 0.2),
                                            TrackPoint(3, "tentative", 50.5, 60.25 + k, 0.5, 0.6)]))
    table.close()
    again = write_tracks_csv(read_tracks_csv(tmp_path / "tracks.csv"), tmp_path / "again.csv")
    assert again.read_bytes() == (tmp_path / "tracks.csv").read_bytes()
