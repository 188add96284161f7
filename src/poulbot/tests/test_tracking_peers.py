"""The accuracy harness and the peers: the tracker keeps the estimators it is given, splits a clump by its
weight, gives a reappearing chick back its identity; the peers link; ignore regions; FastTrack's reference;
and the real zebrafish frames through our detector and tracker."""
import numpy as np
import pytest

from poulbot.evaluation.accuracy import NEAREST_NEIGHBOUR, clip_trackers, score, without_ignored
from poulbot.evaluation.peers import BlobNearestNeighbourTracker, SklearnMixture, trackpy_tracks
from poulbot.evaluation.real_clips import ZEBRAFISH_FOLDER, read_fasttrack_reference, zebrafish_sequence
from poulbot.evaluation.sequences import Observation, Sequence, TruthFrame
from poulbot.robot.body import ROBOT_RADIUS_M, ROBOT_TOP_HEIGHT_M
from poulbot.tracking.particle_filter import ParticleFilterBank
from poulbot.tracking.tracker import CONFIRMED, ChickTracker, TrackerConfig
from poulbot.tracking.vbgmm import VBGMM

SIGMA = 0.02


def chick_points(centres, rng, per_chick=60):
    """Weighted points of chicks as the detector gives them: 1 cm bins of a Gaussian of a chick's size."""
    points = np.vstack([c + SIGMA * rng.standard_normal((per_chick, 2)) for c in np.reshape(centres, (-1, 2))])
    return np.round(points / 0.01) * 0.01 + 0.005, np.full(len(points), 4.0)


def blobs_for(groups):
    """(B, 5) blob rows: one per group of chick centres (touching chicks make one blob)."""
    rows = []
    for group in groups:
        group = np.reshape(group, (-1, 2))
        rows.append((*group.mean(axis=0), 240.0 * len(group), SIGMA * len(group), 0.0))
    return np.array(rows)


def test_the_tracker_keeps_the_filter_bank_and_mixture_it_is_given():
    # An empty bank has len 0: `filters or default` used to replace it, ignoring the node's alpha/beta/gamma.
    bank = ParticleFilterBank(n_particles=17, alpha_per_s=3.0)
    mixture = VBGMM(chick_sigma_m=0.03)
    tracker = ChickTracker(TrackerConfig(), mixture=mixture, filters=bank)
    assert tracker.filters is bank and tracker.mixture is mixture
    rng = np.random.default_rng(0)
    points, weights = chick_points([[1.0, 1.0]], rng)
    tracker.update(0.0, points, weights, blobs_for([[[1.0, 1.0]]]))
    assert bank.particles.shape == (1, 17, 4)


def test_a_clump_holding_one_chick_more_than_predicted_gets_a_new_track():
    rng = np.random.default_rng(1)
    tracker = ChickTracker()
    pair = np.array([[1.0, 1.0], [1.05, 1.0]])
    for frame in range(6):  # two touching chicks, learnt as two
        points, weights = chick_points(pair, rng)
        # Seen apart at first (two blobs, two births), then touching (one blob).
        tracker.update(0.1 * frame, points, weights, blobs_for([pair]) if frame else blobs_for([pair[:1], pair[1:]]))
    assert sum(t.status == CONFIRMED for t in tracker.tracks.values()) == 2
    trio = np.vstack([pair, [[1.025, 1.045]]])  # a third chick walks into the clump, touching both
    for frame in range(6, 12):
        points, weights = chick_points(trio, rng)
        tracks = tracker.update(0.1 * frame, points, weights, blobs_for([trio]))
    confirmed = [t for t in tracks if t.status == CONFIRMED]
    assert len(confirmed) == 3
    # Each chick has one track, and the two old identities stayed on the two old chicks.
    distance = np.linalg.norm(np.array([t.position for t in confirmed])[:, None] - trio[None], axis=2)
    assert np.all(distance.min(axis=0) < 0.02)
    old = {t.track_id: t.position for t in confirmed if t.track_id < 2}
    assert np.linalg.norm(old[0] - pair[0]) < 0.02 and np.linalg.norm(old[1] - pair[1]) < 0.02


