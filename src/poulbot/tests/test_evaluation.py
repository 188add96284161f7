"""The evaluation package: the sequence cache, the real-clip builders (the flies' reader, resizing), the
simulator's clump release, the standalone scikit-learn peer and the measured animal size, and plain against
ignore-region scoring."""
import csv
import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is imported (as test_mujoco_arena)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from poulbot.evaluation.accuracy import score  # noqa: E402
from poulbot.evaluation.cache import cache_key, cached, load_sequence, save_sequence  # noqa: E402
from poulbot.evaluation.peers import AnimalSize, StandaloneBayesianMixture, standalone_mixture_tracks  # noqa: E402
from poulbot.evaluation.real_clips import (  # noqa: E402
    FLIES_FOLDER,
    flies_sequence,
    read_fly_reference,
    read_video_frames,
    resize_pixels,
)
from poulbot.evaluation.sequences import Observation, Sequence, TruthFrame  # noqa: E402


def blob_frame(time_s, centres, rng, sigma=3.0, pixels=150):
    """An Observation of Gaussian animals in 1 px bins: each one's points, unit weights, and its blob row."""
    points = np.vstack([c + sigma * rng.standard_normal((pixels, 2)) for c in centres])
    blobs = np.array([(*c, pixels, sigma, 0.0) for c in centres])
    return Observation(time_s, points, np.ones(len(points)), blobs, np.zeros((0, 2)))


def small_sequence(rng, frames=6) -> Sequence:
    observations, truth = [], []
    for k in range(frames):
        centres = np.array([[10.0 + k, 20.0], [60.0, 20.0 + 2 * k]])
        observations.append(blob_frame(0.1 * k, centres, rng))
        truth.append(TruthFrame(np.array([0, 1]), centres, np.ones(2, dtype=bool),
                                np.array([[5.0, 5.0]]), np.array([2.0])))
    return Sequence("two animals", observations, truth, gate_m=5.0)


def test_a_saved_sequence_loads_back_exactly(tmp_path):
    sequence = small_sequence(np.random.default_rng(0))
    sequence.observations[2] = Observation(0.2, np.zeros((0, 2)), np.zeros(0), np.zeros((0, 5)), np.ones((1, 2)))
    save_sequence(sequence, tmp_path / "s.npz")
    loaded = load_sequence(tmp_path / "s.npz")
    assert (loaded.name, loaded.gate_m, len(loaded.observations)) == (sequence.name, sequence.gate_m, 6)
    for mine, theirs in zip(sequence.observations + sequence.truth, loaded.observations + loaded.truth):
        for name, value in vars(mine).items():
            other = getattr(theirs, name)
            assert np.array_equal(np.asarray(value), np.asarray(other)) and np.asarray(value).shape == np.shape(other)
            assert np.asarray(value).dtype == np.asarray(other).dtype, name


def test_the_cache_builds_once_per_key_and_misses_when_an_argument_or_a_source_changes(tmp_path):
    calls = []

    def builder(frames):
        calls.append(frames)
        return small_sequence(np.random.default_rng(frames), frames)

    data = tmp_path / "data.txt"
    data.write_text("one")
    first = cached(builder, [data], folder=tmp_path, frames=3)
    again = cached(builder, [data], folder=tmp_path, frames=3)
    assert calls == [3] and np.array_equal(first.observations[1].points, again.observations[1].points)
    cached(builder, [data], folder=tmp_path, frames=4)  # another argument
    data.write_text("two")  # a source changed
    cached(builder, [data], folder=tmp_path, frames=3)
    assert calls == [3, 4, 3]
    assert cache_key("b", {"frames": 3}, [data]) != cache_key("b", {"frames": 3}, [])


def test_the_cache_folder_follows_poulbot_cache(tmp_path, monkeypatch):
    from poulbot.evaluation.cache import cache_folder

    monkeypatch.setenv("POULBOT_CACHE", str(tmp_path))
    assert cache_folder() == tmp_path / "sequences"


def test_plain_scoring_counts_what_the_ignore_regions_leave_aside():
    """A track in an ignore region (where the reference says nothing) is no error with the regions and a false
    positive plainly; a truth object missed counts in both."""
    truth = TruthFrame(np.array([0, 1]), np.array([[0.0, 0.0], [3.0, 0.0]]), np.ones(2, dtype=bool),
                       np.array([[1.0, 1.0]]), np.array([0.2]))
    empty = Observation(0.0, np.zeros((0, 2)), np.zeros(0), np.zeros((0, 5)), np.zeros((0, 2)))
    sequence = Sequence("t", [empty], [truth], gate_m=0.1)
    tracks = [(np.array([5, 6]), np.array([[0.01, 0.0], [1.05, 1.0]]))]
    with_regions, plain = score(sequence, tracks), score(sequence, tracks, ignore=False)
    assert (with_regions.false_positives, with_regions.misses) == (0, 1)
    assert (plain.false_positives, plain.misses) == (1, 1)
    assert plain.mota < with_regions.mota


