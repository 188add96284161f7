"""Scenario presets and the chicks' appearance in the MuJoCo arena: `easy` is today's simulator untouched, the
presets load from every scenario file and can be chosen by argument or environment, chicks' rendered sizes follow
their drawn spread and their age, motion blur streaks a moving chick, bad values are refused with their range."""
import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from poulbot.sim.appearance import ChickAppearance, chick_looks, chick_mass_g  # noqa: E402
from poulbot.sim.camera_model import CameraConfig  # noqa: E402
from poulbot.sim.imaging import ImagingConfig  # noqa: E402
from poulbot.sim.mujoco_arena import MujocoArena  # noqa: E402
from poulbot.sim.presets import PRESET_ENV, PRESETS  # noqa: E402
from poulbot.sim.scenario import RobotSpec, Scenario, ScenarioError, load_scenario, scenario_from_dict  # noqa: E402

SCENARIOS = sorted((Path(__file__).resolve().parents[3] / "poulbot_sim" / "config" / "scenarios").glob("*.yaml"))
CAMERA = CameraConfig(width_px=516, height_px=389)


def spread_chicks(count: int, **changes) -> Scenario:
    base = Scenario(name="t", seed=9, camera=CAMERA, chick_count=count, robots=[RobotSpec("poulbot1", (2.7, 2.7))],
                    release_m=(1.4, 1.4), release_radius_m=0.9)
    return dataclasses.replace(base, **changes)