def test_a_chick_reappearing_near_its_coasting_track_gets_its_identity_back():
    rng = np.random.default_rng(2)
    tracker = ChickTracker()
    chicks = np.array([[1.0, 1.0], [2.0, 2.0]])
    for frame in range(5):
        points, weights = chick_points(chicks, rng)
        tracker.update(0.1 * frame, points, weights, blobs_for([chicks[:1], chicks[1:]]))
    for frame in range(5, 15):  # the first chick is hidden for a second
        points, weights = chick_points(chicks[1:], rng)
        tracker.update(0.1 * frame, points, weights, blobs_for([chicks[1:]]))
    back = chicks[0] + [0.12, 0.0]  # it comes back 12 cm from where it went, farther than a correction jump
    points, weights = chick_points(np.vstack([back, chicks[1]]), rng)
    tracks = tracker.update(1.5, points, weights, blobs_for([[back], chicks[1:]]))
    assert sorted(t.track_id for t in tracks) == [0, 1]
    assert np.linalg.norm(tracker.tracks[0].position - back) < 0.02


def test_the_nearest_neighbour_linker_keeps_ids_and_gives_new_ones_beyond_its_gate():
    linker = BlobNearestNeighbourTracker(gate_m=0.05, memory_frames=1)
    blobs = lambda xy: Observation(0.0, np.zeros((0, 2)), np.zeros(0),  # noqa: E731
                                   np.column_stack([xy, np.full(len(xy), 100.0), np.zeros((len(xy), 2))]),
                                   np.zeros((0, 2)))
    ids, _ = linker.update(blobs(np.array([[0.0, 0.0], [1.0, 0.0]])))
    ids2, xy2 = linker.update(blobs(np.array([[1.02, 0.0], [0.03, 0.0]])))
    assert dict(zip(ids2.tolist(), xy2[:, 0].round(2).tolist())) == {ids[0]: 0.03, ids[1]: 1.02}
    ids3, _ = linker.update(blobs(np.array([[0.2, 0.0]])))  # beyond the gate: a new track
    assert ids3.tolist() == [2]


def test_trackpy_links_the_same_blobs_into_the_same_tracks():
    frames = [Observation(0.1 * k, np.zeros((0, 2)), np.zeros(0),
                          np.array([[0.01 * k, 0.0, 100, 0, 0], [1.0, 0.01 * k, 100, 0, 0]]), np.zeros((0, 2)))
              for k in range(5)]
    tracks = trackpy_tracks(frames, search_range_m=0.05, memory_frames=1)
    first = {round(x, 2): i for i, (x, _) in zip(*tracks[0])}
    last = {round(x, 2): i for i, (x, _) in zip(*tracks[-1])}
    assert first[0.0] == last[0.04] and first[1.0] == last[1.0] and first[0.0] != first[1.0]


def test_the_seeded_scikit_learn_mixture_finds_the_same_chicks_as_ours():
    rng = np.random.default_rng(3)
    centres = np.array([[1.0, 1.0], [1.1, 1.0], [1.5, 1.4]])
    points, weights = chick_points(centres, rng)
    seeds = centres + 0.015
    ours = VBGMM(chick_sigma_m=SIGMA).fit(points, weights, seeds)
    theirs = SklearnMixture(VBGMM(chick_sigma_m=SIGMA)).fit(points, weights, seeds)
    assert len(theirs.means_) == len(ours.means_) == 3
    assert np.allclose(theirs.means_, ours.means_, atol=0.005)
    assert np.allclose(theirs.nk_, ours.nk_, rtol=0.05)
    # Their responsibilities for the kept components, as ours (the tracker weighs real foreground with them)
    probe = np.vstack([centres, [[1.05, 1.0]]])
    assert np.allclose(theirs.predict_proba(probe).sum(axis=1), 1.0)
    assert np.allclose(theirs.predict_proba(probe)[:3], ours.predict_proba(probe)[:3], atol=0.02)


