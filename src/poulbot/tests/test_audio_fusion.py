"""Which chick called: the call's position likelihood against the tracks' uncertainty. With chicks at least
20 cm apart, localised calls from the simulated array name the right track for at least 90 % of the calls."""
import numpy as np
import pytest

from poulbot.audio.fusion import NO_TRACK, CallFusion, TrackEstimate
from poulbot.audio.localisation import SrpPhatLocaliser
from poulbot.audio.calls import DISTRESS, PLEASURE, microphone_ring
from poulbot.audio.simulation import ArrayRenderer, room_impulse_responses, synthesise_call

FS = 48000


def _spread_chicks(rng, count, min_separation_m):
    """`count` chicks at least `min_separation_m` apart, packed in a 0.8 m square (neighbours near the limit)."""
    points = []
    corner = rng.uniform(0.1, 2.1, 2)
    while len(points) < count:
        p = corner + rng.uniform(0.0, 0.8, 2)
        if all(np.linalg.norm(p - q) >= min_separation_m for q in points):
            points.append(p)
    return np.array(points)


@pytest.mark.parametrize("arena", ["free field", "reverberant, mics to 1 cm, 30 C"])
def test_right_chick_named_for_90_percent_of_calls_with_chicks_20_cm_apart(arena):
    rng = np.random.default_rng(7)
    mics = microphone_ring(8)
    fusion = CallFusion()
    if arena == "free field":
        localiser, rir = SrpPhatLocaliser(mics, FS), None
    else:   # the localiser believes microphones misplaced by ~1 cm and 343 m/s; the room is at 30 C
        localiser = SrpPhatLocaliser(mics + rng.normal(0.0, 0.01, mics.shape), FS)
        rir = room_impulse_responses(mics, FS, temperature_c=30.0)
    right = total = 0
    for trial in range(6):
        chicks = _spread_chicks(rng, 8, 0.20)
        # The tracker's estimates: 1.5 cm of error, and a covariance that says so; track ids are not indices.
        tracks = [TrackEstimate(100 + 7 * i, chicks[i] + rng.normal(0, 0.015, 2), np.eye(2) * 0.015 ** 2,
                                velocity_mps=rng.normal(0, 0.05, 2), age_s=0.05) for i in range(len(chicks))]
        for _ in range(8):
            caller = int(rng.integers(len(chicks)))
            renderer = ArrayRenderer(mics, FS, noise_rms=0.003, seed=int(rng.integers(1 << 30)),
                                     impulse_responses=rir)
            wave = synthesise_call(DISTRESS if rng.random() < 0.5 else PLEASURE, FS, rng)
            # the beak, not the body's centre: a couple of cm in some direction, at head height
            mouth = chicks[caller] + rng.normal(0, 0.015, 2)
            renderer.add(wave, (mouth[0], mouth[1], rng.uniform(0.03, 0.07)), 0.01)
            result = localiser.locate(renderer.render(0, len(wave) + 3000))
            attribution = fusion.attribute(result.position_m, result.covariance_m2, tracks)
            right += attribution.likely_track_id == 100 + 7 * caller
            total += 1
            assert abs(sum(attribution.probabilities) - 1.0) < 0.06   # the rest: "none of them"
    print(f"\n{arena}: right chick named for {right}/{total} calls ({right / total * 100:.0f} %)")
    assert right / total >= 0.9


def test_ambiguous_and_absent_callers_are_not_forced_onto_a_track():
    fusion = CallFusion()
    close = [TrackEstimate(1, np.array([1.0, 1.0]), np.eye(2) * 1e-4),
             TrackEstimate(2, np.array([1.03, 1.0]), np.eye(2) * 1e-4)]
    between = fusion.attribute((1.015, 1.0), np.eye(2) * 1e-4, close)
    assert between.likely_track_id == NO_TRACK and abs(between.probabilities[0] - between.probabilities[1]) < 0.05
    far = fusion.attribute((2.5, 2.5), np.eye(2) * 1e-4, close)
    assert far.likely_track_id == NO_TRACK and far.likely_probability < 0.01
    assert fusion.attribute((np.nan, np.nan), np.eye(2), close).likely_track_id == NO_TRACK
    assert fusion.attribute((1.0, 1.0), np.eye(2), []).track_ids == []


def test_a_track_with_a_large_covariance_explains_a_call_it_would_not_otherwise():
    fusion = CallFusion()
    sure = [TrackEstimate(5, np.array([1.0, 1.0]), np.eye(2) * 1e-4)]
    vague = [TrackEstimate(5, np.array([1.0, 1.0]), np.eye(2) * 0.1 ** 2)]
    call = ((1.25, 1.0), np.eye(2) * 1e-4)
    assert fusion.attribute(*call, sure).likely_track_id == NO_TRACK
    assert fusion.attribute(*call, vague).likely_track_id == 5
