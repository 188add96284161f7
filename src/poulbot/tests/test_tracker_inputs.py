"""A frame the tracker cannot use is refused before it changes anything: the tracks, their filters and the
tracker's time stay as they were, and the next good frame goes on from there."""
import numpy as np
import pytest

from poulbot.tracking.tracker import CONFIRMED, ChickTracker, Correction, TrackerInputError

CENTRES = np.array([(1.0, 1.0), (2.0, 1.5)])


def frame(rng):
    points = np.vstack([c + rng.normal(0.0, 0.012, (40, 2)) for c in CENTRES])
    blobs = np.array([(x, y, 240.0, 0.012, 0.0) for x, y in CENTRES])
    return points, np.full(len(points), 6.0), blobs


@pytest.fixture
def tracking():
    rng = np.random.default_rng(1)
    tracker = ChickTracker()
    for i in range(8):
        tracker.update(0.1 * i, *frame(rng))
    assert sum(t.status == CONFIRMED for t in tracker.tracks.values()) == 2
    return tracker, rng


@pytest.mark.parametrize("case, message", [
    ("nan point", "not finite"), ("inf weight", "weights must be finite"), ("negative weight", "non-negative"),
    ("weights short", "80 foreground points but 79 weights"), ("nan blob", "blobs hold 1"),
    ("nan robot", "robot positions hold 1"), ("nan time", "is not a time"), ("older", "older than the last")])
def test_a_bad_frame_changes_nothing(tracking, case, message):
    tracker, rng = tracking
    points, weights, blobs = frame(rng)
    robots, time_s = np.zeros((0, 2)), 0.8
    if case == "nan point":
        points[3, 1] = np.nan
    elif case == "inf weight":
        weights[0] = np.inf
    elif case == "negative weight":
        weights[5] = -1.0
    elif case == "weights short":
        weights = weights[1:]
    elif case == "nan blob":
        blobs[0, 3] = np.nan
    elif case == "nan robot":
        robots = np.array([[np.nan, 1.0]])
    elif case == "nan time":
        time_s = float("nan")
    elif case == "older":
        time_s = 0.3
    state = {i: t.position.copy() for i, t in tracker.tracks.items()}
    particles, last_time = tracker.filters.particles.copy(), tracker.time_s
    with pytest.raises(TrackerInputError, match=message):
        tracker.update(time_s, points, weights, blobs, robots)
    assert tracker.time_s == last_time
    assert np.array_equal(tracker.filters.particles, particles)
    assert {i: t.position.tolist() for i, t in tracker.tracks.items()} == {i: p.tolist() for i, p in state.items()}
    tracks = tracker.update(0.8, *frame(rng))
    assert sorted(np.round(t.position, 1).tolist() for t in tracks if t.status == CONFIRMED) == CENTRES.tolist()


def test_a_correction_that_is_not_a_place_or_time_is_refused(tracking):
    tracker, _ = tracking
    track_id = next(iter(tracker.tracks))
    with pytest.raises(ValueError, match="position must be finite"):
        tracker.correct(Correction("move", 0.8, track_id, position=(np.nan, 1.0)))
    with pytest.raises(ValueError, match="not a time"):
        tracker.correct(Correction("delete", float("inf"), track_id))
    assert tracker.corrections == []