def test_tracks_in_an_ignore_region_that_match_no_truth_are_dropped():
    truth = TruthFrame(np.array([0]), np.array([[0.0, 0.0]]), np.array([True]),
                       ignore_centres=np.array([[1.0, 1.0]]), ignore_radii=np.array([0.1]))
    ids, xy = without_ignored(truth, np.array([5, 6, 7]), np.array([[0.01, 0.0], [1.05, 1.0], [2.0, 2.0]]), 0.05)
    assert ids.tolist() == [5, 7]  # the one in the region goes; a plain false positive stays one
    sequence = Sequence("t", [Observation(0.0, np.zeros((0, 2)), np.zeros(0), np.zeros((0, 5)), np.zeros((0, 2)))],
                        [truth], gate_m=0.05)
    result = score(sequence, [(np.array([5, 6, 7]), np.array([[0.01, 0.0], [1.05, 1.0], [2.0, 2.0]]))])
    assert (result.false_positives, result.misses) == (1, 0)


needs_zebrafish = pytest.mark.skipif(not (ZEBRAFISH_FOLDER / "frames").is_dir(),
                                     reason=f"the zebrafish frames are not at {ZEBRAFISH_FOLDER}")


@needs_zebrafish
def test_fasttrack_reference_is_read_by_image_number():
    reference = read_fasttrack_reference(ZEBRAFISH_FOLDER / "reference" / "Tracking_Result" / "tracking.txt")
    assert min(reference) == 0 and max(reference) == 199
    counts = [len(ids) for ids, _ in reference.values()]
    assert 7 <= min(counts) and max(counts) == 14
    ids, pixels = reference[0]
    assert set(ids.tolist()) <= set(range(14)) and np.all((pixels >= 0) & (pixels < 524))


@needs_zebrafish
def test_the_real_zebrafish_through_the_clip_detector_show_the_reference_fish():
    """With only the contrast given (median background, automatic threshold), the detector finds a blob within
    the gate of nearly every fish of FastTrack's reference, and a linker configured from the clip's own blobs
    follows them."""
    sequence = zebrafish_sequence(frames=30)
    found = [np.linalg.norm(t.positions[:, None] - o.blobs[None, :, :2], axis=2).min(axis=1) <= sequence.gate_m
             for o, t in zip(sequence.observations, sequence.truth)]
    assert np.mean(np.concatenate(found)) > 0.97
    linked = score(sequence, clip_trackers(sequence, 14, with_sklearn=False)[NEAREST_NEIGHBOUR](sequence))
    assert linked.mota > 0.9 and linked.idf1 > 0.85


@pytest.mark.parametrize("resolve", [True, False])
def test_identities_handed_over_in_a_contact_are_given_back_by_the_motion(resolve):
    """Two chicks cross head on; while they touch, their identities are handed over (as the mixture may do with
    two look-alike animals in one blob, forced here). With `resolve_crossings` the motion before the contact
    gives them back when they part; without, they stay exchanged."""
    rng = np.random.default_rng(0)
    # Contact within 4 cm, apart beyond 7 cm, for a chick of the tracker's default sizes (0.04 m = 0.44 lengths).
    tracker = ChickTracker(TrackerConfig(resolve_crossings=resolve, contact_distance_lengths=0.44,
                                         separate_distance_lengths=0.77, crossing_margin=0.85))
    handed_over = False
    for k in range(60):
        t = 0.04 * k
        a, b = np.array([0.8 + 0.25 * t, 1.0 + 0.01 * t]), np.array([1.4 - 0.25 * t, 1.0])
        points, weights = chick_points([a, b], rng)
        together = np.linalg.norm(a - b) < 0.08
        tracker.update(t, points, weights, blobs_for([[a, b]] if together else [[a], [b]]))
        if not handed_over and np.linalg.norm(tracker.tracks[0].position - tracker.tracks[1].position) < 0.03:
            tracker._swap_identities(0, 1)
            handed_over = True
    assert handed_over
    first_on_a = np.linalg.norm(tracker.tracks[0].position - a) < 0.03
    assert first_on_a == resolve and tracker.crossings_resolved == int(resolve)


