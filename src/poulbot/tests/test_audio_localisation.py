"""SRP-PHAT localisation on the arena floor: median error against the number of microphones and the in-band
signal-to-noise ratio, in free field and in the reverberant arena (pyroomacoustics' image sources), the
uncertainty's calibration, and pyroomacoustics' SRP-PHAT as a peer on the same calls."""
import numpy as np
import pytest

from poulbot.audio.localisation import SrpPhatLocaliser, pyroomacoustics_srp_phat
from poulbot.audio.calls import DISTRESS, PLEASURE, microphone_ring
from poulbot.audio.simulation import ArrayRenderer, room_impulse_responses, synthesise_call

FS = 48000
BAND_FRACTION = (5000.0 - 2500.0) / (FS / 2)


def _calls(mics, count, noise_rms, seed, impulse_responses=None):
    """(samples, true position, in-band SNR dB at the array) of `count` single calls at random spots; the chick's
    head height varies around the localiser's 5 cm plane."""
    rng = np.random.default_rng(seed)
    for k in range(count):
        position = np.array([rng.uniform(0.1, 2.9), rng.uniform(0.1, 2.9), rng.uniform(0.03, 0.07)])
        wave = synthesise_call(DISTRESS if k % 2 else PLEASURE, FS, rng)
        clean = ArrayRenderer(mics, FS, noise_rms=0.0, impulse_responses=impulse_responses)
        clean.add(wave, position, 0.01)
        x = clean.render(0, int(0.01 * FS) + len(wave) + 1200)
        active = np.sum(x ** 2, axis=1) > 0
        snr = 10 * np.log10(np.mean(x[active] ** 2) / (noise_rms ** 2 * BAND_FRACTION))
        yield x + noise_rms * rng.standard_normal(x.shape).astype(np.float32), position, snr


def _median_error(count_mics, noise_rms, calls=16, seed=0, rooms=False):
    mics = microphone_ring(count_mics)
    localiser = SrpPhatLocaliser(mics, FS)
    rir = room_impulse_responses(mics, FS) if rooms else None
    errors, snrs, mahalanobis = [], [], []
    for x, truth, snr in _calls(mics, calls, noise_rms, seed, rir):
        result = localiser.locate(x)
        snrs.append(snr)
        if result.localised:     # too incoherent a call is reported as not localised (NaN), not guessed
            error = result.position_m[:2] - truth[:2]
            errors.append(np.linalg.norm(error))
            mahalanobis.append(error @ np.linalg.solve(result.covariance_m2, error))
    median = float(np.median(errors)) if errors else np.inf
    return median, len(errors) / calls, float(np.median(snrs)), np.array(mahalanobis)


def test_median_error_against_microphones_and_snr_free_field():
    print("\nfree field: mics, noise rms, median in-band SNR dB, median error cm of the localised, % localised")
    table = {}
    for mics in (4, 6, 8):
        for noise in (0.003, 0.03, 0.1, 0.3):
            error, localised, snr, _ = _median_error(mics, noise)
            table[mics, noise] = error, localised
            print(f"  {mics}  {noise:5.3f}  {snr:6.1f}  {error * 100:7.2f}  {localised * 100:4.0f}")
    assert table[8, 0.003] == (pytest.approx(table[8, 0.003][0]), 1.0)
    assert table[8, 0.003][0] <= 0.10 and table[8, 0.1][0] <= 0.10 and table[8, 0.1][1] >= 0.9
    # noise costs accuracy or calls (not localised), and more microphones buy it back
    assert table[8, 0.1][0] >= table[8, 0.003][0] and table[8, 0.3][1] < 1.0
    assert table[4, 0.3][0] > table[8, 0.3][0]


def test_median_error_in_the_reverberant_arena_with_8_microphones():
    error, localised, snr, mahalanobis = _median_error(8, 0.01, calls=12, seed=1, rooms=True)
    assert localised == 1.0
    print(f"\nreverberant arena, 8 mics: SNR {snr:.1f} dB, median error {error * 100:.2f} cm, "
          f"{np.mean(mahalanobis < 5.99) * 100:.0f} % inside the 95 % ellipse")
    assert error <= 0.10
    # the uncertainty is not wildly over-confident: most errors fall within the 95 % ellipse
    assert np.mean(mahalanobis < 5.99) >= 0.7


def test_pyroomacoustics_peer_agrees_on_a_local_grid():
    mics = microphone_ring(8)
    localiser = SrpPhatLocaliser(mics, FS)
    ours, peer = [], []
    for x, truth, _ in _calls(mics, 4, 0.01, seed=2):
        axis = np.arange(-0.2, 0.2001, 0.01) + 0.0043      # the truth falls between grid points
        gx, gy = np.meshgrid(truth[0] + axis, truth[1] - axis, indexing="ij")
        grid = np.clip(np.column_stack([gx.ravel(), gy.ravel()]), 0.0, 3.0)
        peer.append(np.linalg.norm(pyroomacoustics_srp_phat(x, mics, FS, grid) - truth[:2]))
        ours.append(np.linalg.norm(localiser.locate(x).position_m[:2] - truth[:2]))
    print(f"\nmedian error: ours {np.median(ours) * 100:.2f} cm, pyroomacoustics (1 cm local grid) "
          f"{np.median(peer) * 100:.2f} cm")
    assert np.median(peer) <= 0.03 and np.median(ours) <= 0.03


def test_wrong_channel_count_is_refused_with_the_reason():
    localiser = SrpPhatLocaliser(microphone_ring(8), FS)
    with pytest.raises(ValueError, match=r"expected \(n, 8\)"):
        localiser.locate(np.zeros((4096, 6), np.float32))


def test_silence_is_not_localised():
    localiser = SrpPhatLocaliser(microphone_ring(8), FS)
    result = localiser.locate(np.random.default_rng(0).standard_normal((4096, 8)) * 1e-3)
    assert not result.localised


def test_median_error_with_calibration_errors_in_the_reverberant_arena():
    """What a real arena adds: microphones placed to within 1 cm, the air at 30 C (~349 m/s) where the localiser
    assumes 343 m/s, reflections from the walls and the floor, heads at 3-7 cm."""
    rng = np.random.default_rng(3)
    true_mics = microphone_ring(8)
    localiser = SrpPhatLocaliser(true_mics + rng.normal(0.0, 0.01, true_mics.shape), FS)
    rir = room_impulse_responses(true_mics, FS, temperature_c=30.0)
    errors = [np.inf if not (r := localiser.locate(x)).localised else np.linalg.norm(r.position_m[:2] - p[:2])
              for x, p, _ in _calls(true_mics, 12, 0.01, seed=3, impulse_responses=rir)]
    print(f"\nmics placed to 1 cm, c off by 2 %, reverberant: median error {np.median(errors) * 100:.2f} cm, "
          f"90th percentile {np.percentile(errors, 90) * 100:.2f} cm, {np.isfinite(errors).mean() * 100:.0f} % "
          f"localised")
    assert np.median(errors) <= 0.10