def test_the_animal_size_is_measured_from_the_lone_blobs():
    sequence = small_sequence(np.random.default_rng(1))
    size = AnimalSize.from_sequence(sequence, 2)
    assert size.weight_px == 150
    assert size.variance_m2 == pytest.approx(9.0, rel=0.15)  # sigma 3, within 3 sigmas: a little less
    with pytest.raises(ValueError, match="animals must be"):
        AnimalSize.from_sequence(sequence, 0)


def test_the_standalone_mixture_keeps_each_animal_on_its_component():
    rng = np.random.default_rng(2)
    sequence = small_sequence(rng, frames=10)
    tracks = standalone_mixture_tracks(sequence, 2)
    ids_on_first = [int(ids[np.argmin(np.linalg.norm(xy - truth.positions[0], axis=1))])
                    for (ids, xy), truth in zip(tracks, sequence.truth)]
    assert len(set(ids_on_first)) == 1  # the same component all along
    for (ids, xy), truth in zip(tracks, sequence.truth):
        assert len(ids) == 2
        assert np.linalg.norm(xy[:, None] - truth.positions[None], axis=2).min(axis=0).max() < 1.0
    assert score(sequence, tracks).idf1 == 1.0


def test_the_standalone_mixture_reports_nothing_without_foreground_and_keeps_its_state():
    rng = np.random.default_rng(3)
    sequence = small_sequence(rng, frames=2)
    peer = StandaloneBayesianMixture(2, AnimalSize.from_sequence(sequence, 2))
    first = peer.update(sequence.observations[0])
    empty = peer.update(Observation(0.1, np.zeros((0, 2)), np.zeros(0), np.zeros((0, 5)), np.zeros((0, 2))))
    assert len(empty[0]) == 0
    later = peer.update(sequence.observations[1])
    assert sorted(first[0].tolist()) == sorted(later[0].tolist()) == [0, 1]


def test_resized_pixel_coordinates_keep_pixel_centres():
    assert np.allclose(resize_pixels(np.array([[0.0, 9.0]]), 0.5), [[-0.25, 4.25]])
    assert np.allclose(resize_pixels(np.array([[-0.5, 9.5]]), 1.5), [[-0.5, 14.5]])  # image edges stay edges


needs_flies = pytest.mark.skipif(not (FLIES_FOLDER / "video.mp4").is_file(),
                                 reason=f"the flies' video is not at {FLIES_FOLDER}")


@needs_flies
def test_the_flies_video_and_reference_are_read_whole():
    frames, rate_hz = read_video_frames(FLIES_FOLDER / "video.mp4")
    assert len(frames) == 1100 and frames[0].shape == (384, 384) and rate_hz == pytest.approx(15.0)
    reference = read_fly_reference(FLIES_FOLDER / "reference_tracks.csv")
    with open(FLIES_FOLDER / "reference_tracks.csv") as table:
        rows = [r for r in csv.DictReader(table) if r["centroid_x_px"] not in ("", "nan")]
    assert sum(len(ids) for ids, _ in reference.values()) == len(rows)
    assert sorted(reference) == list(range(1100))
    first = [r for r in rows if r["frame"] == "0"]
    ids, xy = reference[0]
    assert ids.tolist() == [int(r["track"]) for r in first]
    assert np.allclose(xy, [[float(r["centroid_x_px"]), float(r["centroid_y_px"])] for r in first])


@needs_flies
def test_resizing_the_flies_scales_the_reference_the_gate_and_the_detections():
    full = flies_sequence(frames=5)
    half = flies_sequence(frames=5, resize=0.5)
    assert half.gate_m == pytest.approx(0.5 * full.gate_m)
    for a, b in zip(full.truth, half.truth):
        assert np.allclose(b.positions, 0.5 * a.positions)
    for a, b in zip(full.observations, half.observations):
        big_a, big_b = a.blobs[a.blobs[:, 2] > 500], b.blobs[b.blobs[:, 2] > 125]
        assert len(big_a) == len(big_b) == 2  # both flies, each one blob
        distance = np.linalg.norm(big_b[:, None, :2] - 0.5 * big_a[None, :, :2], axis=2).min(axis=1)
        assert distance.max() < 2.0  # within 2 px of the full-size centroids, halved
        # A quarter of the pixels, less what the detector's fixed 3x3 opening takes off a smaller blob's edge.
        assert big_b[:, 2].sum() == pytest.approx(0.25 * big_a[:, 2].sum(), rel=0.2)


def test_a_clump_is_released_within_its_radius():
    from poulbot.evaluation.sequences import simulated_sequence

    clump = simulated_sequence(5, 0.2, seed=3, release_radius_m=0.1).truth[0].positions
    spread = simulated_sequence(5, 0.2, seed=3).truth[0].positions  # the default disc grows with the group
    assert np.linalg.norm(clump - clump.mean(axis=0), axis=1).max() <= 0.1 + 0.01
    assert np.linalg.norm(spread - spread.mean(axis=0), axis=1).max() > 0.12