@pytest.mark.parametrize("camera", [(1.5, 1.5, 2.6), None])
def test_a_chick_hidden_by_the_robot_is_looked_for_in_the_robots_shadow(camera):
    """A chick walks behind the robot (on the side away from the camera) and vanishes from the foreground for
    two seconds. Knowing where the camera is, the tracker holds its track where the robot hides the floor from
    the camera (the robot's top projected from the camera to a chick's height, less the robot's body); without
    it, the track coasts on in the chick's last direction, out into the open floor where the chick would show.
    (The robot stands still, so moving hidden chicks with it would hold the track too: that is off here.)"""
    rng = np.random.default_rng(4)
    robot = np.array([[0.6, 0.6]])
    away = (robot[0] - 1.5) / np.linalg.norm(robot[0] - 1.5)
    hidden_at = robot[0] + 0.14 * away  # against the bumper, in the robot's shadow
    tracker = ChickTracker(TrackerConfig(camera_position_m=camera, hidden_follow_robot=False))
    for k in range(30):  # it walks there at 10 cm/s, from 0.3 m away
        chick = hidden_at + np.array([-away[1], away[0]]) * max(0.0, 0.3 - 0.01 * k)
        points, weights = chick_points([chick], rng)
        tracker.update(0.1 * k, points, weights, blobs_for([[chick]]), robot)
    for k in range(30, 50):  # hidden: no foreground at all
        tracks = tracker.update(0.1 * k, np.zeros((0, 2)), np.zeros(0), np.zeros((0, 5)), robot)
    assert tracks[0].status == 2  # coasting, identity kept
    scale = (2.6 - 0.04) / (2.6 - ROBOT_TOP_HEIGHT_M)
    shadow_centre = np.array([1.5, 1.5]) + scale * (robot[0] - 1.5)
    # (1 cm of slack: the mean of particles held on the region's curved edges lies a little inside the curve)
    in_shadow = (np.linalg.norm(tracks[0].position - shadow_centre) <= scale * ROBOT_RADIUS_M + 0.01
                 and np.linalg.norm(tracks[0].position - robot[0]) >= ROBOT_RADIUS_M + 0.03 - 0.01)
    assert in_shadow == (camera is not None), tracks[0].position
    if camera is not None:
        assert np.linalg.norm(tracks[0].position - hidden_at) < 0.1


@pytest.mark.parametrize("impute", [True, False])
def test_a_chick_half_under_the_robots_mask_keeps_its_own_track_beside_a_mate(impute):
    """Two chicks walk up to the robot, converging, and stay side by side pressed against its far side (away
    from the camera), where its mask covers half of the nearer one. With the mask's part of each predicted
    chick imputed, the sliver's track stays on the chick (its median error under 1.5 cm, as its mate's);
    without, the mixture measures the centre of the sliver, about 2 cm off the robot."""
    from poulbot.tracking.occlusion import RobotOcclusion

    rng = np.random.default_rng(7)
    camera = (1.5, 1.5, 2.6)
    robot = np.array([[0.6, 0.6]])
    away = (robot[0] - 1.5) / np.linalg.norm(robot[0] - 1.5)
    side = np.array([-away[1], away[0]])
    final = [robot[0] + 0.15 * away, robot[0] + 0.19 * away + 0.045 * side]  # at the bumper, its mate 6 cm off
    occlusion = RobotOcclusion(camera)
    # These chicks are exact Gaussians: the prior's spread is theirs (prior_sigma_scale 1; real chicks, flatter
    # than a Gaussian, take the default).
    tracker = ChickTracker(TrackerConfig(camera_position_m=camera, impute_masked=impute, prior_sigma_scale=1.0))
    first_ids, errors = None, []
    for k in range(60):
        approach = max(0.0, 1.0 - k / 20)  # about 10 cm/s, then still from k = 20
        chicks = [c + approach * (0.2 * away + sign * 0.1 * side) for c, sign in zip(final, (-1, 1))]
        points, weights = chick_points(chicks, rng)
        shown = ~occlusion.hidden(points, robot)
        blobs = blobs_for([chicks] if approach < 0.5 else [[c] for c in chicks])
        tracks = [t for t in tracker.update(0.1 * k, points[shown], weights[shown], blobs, robot)
                  if t.status == CONFIRMED or t.status == 2]
        if k == 5:  # both chicks apart and in full view
            first_ids = [min(tracks, key=lambda t: np.linalg.norm(t.position - c)).track_id for c in chicks]
            assert len(set(first_ids)) == 2
        if k >= 30:
            by_id = {t.track_id: t for t in tracks}
            errors.append([np.linalg.norm(by_id[i].position - c) if i in by_id and by_id[i].status == CONFIRMED
                           else np.inf for i, c in zip(first_ids, chicks)])
    masked = occlusion.hidden(final[0] + SIGMA * rng.standard_normal((2000, 2)), robot).mean()
    assert 0.4 < masked < 0.7  # about half of the nearer chick is under the mask
    errors = np.array(errors)  # inf where the chick's first track is not confirmed
    median, held = np.median(errors, axis=0), np.mean(errors < 0.025, axis=0)
    assert median[1] < 0.015 and held[1] == 1.0, (median, held)  # the mate, in full view
    if impute:
        assert median[0] < 0.015 and held[0] >= 0.8, (median, held)
    else:
        assert median[0] > 0.018, (median, held)


