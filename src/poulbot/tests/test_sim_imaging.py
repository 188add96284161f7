"""The camera post-processing stage on its own (no MuJoCo): each effect changes a known image as specified, and
nothing changes with every effect off."""
import numpy as np
import pytest

from poulbot.sim.camera_model import CameraConfig, ImageEffects
from poulbot.sim.imaging import ImagingConfig, Shadows, floor_points_m

CAMERA = CameraConfig(width_px=320, height_px=240)


def flat(level: float, camera: CameraConfig = CAMERA) -> np.ndarray:
    return np.full((camera.height_px, camera.width_px, 3), level, dtype=np.uint8)


def effects(seed: int = 3, camera: CameraConfig = CAMERA, **imaging) -> ImageEffects:
    return ImageEffects(camera, seed=seed, imaging=ImagingConfig(**imaging))


def test_every_effect_off_leaves_the_render_untouched_but_for_rgb_to_bgr():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (CAMERA.height_px, CAMERA.width_px, 3), dtype=np.uint8)
    out = effects().apply(image, time_s=12.3)
    np.testing.assert_array_equal(out, image[..., ::-1])


def test_read_and_shot_noise_sigma_measured_on_a_flat_patch():
    camera = CameraConfig(width_px=320, height_px=240, noise_sigma=3.0)
    out = effects(camera=camera, shot_noise_sigma_at_white=8.0).apply(flat(128, camera)).astype(float)
    expected = np.sqrt(3.0**2 + 8.0**2 * 128 / 255)
    assert np.std(out) == pytest.approx(expected, rel=0.05)
    assert np.mean(out) == pytest.approx(128, abs=0.2)
    dark = effects(camera=camera, shot_noise_sigma_at_white=8.0).apply(flat(10, camera)).astype(float)
    assert np.std(dark) == pytest.approx(np.sqrt(3.0**2 + 8.0**2 * 10 / 255), rel=0.08)  # shot noise grows with signal


def test_flicker_amplitude_over_frames_is_the_lamps_depth_times_the_exposures_sinc_and_aliases_to_the_beat():
    rate_hz, frames = 10.0, 400
    times = np.arange(frames) / rate_hz
    depth, exposure_s, flicker_hz = 0.3, 0.004, 100.1
    stage = effects(flicker_fraction=depth, exposure_s=exposure_s, flicker_hz=flicker_hz)
    means = np.array([stage.apply(flat(100), t).mean() for t in times])
    amplitude = (means.max() - means.min()) / 2 / 100
    assert amplitude == pytest.approx(depth * np.sinc(flicker_hz * exposure_s), rel=0.05)
    spectrum = np.abs(np.fft.rfft(means - means.mean()))
    beat_hz = np.fft.rfftfreq(frames, 1 / rate_hz)[np.argmax(spectrum)]
    assert beat_hz == pytest.approx(0.1, abs=0.03)  # 100.1 Hz seen at 10 frames/s
    whole_periods = effects(flicker_fraction=depth, exposure_s=0.01, flicker_hz=100.0)
    levels = [whole_periods.apply(flat(100), t).mean() for t in times[:50]]
    assert np.ptp(levels) <= 1.0  # a 10 ms exposure averages the 100 Hz flicker away


def test_a_rolling_shutter_shows_flicker_as_bands_across_rows():
    out = effects(flicker_fraction=0.4, exposure_s=0.001, flicker_hz=100.0, readout_s=0.03).apply(flat(100), 0.0)
    rows = out.mean(axis=(1, 2))
    assert np.ptp(rows) > 50  # three periods down the frame at 40 % depth
    assert np.ptp(out.mean(axis=(0, 2))) < 1  # and the same along each row
    crossings = np.count_nonzero(np.diff(np.sign(rows - rows.mean())))
    assert 5 <= crossings <= 7


