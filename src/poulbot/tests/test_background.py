"""Background models and the choices made from the data (poulbot.vision.background): the median of frames
with moving animals is the empty scene, the running model follows the floor but not a resting animal, the
contrast is told from the difference's tails, and Otsu's threshold falls between noise and animals."""
import numpy as np
import pytest

from poulbot.vision.background import (MedianBackground, RunningBackground, choose_contrast, otsu_threshold,
                                       signed_difference)

HEIGHT, WIDTH = 60, 80


def textured_floor(seed=0):
    """A floor with texture (a grid of 30..200 grey levels), not a flat grey that any model would get right."""
    rng = np.random.default_rng(seed)
    return rng.integers(30, 200, (HEIGHT // 4, WIDTH // 4)).repeat(4, axis=0).repeat(4, axis=1).astype(np.uint8)


def with_animal(floor, x, y, value, rng=None, half=4):
    frame = floor.copy()
    frame[y - half:y + half, x - half:x + half] = value
    if rng is not None:
        frame = np.clip(frame + rng.normal(0, 2, frame.shape), 0, 255).astype(np.uint8)
    return frame


def test_the_median_of_frames_with_moving_animals_is_the_empty_scene():
    floor, rng = textured_floor(), np.random.default_rng(1)
    frames = [with_animal(floor, 10 + 6 * k, 10 + 4 * k, 0, rng) for k in range(9)]  # it moves across
    background = MedianBackground(frame_count=9).fit(frames).background_
    assert np.abs(background.astype(int) - floor).max() <= 6  # the noise (sigma 2), not the animal (0 on 30..200)
    one_frame = MedianBackground(frame_count=1).fit(frames[:1]).background_
    assert np.abs(one_frame.astype(int) - floor).max() > 25  # with one frame the animal is in it


def test_a_median_background_collects_its_frames_one_at_a_time():
    floor = textured_floor()
    model = MedianBackground(frame_count=5)
    for k in range(4):
        model.update(with_animal(floor, 10 + 12 * k, 30, 0))
        assert not model.ready and model.collected == k + 1
    model.update(with_animal(floor, 70, 30, 0))
    assert model.ready and np.array_equal(model.background_, floor)
    with pytest.raises(ValueError, match="frame_count >= 1"):
        MedianBackground(frame_count=0)


def test_the_running_model_does_not_absorb_a_resting_animal_within_its_time_constant():
    floor = textured_floor()
    animal = np.zeros(floor.shape, bool)
    animal[26:34, 36:44] = True
    resting = with_animal(floor, 40, 30, 0)
    kept = RunningBackground(time_constant_frames=50, frame_count=1).fit([floor])
    absorbed = RunningBackground(time_constant_frames=50, frame_count=1).fit([floor])
    for _ in range(50):  # one time constant
        kept.update(resting, exclude=animal)
        absorbed.update(resting)
    # Told where the animal is, the model keeps the floor under it; not told, it has moved 1 - 1/e towards it.
    assert np.array_equal(kept.background_[animal], floor[animal])
    moved = (floor[animal].astype(float) - absorbed.background_[animal]) / floor[animal]
    assert np.all(moved > 0.55)


def test_the_running_model_follows_a_lighting_drift_in_seconds():
    floor = textured_floor()
    model = RunningBackground(time_constant_s=2.0, frame_count=1).fit([floor])
    brighter = np.clip(floor.astype(int) + 20, 0, 255).astype(np.uint8)
    for _ in range(100):  # 10 s at 10 Hz: five time constants
        model.update(brighter, dt_s=0.1)
    assert np.abs(model.background_.astype(int) - brighter).max() <= 1
    with pytest.raises(ValueError, match="needs each frame's interval"):
        model.update(brighter)
    with pytest.raises(ValueError, match="one time constant"):
        RunningBackground()
    with pytest.raises(ValueError, match="must be > 0"):
        RunningBackground(time_constant_s=-1.0)


def test_the_contrast_is_the_heavier_tail_of_the_difference():
    floor, rng = textured_floor(), np.random.default_rng(2)
    dark = [with_animal(floor, 20 + 8 * k, 30, 5, rng) for k in range(5)]
    bright = [with_animal(floor, 20 + 8 * k, 30, 250, rng) for k in range(5)]
    contrast, dark_tail, bright_tail = choose_contrast(dark, floor)
    assert contrast == "dark" and dark_tail > 10 * bright_tail
    contrast, dark_tail, bright_tail = choose_contrast(bright, floor)
    assert contrast == "bright" and bright_tail > 10 * dark_tail
    # What is animal-like depends on it: a dark animal is 0 in the bright difference.
    assert signed_difference(dark[0], floor, "bright")[28:32, 18:22].max() <= 10
    assert signed_difference(dark[0], floor, "dark")[28:32, 18:22].min() >= 20
    with pytest.raises(ValueError, match="contrast must be one of"):
        signed_difference(dark[0], floor, "darker")


def test_otsu_threshold_falls_between_the_noise_and_the_animals():
    rng = np.random.default_rng(3)
    noise = np.clip(rng.normal(4, 2, 20000), 0, 255)
    animals = np.clip(rng.normal(90, 8, 800), 0, 255)  # 4 % of the pixels
    differences = np.concatenate([noise, animals]).astype(np.uint8).reshape(1, -1)
    threshold = otsu_threshold([differences])
    assert 4 + 3 * 2 < threshold < 90 - 3 * 8  # above 3 sigmas of the noise, below 3 of the animals
    assert (differences > threshold).sum() == pytest.approx(800, rel=0.02)