def test_pooled_runs_score_as_one_run_with_no_identity_across_runs():
    """Two runs whose truth and track ids are the same numbers: pooled, a track of run 1 never counts as the
    same identity as run 2's, so a tracker perfect in each run is perfect over both, and one identity switch
    in one run is one switch in the pool; the pooled clock runs on a frame apart."""
    from poulbot.evaluation.accuracy import pooled

    def run(swap_at):
        positions = np.array([[0.0, 0.0], [1.0, 0.0]])
        observations = [Observation(0.1 * k, np.zeros((0, 2)), np.zeros(0), np.zeros((0, 5)), np.zeros((0, 2)))
                        for k in range(10)]
        truth = [TruthFrame(np.array([0, 1]), positions, np.ones(2, bool)) for _ in range(10)]
        tracks = [(np.array([5, 6]) if k < swap_at else np.array([6, 5]), positions) for k in range(10)]
        return Sequence("two chicks", observations, truth, 0.05), tracks

    sequence, tracks = pooled([run(99), run(99)])
    assert len(sequence.truth) == 20 and sequence.duration_s == pytest.approx(1.9)
    perfect = score(sequence, tracks)
    assert perfect.mota == 1.0 and perfect.idf1 == 1.0 and perfect.id_switches == 0
    one_swap = score(*pooled([run(99), run(5)]))
    assert one_swap.id_switches == 2  # both chicks change track once, in the second run only
    assert one_swap.id_switches == score(*run(5)).id_switches


def test_two_chicks_half_under_the_robots_mask_side_by_side_keep_their_tracks():
    """Two chicks walk up to the robot's far side and stay there side by side, both about half under its mask:
    together they show about one chick's weight. They keep two tracks, each on its chick, with no exchange."""
    from poulbot.tracking.occlusion import RobotOcclusion

    rng = np.random.default_rng(11)
    camera = (1.5, 1.5, 2.6)
    robot = np.array([[0.6, 0.6]])
    away = (robot[0] - 1.5) / np.linalg.norm(robot[0] - 1.5)
    side = np.array([-away[1], away[0]])
    final = [robot[0] + 0.15 * away + 0.028 * side, robot[0] + 0.15 * away - 0.028 * side]  # 5.6 cm apart
    occlusion = RobotOcclusion(camera)
    tracker = ChickTracker(TrackerConfig(camera_position_m=camera))
    first_ids, errors = None, []
    for k in range(60):
        approach = max(0.0, 1.0 - k / 20)
        chicks = [c + approach * (0.2 * away + sign * 0.1 * side) for c, sign in zip(final, (1, -1))]
        points, weights = chick_points(chicks, rng)
        shown = ~occlusion.hidden(points, robot)
        blobs = blobs_for([chicks] if approach < 0.5 else [[c] for c in chicks])
        tracks = {t.track_id: t for t in tracker.update(0.1 * k, points[shown], weights[shown], blobs, robot)
                  if t.status in (CONFIRMED, 2)}
        if k == 5:
            first_ids = [min(tracks.values(), key=lambda t: np.linalg.norm(t.position - c)).track_id for c in chicks]
            assert len(set(first_ids)) == 2
        if k >= 30:
            errors.append([np.linalg.norm(tracks[i].position - c) if i in tracks else np.inf
                           for i, c in zip(first_ids, chicks)])
    masked = occlusion.hidden(final[0] + SIGMA * rng.standard_normal((2000, 2)), robot).mean()
    assert 0.4 < masked < 0.7
    errors = np.array(errors)
    assert np.all(np.median(errors, axis=0) < 0.015) and np.all(np.mean(errors < 0.025, axis=0) >= 0.8), errors