def test_light_falloff_darkens_the_arena_corners_by_the_given_fraction():
    camera = CameraConfig(width_px=400, height_px=400, height_m=2.6, fovy_deg=64)
    out = effects(camera=camera, light_falloff_fraction=0.4).apply(flat(200, camera)).astype(float)
    centre = camera.project(np.array([[1.5, 1.5, 0.0]]))[0].round().astype(int)
    corner = camera.project(np.array([[0.0, 0.0, 0.0]]))[0].round().astype(int)
    assert out[centre[1], centre[0]].mean() == pytest.approx(200, abs=1)
    assert out[corner[1], corner[0]].mean() == pytest.approx(200 * 0.6, abs=2)


def test_uneven_light_is_a_smooth_field_within_its_amplitude_and_fixed_by_the_seed():
    out = effects(light_unevenness_fraction=0.2, light_unevenness_scale_m=1.5).apply(flat(100)).astype(float)
    assert out.min() >= 100 * 0.8 - 1 and out.max() <= 100 * 1.2 + 1
    assert np.ptp(out) > 15
    assert np.abs(np.diff(out[..., 0], axis=1)).max() <= 2  # smooth: no step between neighbouring pixels
    again = effects(light_unevenness_fraction=0.2, light_unevenness_scale_m=1.5).apply(flat(100))
    np.testing.assert_array_equal(out, again)


def test_jpeg_compression_leaves_block_artefacts_that_shrink_with_quality():
    ramp = np.tile(np.linspace(40, 200, CAMERA.width_px), (CAMERA.height_px, 1))
    wave = ramp + 30 * np.sin(np.arange(CAMERA.height_px) / 5.0)[:, None]
    image = np.repeat(wave[..., None], 3, axis=2).astype(np.uint8)
    low, high = effects(jpeg_quality=10).apply(image), effects(jpeg_quality=95).apply(image)
    error_low = np.abs(low.astype(float) - image[..., ::-1]).mean()
    error_high = np.abs(high.astype(float) - image[..., ::-1]).mean()
    assert error_low > 2 * error_high > 0
    steps = np.abs(np.diff(low[..., 1].astype(float), axis=1)).mean(axis=0)
    at_block_edges = steps[7::8].mean()
    inside_blocks = np.delete(steps, np.s_[7::8]).mean()
    assert at_block_edges > 1.5 * inside_blocks  # 8x8 DCT blocks show


def test_shadows_come_at_the_edge_and_their_schedule_depends_only_on_the_seed():
    config = ImagingConfig(shadow_rate_per_min=3.0, shadow_duration_s=5.0, shadow_depth_fraction=0.5,
                           shadow_size_m=0.6)
    x, y = floor_points_m(CAMERA)
    every_frame = Shadows(config, 3.0, np.random.default_rng(5))
    sparse = Shadows(config, 3.0, np.random.default_rng(5))
    times = np.arange(0.0, 600.0, 0.1)
    darkest_edge, darkest_centre, shadowed = 1.0, 1.0, 0
    edge = (np.minimum(np.minimum(x, 3.0 - x), np.minimum(y, 3.0 - y)) < 0.1) & (x > 0) & (x < 3) & (y > 0) & (y < 3)
    centre = np.hypot(x - 1.5, y - 1.5) < 0.5
    for time_s in times:
        gain = every_frame.gain(time_s, x, y)
        if gain is not None:
            shadowed += 1
            darkest_edge = min(darkest_edge, float(gain[edge].min()))
            darkest_centre = min(darkest_centre, float(gain[centre].min()))
    assert 0.1 < shadowed / len(times) < 0.5  # about 3 per minute, 5 s each: a quarter of the time
    assert darkest_edge < 0.75
    assert darkest_centre > 0.99
    late = times[-37]
    assert [e[0] for e in sparse.active(late)] == [e[0] for e in every_frame.active(late)]


@pytest.mark.parametrize("key, value, accepted", [("flicker_fraction", 1.5, "0..1"), ("jpeg_quality", 101, "0..100"),
                                                   ("exposure_s", -0.01, "0..1"),
                                                   ("shadow_rate_per_min", 100, "0..60"),
                                                   ("motion_blur_samples", 2.5, "whole number")])
def test_bad_imaging_values_are_refused_with_their_range(key, value, accepted):
    with pytest.raises(ValueError, match=f"{key}.*{accepted}"):
        ImagingConfig(**{key: value})