def chick_areas_px(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Each chick's area in the label render at release, and its drawn length scale."""
    arena = MujocoArena(scenario)
    try:
        labels = arena.render_labels()
        scales = arena.chick_looks.length_scale
    finally:
        arena.close()
    chick = (labels >= 0) & (labels < 1000)
    return np.bincount(labels[chick], minlength=scenario.chick_count), scales


def test_easy_is_the_default_and_leaves_the_render_untouched(monkeypatch):
    import cv2

    monkeypatch.delenv(PRESET_ENV, raising=False)
    for path in SCENARIOS:
        scenario = load_scenario(path)
        assert scenario.preset == "easy"
        assert scenario.imaging == ImagingConfig() and scenario.appearance == ChickAppearance()
        assert scenario.camera.noise_sigma == 0 and scenario.camera.blur_sigma_px == 0
    arena = MujocoArena(dataclasses.replace(load_scenario(SCENARIOS[0]), camera=CAMERA))
    try:
        for _ in range(3):
            arena.set_command("poulbot1", 0.1, 0.3)
            arena.step_frame()
        image = arena.render()
        arena._renderer.update_scene(arena.data, camera="overhead", scene_option=arena._scene_option)
        np.testing.assert_array_equal(image, cv2.cvtColor(arena._renderer.render(), cv2.COLOR_RGB2BGR))
        looks = arena.chick_looks
        assert np.all(looks.length_scale == 1.0) and np.all(looks.rgb == np.array([1.0, 0.93, 0.6]))
    finally:
        arena.close()


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_every_scenario_file_names_its_preset_and_loads_on_each(path, monkeypatch):
    monkeypatch.delenv(PRESET_ENV, raising=False)
    assert "preset:" in path.read_text()
    for name, sections in PRESETS.items():
        scenario = load_scenario(path, preset=name)
        assert scenario.preset == name
        for key, value in sections.get("imaging", {}).items():
            assert getattr(scenario.imaging, key) == value
        for key, value in sections.get("appearance", {}).items():
            assert getattr(scenario.appearance, key) == value
    monkeypatch.setenv(PRESET_ENV, "hard")
    assert load_scenario(path).preset == "hard"
    assert load_scenario(path, preset="lab").preset == "lab"  # the argument wins over the environment


def test_a_files_own_keys_override_its_presets_values(monkeypatch):
    monkeypatch.delenv(PRESET_ENV, raising=False)
    scenario = scenario_from_dict({"scenario": {"preset": "hard", "imaging": {"jpeg_quality": 0},
                                                "chicks": {"appearance": {"age_days": 7}}}})
    assert scenario.preset == "hard" and scenario.imaging.jpeg_quality == 0
    assert scenario.imaging.flicker_fraction == PRESETS["hard"]["imaging"]["flicker_fraction"]
    assert scenario.appearance.age_days == 7 and scenario.appearance.size_cv == PRESETS["hard"]["appearance"]["size_cv"]


@pytest.mark.parametrize("document, message", [
    ({"preset": "extreme"}, "unknown preset 'extreme'.*easy, lab, hard"),
    ({"imaging": {"flicker_fraction": 2}}, "imaging.*flicker_fraction 2 outside 0..1"),
    ({"imaging": {"glare": 1}}, "imaging: unknown keys \\['glare'\\]"),
    ({"chicks": {"appearance": {"size_cv": 0.5}}}, "chicks.appearance.*size_cv 0.5 outside 0..0.3"),
    ({"chicks": {"appearance": {"age_days": 40}}}, "age_days 40 outside 0..28"),
    ({"chicks": {"appearance": {"dark_rgb": [2, 0, 0]}}}, "dark_rgb.*three values in 0..1"),
    ({"imaging": {"exposure_s": 0.2}}, "exposure_s 0.2 s longer than the camera's frame period 1/10 s"),
])
def test_bad_values_are_refused_with_their_range(document, message, monkeypatch):
    monkeypatch.delenv(PRESET_ENV, raising=False)
    with pytest.raises(ScenarioError, match=message):
        scenario_from_dict({"scenario": document}, "s.yaml")


def test_a_bad_preset_in_the_environment_is_refused_naming_it(monkeypatch):
    monkeypatch.setenv(PRESET_ENV, "medium")
    with pytest.raises(ScenarioError, match=f"unknown preset 'medium' \\(from \\${PRESET_ENV}\\)"):
        load_scenario(SCENARIOS[0])


def test_rendered_chick_sizes_follow_the_drawn_spread_within_its_range():
    size_cv = 0.1
    areas, scales = chick_areas_px(spread_chicks(16, appearance=ChickAppearance(size_cv=size_cv)))
    assert np.all(np.abs(scales - 1.0) <= 2.5 * size_cv + 1e-9)
    assert np.std(scales) == pytest.approx(size_cv, rel=0.5)
    per_unit = areas / scales**2  # area grows with the square of the length
    assert np.std(per_unit) / np.mean(per_unit) < 0.06
    assert np.std(areas) / np.mean(areas) > 0.12  # and the blobs do differ, about twice the length cv


def test_chicks_grow_with_age_as_the_cited_mass_table_says():
    day1, _ = chick_areas_px(spread_chicks(6))
    day7, scales = chick_areas_px(spread_chicks(6, appearance=ChickAppearance(age_days=7)))
    expected = (chick_mass_g(7) / chick_mass_g(1)) ** (2 / 3)  # 78 g / 37 g: area x 1.64
    assert scales[0] == pytest.approx(expected**0.5)
    assert day7.mean() / day1.mean() == pytest.approx(expected, rel=0.06)


def test_down_colours_vary_within_range_and_some_chicks_are_darker():
    looks = chick_looks(ChickAppearance(brightness_cv=0.1, dark_fraction=0.3), 400, seed=2)
    assert np.all((looks.rgb >= 0) & (looks.rgb <= 1))
    dark = looks.rgb[:, 2] < 0.4  # buff down has far less blue than yellow down
    assert 0.22 < dark.mean() < 0.38
    yellow_red = looks.rgb[~dark, 0]
    assert 0.05 < np.std(looks.rgb[~dark, 2] / 0.6) < 0.15 and yellow_red.max() <= 1.0
    again = chick_looks(ChickAppearance(brightness_cv=0.1, dark_fraction=0.3), 400, seed=2)
    np.testing.assert_array_equal(looks.rgb, again.rgb)


def test_motion_blur_streaks_a_moving_chick_along_its_motion_by_speed_times_exposure():
    import cv2

    exposure_s, speed_mps, samples = 0.05, 1.0, 9

    def spread_px2(imaging: ImagingConfig) -> np.ndarray:
        """Brightness-weighted variance of the chick's pixels along image x and y."""
        arena = MujocoArena(spread_chicks(1, imaging=imaging, release_radius_m=0.01))
        try:
            arena.data.qvel[arena._chick_qvel[0, 0]] = speed_mps
            arena.data.qvel[arena._chick_qvel[0, 2]] = 0.0
            grey = cv2.cvtColor(arena.render(), cv2.COLOR_BGR2GRAY).astype(float)
            u, v = CAMERA.project(np.array([[*arena.chick_positions()[0], 0.04]]))[0].round().astype(int)
        finally:
            arena.close()
        window = grey[v - 30:v + 30, u - 30:u + 30]
        weight = np.clip(window - np.median(window) - 5, 0, None)  # the chick over the floor's slight gradient
        rows, cols = np.mgrid[0:60, 0:60]
        mean = [np.average(cols, weights=weight), np.average(rows, weights=weight)]
        return np.array([np.average((cols - mean[0]) ** 2, weights=weight),
                         np.average((rows - mean[1]) ** 2, weights=weight)])

    still = spread_px2(ImagingConfig(exposure_s=exposure_s))
    blurred = spread_px2(ImagingConfig(exposure_s=exposure_s, motion_blur_samples=samples))
    streak_px = speed_mps * exposure_s * CAMERA.focal_px / (CAMERA.height_m - 0.05)
    # N evenly spaced copies over a streak L add the variance L^2 (N + 1) / (12 (N - 1)) along the motion.
    added = streak_px**2 * (samples + 1) / (12 * (samples - 1))
    assert blurred[0] - still[0] == pytest.approx(added, rel=0.2)
    assert blurred[1] == pytest.approx(still[1], rel=0.05)


def test_render_frame_takes_the_preset_by_argument_and_from_the_environment(tmp_path, monkeypatch):
    import cv2

    from poulbot.sim.render_frame import render_frame

    monkeypatch.delenv(PRESET_ENV, raising=False)
    path = tmp_path / "small.yaml"
    path.write_text("scenario:\n  name: small\n  preset: easy\n  camera: {width_px: 258, height_px: 194}\n")
    easy = cv2.imread(str(render_frame(path, tmp_path / "easy.png")))
    hard = cv2.imread(str(render_frame(path, tmp_path / "hard.png", preset="hard")))
    monkeypatch.setenv(PRESET_ENV, "hard")
    from_environment = cv2.imread(str(render_frame(path, tmp_path / "env.png")))
    assert np.abs(hard.astype(float) - easy).mean() > 1.0  # noise, light and compression everywhere
    np.testing.assert_array_equal(hard, from_environment)