@pytest.mark.parametrize("follow", [True, False])
def test_a_hidden_chick_moves_with_the_robot_it_follows(follow):
    """A chick pressed against the robot's far side (away from the camera) vanishes entirely into its shadow
    and follows it for 5 s at 8 cm/s, keeping its pace (so the tracker is told so: `hidden_follow_fraction` 1;
    a trailing chick, the default's case, is test_a_hidden_chick_trails_the_robot_along_its_bumper's). Moving
    hidden chicks with the robot, the track stays within 1.5 cm of it; without, its cloud falls back to the
    shadow's trailing edge, over 3 cm behind."""
    rng = np.random.default_rng(3)
    camera = (1.5, 1.5, 2.6)
    away = (np.array([0.8, 0.45]) - 1.5) / np.linalg.norm(np.array([0.8, 0.45]) - 1.5)
    tracker = ChickTracker(TrackerConfig(camera_position_m=camera, hidden_follow_robot=follow,
                                         hidden_follow_fraction=1.0))
    errors = []
    for k in range(70):
        robot = np.array([[0.5 + 0.008 * k, 0.45]])
        chick = robot[0] + 0.13 * away
        points, weights = chick_points([chick], rng)
        if k < 20:  # in view (as when it came round the robot)
            tracks = tracker.update(0.1 * k, points, weights, blobs_for([[chick]]), robot)
        else:  # wholly hidden: no foreground at all
            tracks = tracker.update(0.1 * k, np.zeros((0, 2)), np.zeros(0), np.zeros((0, 5)), robot)
            assert len(tracks) == 1 and tracks[0].status == 2  # coasting, its identity kept
            errors.append(np.linalg.norm(tracks[0].position - chick))
    if follow:
        assert max(errors) < 0.015, max(errors)
    else:
        assert errors[-1] > 0.03, errors[-1]


@pytest.mark.parametrize("rounds", [3, 1])
def test_a_chick_sliding_along_the_robot_nearly_all_under_its_mask_is_followed_by_its_sliver(rounds):
    """A chick walks up to the robot's far side, where its mask hides about 90% of it, and slides along the
    bumper at 3 cm/s. Re-centring the imputed part on the fitted component (EM rounds), the track follows the
    sliver: median error under 3.5 cm over five runs; imputing around the prediction only, the imputed part
    holds the track back, over 4 cm."""
    from poulbot.tracking.occlusion import RobotOcclusion

    camera = (1.5, 1.5, 2.6)
    occlusion = RobotOcclusion(camera)
    robot = np.array([[0.6, 0.6]])
    away = (robot[0] - 1.5) / np.linalg.norm(robot[0] - 1.5)
    side = np.array([-away[1], away[0]])
    errors, shown_fraction = [], []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        tracker = ChickTracker(TrackerConfig(camera_position_m=camera, impute_rounds=rounds,
                                             hidden_follow_robot=False))
        for k in range(60):
            chick = robot[0] + 0.12 * away + (0.03 + 0.25 * max(0.0, 1.0 - k / 20) - 0.003 * max(0, k - 25)) * side
            points, weights = chick_points([chick], rng)
            shown = ~occlusion.hidden(points, robot)
            tracks = tracker.update(0.1 * k, points[shown], weights[shown], blobs_for([[chick]]), robot)
            if k >= 30:
                errors.append(np.linalg.norm(tracks[0].position - chick))
                shown_fraction.append(shown.mean())
    assert 0.05 < np.mean(shown_fraction) < 0.2
    if rounds > 1:
        assert np.median(errors) < 0.035, np.median(errors)
    else:
        assert np.median(errors) > 0.04, np.median(errors)


