"""Call detection on simulated arena audio: precision and recall against the simulation's truth, call types,
and the band limits (the robot's low maternal call and broadband clicks are not chick calls)."""
import numpy as np
import pytest

from poulbot.audio.detection import DetectorConfig, classify, detect_calls
from poulbot.audio.evaluation import score_detections
from poulbot.audio.calls import DISTRESS, PLEASURE, microphone_ring
from poulbot.audio.simulation import (ArrayRenderer, CallPolicy, room_impulse_responses, simulate_recording,
                                      synthesise_call)

FS = 48000
MICS = microphone_ring(8)
# One chick isolated in the far corner, three together beside the robot near corner A.
CHICKS = np.array([[2.5, 2.5], [0.5, 0.5], [0.62, 0.55], [0.55, 0.68]])
ROBOT = np.array([[0.75, 0.75]])


def _scene(_t):
    return CHICKS, ROBOT, None


@pytest.mark.parametrize("arena", ["free field", "reverberant"])
def test_precision_recall_and_types_at_the_simulated_noise_level(arena):
    rir = room_impulse_responses(MICS, FS, temperature_c=30.0) if arena == "reverberant" else None
    samples, calls = simulate_recording(_scene, 30.0, MICS, CallPolicy(seed=3), FS, noise_rms=0.003, seed=4,
                                        impulse_responses=rir)
    assert {c.call_type for c in calls} == {DISTRESS, PLEASURE}
    score = score_detections(detect_calls(samples, FS), calls, FS)
    print(f"\n{arena}: {score.truth_events} call events, {score.detections} detections: precision {score.precision:.3f}, "
          f"recall {score.recall:.3f}, type {score.type_accuracy:.3f} over {score.typed_events}, onset error "
          f"median {np.median(np.abs(score.onset_errors_s)) * 1e3:.1f} ms")
    assert score.truth_events > 50
    assert score.precision >= 0.95 and score.recall >= 0.95
    assert score.type_accuracy >= 0.95
    assert np.median(np.abs(score.onset_errors_s)) < 0.01


def test_recall_falls_as_noise_rises_and_what_is_detected_stays_mostly_true():
    results = []
    for noise in (0.003, 0.03, 0.1):
        samples, calls = simulate_recording(_scene, 15.0, MICS, CallPolicy(seed=5), FS, noise_rms=noise, seed=6)
        score = score_detections(detect_calls(samples, FS), calls, FS)
        results.append(score)
        print(f"noise rms {noise}: precision {score.precision:.3f} recall {score.recall:.3f}")
    assert results[0].recall >= results[-1].recall
    assert results[1].recall >= results[2].recall
    assert results[-1].recall < 0.95          # noise at -20 dBFS in every channel buries the calls
    assert all(r.precision >= 0.8 for r in results)


def test_out_of_band_sounds_are_not_calls():
    rng = np.random.default_rng(0)
    renderer = ArrayRenderer(MICS, FS, noise_rms=0.003, seed=1)
    t = np.arange(int(0.4 * FS)) / FS
    maternal = 0.3 * np.sin(2 * np.pi * 450 * t) * (np.sin(2 * np.pi * 3 * t) > 0)   # clucks at 450 Hz
    renderer.add(maternal, (1.5, 1.5, 0.1), 0.2)
    click = np.zeros(64)
    click[0] = 0.8                                                                     # a broadband click
    renderer.add(click, (1.0, 2.0, 0.05), 1.0)
    renderer.add(synthesise_call(DISTRESS, FS, rng), (2.0, 1.0, 0.05), 1.5)
    events = detect_calls(renderer.render(0, 2 * FS), FS)
    assert len(events) == 1 and events[0].call_type == DISTRESS
    assert abs(events[0].start_index / FS - 1.5) < 0.02


def test_the_type_rule():
    config = DetectorConfig()
    assert classify(-5000, 0.2, 0.0, config) == DISTRESS       # falling
    assert classify(+8000, 0.07, 0.0, config) == PLEASURE      # rising
    assert classify(0.0, 0.05, 4.0, config) == DISTRESS        # flat but repeated fast
    assert classify(0.0, 0.2, 0.0, config) == DISTRESS         # flat and long
    assert classify(0.0, 0.05, 0.5, config) == PLEASURE        # flat, short, sparse


def test_band_and_thresholds_are_checked():
    from poulbot.audio.detection import CallDetector

    with pytest.raises(ValueError, match="band_hz"):
        CallDetector(FS, 8, DetectorConfig(band_hz=(5000.0, 2500.0)))
    with pytest.raises(ValueError, match="hysteresis"):
        CallDetector(FS, 8, DetectorConfig(on_db=3.0, off_db=6.0))
