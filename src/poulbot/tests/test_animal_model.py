"""The animal model learnt from the blobs (a clump at start, animals of two sizes, a growing animal, units), and
the tracker with a known number of animals: a clump split into its animals from the first frame, never more
tracks than animals, a lost animal found again under its own identity."""
import numpy as np
import pytest

from poulbot.tracking.animal_model import AnimalModel, MotionModel
from poulbot.tracking.tracker import CONFIRMED, LOST, ChickTracker, TrackerConfig


def animal_pixels(centre, length, width, rng, angle=0.0):
    """The pixels (unit weight) of a uniform ellipse of `length` x `width`, on the image's grid (1/40 of the
    length a pixel)."""
    step = length / 40.0
    grid = np.stack(np.meshgrid(np.arange(-length, length, step), np.arange(-length, length, step)), -1).reshape(-1, 2)
    c, s = np.cos(angle), np.sin(angle)
    local = grid @ np.array([[c, -s], [s, c]])
    inside = (local[:, 0] / (length / 2)) ** 2 + (local[:, 1] / (width / 2)) ** 2 <= 1.0
    return np.round((np.asarray(centre) + grid[inside]) / step) * step


def blob(points, weights):
    """A blob row (x, y, weight, major sigma, angle) from its points."""
    mean = np.average(points, axis=0, weights=weights)
    cov = np.cov((points - mean).T, aweights=weights)
    values, vectors = np.linalg.eigh(cov)
    return (*mean, weights.sum(), np.sqrt(values[-1]), np.arctan2(vectors[1, -1], vectors[0, -1]))


def scene(centres, length, width, rng, clumps=()):
    """Foreground points, weights and blobs of lone animals at `centres`, and of each clump (a list of centres
    whose animals make one blob)."""
    points, blobs = [], []
    for group in [[c] for c in centres] + [list(c) for c in clumps]:
        parts = np.vstack([animal_pixels(c, length, width, rng, rng.uniform(0, np.pi)) for c in group])
        points.append(parts)
        blobs.append(blob(parts, np.ones(len(parts))))
    points = np.vstack(points)
    return points, np.ones(len(points)), np.array(blobs)


def test_a_lone_animal_is_measured_in_the_camera_s_unit():
    rng = np.random.default_rng(1)
    for unit in (1.0, 0.005):  # pixels, or metres at 5 mm a pixel
        model = AnimalModel()
        for k in range(5):
            points, weights, blobs = scene(np.array([[0, 0], [100, 0], [0, 100]]) * unit, 30 * unit, 8 * unit, rng)
            model.update(0.1 * k, points, weights, blobs)
        assert model.ready
        # A uniform ellipse of length l has a major sigma of l / 4: the model's length is the animal's.
        assert model.length_ == pytest.approx(30 * unit, rel=0.05)
        assert model.sigma_ == pytest.approx(np.sqrt(30 * 8) / 4 * unit, rel=0.08)
        assert model.weight_ == pytest.approx(weights.sum() / 3, rel=0.05)


def test_a_clump_at_start_is_weighed_right_with_the_number_of_animals_known():
    rng = np.random.default_rng(2)
    clump = [np.array([0, 0]) + rng.uniform(-20, 20, 2) for _ in range(8)]
    points, weights, blobs = scene(np.zeros((0, 2)), 30, 8, rng, clumps=[clump])
    lone = scene(np.array([[0.0, 0.0]]), 30, 8, rng)[1].sum()
    known = AnimalModel(animals=8)
    known.update(0.0, points, weights, blobs)
    # The clump's pixels overlap where animals lie on each other: at most 8 lone animals' weight, not 1.
    assert 0.6 * lone < known.weight_ <= 1.05 * lone
    unknown = AnimalModel()
    unknown.update(0.0, points, weights, blobs)
    assert unknown.weight_ > 4 * lone  # without N a clump looks like one big animal (the docstring says so)


def test_animals_of_two_sizes_give_the_commoner_size_and_the_tracker_does_not_split_the_big_one():
    rng = np.random.default_rng(3)
    small = np.array([[0, 0], [200, 0], [0, 200]], dtype=float)
    big = np.array([[200.0, 200.0]])
    tracker = ChickTracker(TrackerConfig())
    for k in range(30):
        drift = np.array([k * 0.5, 0.0])
        p1, w1, b1 = scene(small + drift, 30, 8, rng)
        p2, w2, b2 = scene(big + drift, 60, 16, rng)  # four times the weight
        tracks = tracker.update(0.1 * k, np.vstack([p1, p2]), np.concatenate([w1, w2]), np.vstack([b1, b2]))
    assert tracker.animal.weight_ == pytest.approx(w1.sum() / 3, rel=0.1)
    confirmed = [t for t in tracks if t.status == CONFIRMED]
    near_big = [t for t in confirmed if np.linalg.norm(t.position - (big[0] + drift)) < 30]
    assert len(near_big) == 1, "the big animal is one animal once its own weight is known"