@pytest.mark.parametrize("spacing", [0.75, 0.0])  # in body lengths: 0.75 is about 6 cm for these chicks
def test_unseen_chicks_beside_the_robot_keep_a_chicks_width_from_their_mates(spacing):
    """Two chicks cannot overlap. Two chicks pressed side by side against the robot's far side are tracked, then
    both vanish into its shadow; their tracks are put 1 cm apart (as when hidden tracks slide onto one
    another). With `hidden_spacing_lengths`, one frame later they are a chick's width apart, each moved half way;
    without, they stay on top of one another. A third chick in view beside them keeps its track."""
    rng = np.random.default_rng(5)
    camera = (1.5, 1.5, 2.6)
    robot = np.array([[0.6, 0.45]])
    away = (robot[0] - 1.5) / np.linalg.norm(robot[0] - 1.5)
    side = np.array([-away[1], away[0]])
    hidden = [robot[0] + 0.13 * away + 0.035 * s * side for s in (-1, 1)]
    seen = robot[0] + 0.21 * away + 0.08 * side  # outside the shadow
    tracker = ChickTracker(TrackerConfig(camera_position_m=camera, hidden_follow_robot=False,
                                         hidden_spacing_lengths=spacing))
    for k in range(10):
        points, weights = chick_points([*hidden, seen], rng)
        tracks = tracker.update(0.1 * k, points, weights, blobs_for([[c] for c in (*hidden, seen)]), robot)
    by_chick = [min(tracks, key=lambda t, c=c: np.linalg.norm(t.position - c)).track_id for c in (*hidden, seen)]
    assert len(set(by_chick)) == 3
    middle = robot[0] + 0.13 * away
    tracker.filters.set_position(by_chick[0], middle - 0.005 * side)
    tracker.filters.set_position(by_chick[1], middle + 0.005 * side)
    points, weights = chick_points([seen], rng)
    tracks = {t.track_id: t for t in tracker.update(1.0, points, weights, blobs_for([[seen]]), robot)}
    a, b = tracks[by_chick[0]].position, tracks[by_chick[1]].position
    if spacing:  # the spacing in the body lengths the tracker learnt (these chicks: about 8 cm)
        assert np.linalg.norm(a - b) > 0.95 * spacing * tracker.length_m, (np.linalg.norm(a - b), tracker.length_m)
        assert np.linalg.norm((a + b) / 2 - middle) < 0.01  # each moved half of the way
        assert (a - b) @ side < 0  # and each kept its side
    else:
        assert np.linalg.norm(a - b) < 0.03
    assert np.linalg.norm(tracks[by_chick[2]].position - seen) < 0.02


def test_switches_are_told_apart_by_where_they_happen():
    """One switch each while hidden by the robot, just out of hiding, beside the robot and far from all, and
    two between touching mates: each is counted in its own context, all of them in the score's total."""
    from poulbot.evaluation.accuracy import switch_contexts

    robot = np.array([[1.0, 1.0]])
    positions = np.array([[1.13, 1.0], [2.0, 2.0], [2.06, 2.0], [0.5, 2.5], [1.0, 1.2]])
    observations, truth, tracks = [], [], []
    for k in range(30):
        observations.append(Observation(0.1 * k, np.zeros((0, 2)), np.zeros(0), np.zeros((0, 5)), robot))
        truth.append(TruthFrame(np.arange(5), positions, np.array([not 5 <= k <= 14, True, True, True, True])))
        ids = [10 if k < 10 else (11 if k < 20 else 12),  # hidden at 10, out of hiding for 0.6 s at 20
               20 if k < 8 else 21, 21 if k < 8 else 20,  # two mates 6 cm apart exchange tracks at 8
               30 if k < 12 else 31,  # alone, at 12
               40 if k < 25 else 41]  # 20 cm from the robot, at 25
        tracks.append((np.array(ids), positions))
    sequence = Sequence("contexts", observations, truth, 0.05)
    counts = switch_contexts(sequence, tracks)
    assert counts == {"hidden by a robot": 1, "out of hiding": 1, "beside a robot": 1, "beside a mate": 2,
                      "elsewhere": 1}
    assert sum(counts.values()) == score(sequence, tracks).id_switches
    later = switch_contexts(sequence, tracks, recent_s=0.5)  # 0.6 s out of hiding is then beside the robot
    assert later["out of hiding"] == 0 and later["beside a robot"] == 2


