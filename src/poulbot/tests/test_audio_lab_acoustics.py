"""The arena's sound beyond the calls (issue 24, item 3): image-source responses at the 1/r law whatever
pyroomacoustics' own scaling; a steady motor whine in the band is noise to the detector, not a call, while calls
over it are found; the localiser finds a call beside a louder steady whine from elsewhere; the presets' acoustics."""
import numpy as np
import pytest

from poulbot.audio.calls import DISTRESS, PLEASURE, microphone_ring
from poulbot.audio.detection import detect_calls
from poulbot.audio.evaluation import matched_calls, score_detections
from poulbot.audio.localisation import SrpPhatLocaliser
from poulbot.audio.simulation import (
    Acoustics,
    ArrayRenderer,
    CallPolicy,
    material_absorption,
    motor_noise,
    room_impulse_responses,
    simulate_recording,
    synthesise_call,
)
from poulbot.sim.presets import preset_acoustics

FS = 48000
MICS = microphone_ring(8)


def test_the_direct_path_keeps_the_one_over_r_law():
    source = np.array([1.2, 0.8, 0.05])
    responses = room_impulse_responses(MICS, FS, max_order=0)(source)
    distance = np.linalg.norm(MICS - source, axis=1)
    # the fractional-delay filter's taps sum to its gain: 1 / r within a few %
    np.testing.assert_allclose(responses.sum(axis=1) * distance, 1.0, atol=0.1)


def test_materials_absorb_what_their_table_says_in_the_calls_band():
    assert material_absorption("wood_16mm") == pytest.approx(0.075)
    assert material_absorption("hard_surface") < material_absorption("wood_16mm")
    with pytest.raises(ValueError, match="unknown material"):
        material_absorption("cardboard_dreams")


def _whine(seconds: float, position, level: float, renderer: ArrayRenderer):
    acoustics = Acoustics(motor_rms_at_1m=level)
    rng = np.random.default_rng(5)
    for k in range(int(seconds / 0.1)):
        renderer.add(motor_noise(0.08, k * 0.1, 0.1, acoustics, FS, rng), position, k * 0.1)


def test_a_steady_motor_whine_is_noise_and_calls_over_it_are_found():
    renderer = ArrayRenderer(MICS, FS, noise_rms=0.001, seed=1)
    # the lab preset's whine, the robot 0.5 m from the caller, starting at once, for the whole 12 s
    _whine(12.0, (1.1, 1.8, 0.02), preset_acoustics("lab").motor_rms_at_1m, renderer)
    rng = np.random.default_rng(2)
    calls = []
    for k, start in enumerate(np.arange(3.0, 11.5, 0.7)):
        call_type = DISTRESS if k % 2 else PLEASURE
        wave = synthesise_call(call_type, FS, rng)
        renderer.add(wave, (0.8, 2.2, 0.05), start)
        calls.append(type("Call", (), {"start_s": start, "duration_s": len(wave) / FS, "call_type": call_type})())
    samples = renderer.render(0, 12 * FS)
    detections = detect_calls(samples, FS)
    settled = [d for d in detections if d.start_index > 2.0 * FS]   # the noise window has filled
    score = score_detections(settled, calls, FS)
    assert score.recall >= 0.9 and score.precision >= 0.9
    assert score.type_accuracy >= 0.9


def test_a_call_is_localised_beside_a_louder_steady_whine():
    renderer = ArrayRenderer(MICS, FS, noise_rms=0.001, seed=3)
    _whine(1.0, (2.2, 1.0, 0.02), 0.05, renderer)   # 5 x the lab's
    caller = np.array([0.7, 1.9, 0.05])
    renderer.add(synthesise_call(PLEASURE, FS, np.random.default_rng(4)), caller, 0.5)
    segment = renderer.render(int(0.49 * FS), int(0.12 * FS))
    found = SrpPhatLocaliser(MICS, FS).locate(segment)
    assert np.linalg.norm(found.position_m[:2] - caller[:2]) < 0.05
    with pytest.raises(ValueError, match="phat_beta"):
        SrpPhatLocaliser(MICS, FS, phat_beta=1.5)


def test_the_lab_preset_sounds_worse_than_easy_and_easy_is_the_free_field():
    assert preset_acoustics("easy") == Acoustics()
    lab = preset_acoustics("lab")
    assert lab.reverberant and lab.motor_rms_at_1m > 0 and lab.background_rms > 0
    chicks = np.array([[2.5, 2.5], [0.5, 0.5], [0.62, 0.55]])
    positions = iter(np.linspace([0.75, 0.75], [1.75, 0.75], 60))   # the robot drives 1 m in 6 s

    def scene(_t):
        return chicks, np.array([next(positions, [1.75, 0.75])]), None

    samples, calls = simulate_recording(scene, 6.0, MICS, CallPolicy(seed=1), FS, seed=2, acoustics=lab)
    assert len(calls) > 10 and samples.shape == (6 * FS, 8)
    # the survey error: the recording is what microphones off their surveyed places hear
    assert 0.002 < np.abs(lab.true_microphones(MICS, 2) - MICS).mean() < 0.01
    matched = matched_calls(detect_calls(samples, FS), calls, FS)
    assert sum(m is not None for m in matched) >= 0.8 * len(calls)