def test_a_growing_animal_is_followed_within_the_model_s_memory():
    rng = np.random.default_rng(4)
    model = AnimalModel(memory_s=5.0)
    centres = np.array([[0, 0], [100, 0], [0, 100], [100, 100]], dtype=float)
    for k in range(200):  # 20 s, the animals' length growing from 30 to 45
        length = 30 + 15 * k / 199
        model.update(0.1 * k, *scene(centres, length, length / 4, rng))
    assert model.length_ == pytest.approx(length, rel=0.1)  # not the 30 it started at
    assert model.weight_ == pytest.approx(scene(centres[:1], length, length / 4, rng)[1].sum(), rel=0.15)


def test_given_sizes_win_over_the_learnt_ones():
    rng = np.random.default_rng(5)
    model = AnimalModel(weight=500.0, length=12.0)
    model.update(0.0, *scene(np.array([[0.0, 0.0]]), 30, 8, rng))
    assert model.weight_ == 500.0 and model.length_ == 12.0


def test_with_the_number_known_a_clump_is_split_from_the_first_frame_and_never_over_it():
    rng = np.random.default_rng(6)
    centres = np.array([[x, y] for x in (0.0, 26.0, 52.0) for y in (0.0, 12.0)])  # six animals touching
    tracker = ChickTracker(TrackerConfig(animals=6))
    for k in range(8):
        tracks = tracker.update(0.1 * k, *scene(np.zeros((0, 2)), 30, 10, rng, clumps=[centres + rng.normal(0, 0.3, 2)]))
        live = [t for t in tracks if t.status != LOST]
        assert len(live) <= 6
    confirmed = [t for t in tracks if t.status == CONFIRMED]
    assert len(confirmed) == 6
    distance = np.linalg.norm(np.array([t.position for t in confirmed])[:, None] - centres[None], axis=2)
    assert np.all(distance.min(axis=0) < 8.0), "each animal of the clump has a track on it"
    without = ChickTracker(TrackerConfig())
    for k in range(8):
        tracks = without.update(0.1 * k, *scene(np.zeros((0, 2)), 30, 10, rng, clumps=[centres]))
    assert sum(t.status == CONFIRMED for t in tracks) < 6  # unknown N: the clump is weighed as one animal


def test_with_the_number_known_a_lost_animal_comes_back_under_its_own_identity():
    rng = np.random.default_rng(7)
    centres = np.array([[0.0, 0.0], [200.0, 0.0]])
    tracker = ChickTracker(TrackerConfig(animals=2, coast_timeout_s=0.5))
    time_s = 0.0
    for _ in range(10):
        tracks = tracker.update(time_s, *scene(centres, 30, 8, rng))
        time_s += 0.1
    ids = {tuple(np.round(t.position, -2)): t.track_id for t in tracks if t.status == CONFIRMED}
    assert len(ids) == 2
    for _ in range(10):  # the second animal leaves the view for a second: its track is lost
        tracks = tracker.update(time_s, *scene(centres[:1], 30, 8, rng))
        time_s += 0.1
    assert sum(t.status == LOST for t in tracks) == 1
    back = centres[1] + np.array([60.0, 40.0])  # it comes back elsewhere
    for _ in range(5):
        tracks = tracker.update(time_s, *scene(np.vstack([centres[:1], back]), 30, 8, rng))
        time_s += 0.1
    assert len(tracker.tracks) == 2, "no new identity: the lost track took the animal back"
    returned = [t for t in tracks if np.linalg.norm(t.position - back) < 8.0]
    assert len(returned) == 1 and returned[0].status == CONFIRMED
    assert returned[0].track_id == ids[(200.0, 0.0)]


@pytest.mark.parametrize("jitter", [0.0, 0.01])
def test_the_motion_model_measures_the_velocity_diffusion_not_the_sightings_jitter(jitter):
    rng = np.random.default_rng(8)
    motion = MotionModel(min_samples=100)
    dt, q = 0.1, 0.5  # a random walk in velocity: per axis, velocity variance grows by q dt each step
    velocity, position = np.zeros((20, 2)), np.zeros((20, 2))
    for k in range(100):
        velocity += rng.normal(0.0, np.sqrt(q * dt), velocity.shape)
        position += velocity * dt
        seen = position + rng.normal(0.0, jitter, position.shape)  # jitter alone: 6 j^2 / dt^3 = 0.6
        motion.update(k * dt, range(20), seen * 2.0, length=2.0)
    assert motion.diffusion_ == pytest.approx(q, rel=0.25)


def test_smooth_motion_seen_with_jitter_reads_as_almost_no_diffusion():
    rng = np.random.default_rng(9)
    motion = MotionModel(min_samples=100)
    for k in range(100):  # constant velocity, sightings jittered by 3 % of a body
        motion.update(k * 0.1, range(20), np.full((20, 2), 0.05 * k) + rng.normal(0.0, 0.03, (20, 2)), length=1.0)
    assert motion.diffusion_ < 0.1 * 6 * 0.03 ** 2 / 0.1 ** 3  # a tenth of what the jitter alone would read as