@pytest.mark.parametrize("relative_time_s", [2.5, 0.0])
def test_a_hidden_chick_keeps_its_motion_along_the_robot_for_a_while(relative_time_s):
    """A chick follows the robot (8 cm/s) pressed against its far side and slides along the bumper at 3 cm/s
    relative to it; then it vanishes into the robot's shadow and slides on for 1.5 s. Its hidden particles
    take the robot's velocity plus its own relative velocity of the last second in view, fading over
    `hidden_relative_time_s`: the track ends within 2.5 cm of the chick; with the robot's velocity alone, it is
    left where the chick vanished, over 3.5 cm behind."""
    rng = np.random.default_rng(8)
    camera = (1.5, 1.5, 2.6)
    away = (np.array([0.5, 0.45]) - 1.5) / np.linalg.norm(np.array([0.5, 0.45]) - 1.5)
    side = np.array([-away[1], away[0]])
    # The chick keeps the robot's pace: the robot's whole velocity, plus the relative motion when the option is on.
    tracker = ChickTracker(TrackerConfig(camera_position_m=camera, hidden_relative_time_s=relative_time_s,
                                         hidden_follow_fraction=1.0))
    for k in range(36):
        t = 0.1 * k
        robot = np.array([[0.5 + 0.08 * t, 0.45]])
        chick = robot[0] + 0.13 * away + (-0.09 + 0.03 * t) * side
        if k < 21:  # in view (as when it came round the robot)
            points, weights = chick_points([chick], rng)
            tracks = tracker.update(t, points, weights, blobs_for([[chick]]), robot)
        else:  # wholly hidden: no foreground at all
            tracks = tracker.update(t, np.zeros((0, 2)), np.zeros(0), np.zeros((0, 5)), robot)
            assert len(tracks) == 1 and tracks[0].status == 2  # coasting, its identity kept
    error = np.linalg.norm(tracks[0].position - chick)
    if relative_time_s:
        assert error < 0.025, error
    else:
        assert error > 0.035, error


@pytest.mark.parametrize("follow_fraction", [0.85, 1.0])
def test_a_hidden_chick_trails_the_robot_along_its_bumper(follow_fraction):
    """A chick follows the robot (10 cm/s) pressed against the side away from the camera, keeping 85% of the
    robot's speed, so that it slides back along the bumper at 1.5 cm/s; in the robot's shadow for its last 2.5 s.
    Hidden particles that keep `hidden_follow_fraction` = 0.85 of the robot's velocity are pushed round the
    bumper by the robot's body as it draws ahead, as the chick is: the track ends within 1.5 cm of it. Taking the
    robot's whole velocity, the track stays where the chick vanished relative to the robot, over 2.5 cm ahead."""
    rng = np.random.default_rng(3)
    camera = (1.5, 1.5, 2.6)
    away = (np.array([0.6, 0.5]) - 1.5) / np.linalg.norm(np.array([0.6, 0.5]) - 1.5)
    ahead = np.array([-away[1], away[0]])
    tracker = ChickTracker(TrackerConfig(camera_position_m=camera, hidden_follow_fraction=follow_fraction))
    start = np.array([0.6, 0.5])
    for k in range(46):
        t = 0.1 * k
        robot = start + 0.10 * t * ahead
        lag = 0.015 * t  # the chick's position along the robot's path, behind it
        along = 0.02 - lag
        chick = robot + np.sqrt(max(0.13 ** 2 - along ** 2, 0.0)) * away + along * ahead  # on the bumper
        if k < 21:
            points, weights = chick_points([chick], rng)
            tracks = tracker.update(t, points, weights, blobs_for([[chick]]), robot[None])
        else:
            tracks = tracker.update(t, np.zeros((0, 2)), np.zeros(0), np.zeros((0, 5)), robot[None])
            assert len(tracks) == 1 and tracks[0].status == 2 and tracks[0].hidden
    error = np.linalg.norm(tracks[0].position - chick)
    if follow_fraction < 1:
        assert error < 0.015, error  # 0.3-0.5 cm over eight rng seeds
    else:
        assert error > 0.025, error  # 3.2-3.9 cm
