"""Scenario presets: how far the simulated arena departs from an ideal one. A scenario file names one with
`preset:`; its own `camera:`, `imaging:`, `chicks.appearance:` and `chicks.population:` keys override the preset's
values.

- `easy`: today's simulator, bit for bit (identical chicks, steady even light, no noise): the default.
- `lab`: the paper's arena as far as it is known: a global-shutter CCD camera (the Basler scA1000-30gc) at
  10 frames/s, ceiling lamps with a little flicker and a light falloff towards the corners, chicks of one
  flock (a few % spread in length, some darker), no people in the room during trials ("Nobody is allowed to
  be in the experimental room while the experiments are running", the paper, section 3): no shadows.
- `hard`: worse than most labs: strong uneven light, magnetic-ballast flicker on a rolling-shutter camera,
  people's shadows at the edge, more noise, heavy JPEG compression, mixed sizes and colours, motion blur.

Values with no measurement behind them are ASSUMPTIONS: the lab's footage would calibrate them (noise on a flat
patch of floor, the floor's brightness at the centre and corners, its variation from frame to frame).
"""
from __future__ import annotations

import os

PRESET_ENV = "POULBOT_SIM_PRESET"  # benches and tools: run any scenario on another preset
DEFAULT_PRESET = "easy"

# The chicks' behaviour (poulbot.sim.chick_model.ChickPopulation fields; a triple is per class: imprinted,
# non-imprinted, avoiding). `lab`: chicks that differ from one another and from the default's tidy classes as the
# paper's do (its Fig. 7 clusters overlap; in its Fig. 8 the robot stops and waits for the group): graded
# imprinting, a wider spread of pace and following distance, walking in bouts with pauses, distress when
# isolated, sleep bouts of minutes and slow waking, freezing for a while after release. Sources in chick_model's
# field comments; the values are ESTIMATES, checked against the paper's figures by test/bench/chick_calibration.py.
LAB_POPULATION: dict = {
    "imprinting_strength_spread": 0.35,
    "preferred_speed_spread": 0.35, "comfort_distance_m": (0.2, 0.25, 0.8), "comfort_distance_spread": 0.3,
    "follow_velocity_matching": 0.5, "cohesion_gain_spread": 0.4, "exploration_radius_spread": 0.5,
    "move_bout_s": (6.0, 4.0, 8.0), "pause_s": (3.0, 8.0, 2.0), "distress_speed_gain": (0.5, 0.5, 0.0),
    "sleep_probability_per_s": (0.01, 0.01, 0.0), "sleep_bout_s": (60.0, 120.0, 20.0), "wake_latency_s": 10.0,
    "freeze_s": (10.0, 20.0, 5.0), "freeze_synchrony": 0.7,
}
# `hard`: a flock more varied than most (wider spreads, longer pauses).
HARD_POPULATION: dict = {
    **LAB_POPULATION, "imprinting_strength_spread": 0.7, "preferred_speed_spread": 0.45,
    "comfort_distance_spread": 0.45, "pause_s": (5.0, 10.0, 3.0), "wall_affinity_spread": 0.4,
}

# How the arena sounds (poulbot.audio.simulation.Acoustics fields; rms levels re. full scale, where a distress
# call peaks at 0.2 at 1 m, taken as 75 dB SPL: L dB SPL is an rms of 10^((L - 89) / 20)). `lab`: the arena's
# walls and floor reflecting as 16 mm wood and linoleum do at 2-4 kHz (pyroomacoustics' material table: 7-8 % and
# 2-3 % absorbed), heated for chicks of the first week (~30 C: the brooding temperatures of poultry management
# guides), a quiet lab's ventilation (~40 dBA, room-criteria spectrum falling ~5 dB/octave), electret capsules'
# self-noise (~30 dBA), the robot's wheels ~50 dB SPL at 1 m while it drives (ASSUMPTION), callers' heads
# 3.5-6.5 cm up, microphones surveyed to ~5 mm (ASSUMPTION).
LAB_ACOUSTICS: dict = {
    "reverberant": True, "wall_material": "wood_16mm", "floor_material": "linoleum_on_concrete", "max_order": 4,
    "temperature_c": 30.0, "noise_rms": 0.0011, "background_rms": 0.0035, "background_slope_db_per_octave": -5.0,
    "motor_rms_at_1m": 0.011, "head_height_spread_m": 0.015, "microphone_survey_error_m": 0.005,
}
# `hard`: hard walls and a concrete floor, a noisy room (~50 dBA), a louder drive, a rougher survey.
HARD_ACOUSTICS: dict = {
    **LAB_ACOUSTICS, "wall_material": "hard_surface", "floor_material": "concrete_floor", "temperature_c": 32.0,
    "noise_rms": 0.002, "background_rms": 0.011, "motor_rms_at_1m": 0.02, "head_height_spread_m": 0.02,
    "microphone_survey_error_m": 0.01,
}

PRESETS: dict[str, dict[str, dict]] = {
    "easy": {},
    "lab": {
        # CCD read noise and demosaicing softness at moderate gain (ASSUMPTION).
        "camera": {"noise_sigma": 2.0, "blur_sigma_px": 0.6},
        "imaging": {
            # A wide lens and ceiling lamps: the corners 2.1 m off-axis get ~30 % less light (natural
            # vignetting alone, cos^4 of 39 deg, would lose more; several lamps fill in): ASSUMPTION.
            "light_falloff_fraction": 0.3, "light_unevenness_fraction": 0.06, "light_unevenness_scale_m": 2.0,
            # Electronic-ballast lamps (a few % flicker, IEEE 1789-2015), 50 Hz mains, 8 ms exposure, a
            # free-running camera's start jitter of 0.5 ms (ASSUMPTION).
            "flicker_fraction": 0.08, "flicker_hz": 100.0, "exposure_s": 0.008, "exposure_jitter_s": 0.0005,
            # No motion blur: in 8 ms a chick walking at 0.3 m/s moves 2.4 mm, about 1 px, less than the lens blur.
            "shot_noise_sigma_at_white": 3.0,
            # Frames as recorded for later analysis: high-quality JPEG/MJPEG (ASSUMPTION).
            "jpeg_quality": 90,
        },
        "appearance": {"size_cv": 0.03, "brightness_cv": 0.06, "dark_fraction": 0.1},
        "population": LAB_POPULATION,
        "acoustics": LAB_ACOUSTICS,
    },
    "hard": {
        "camera": {"noise_sigma": 5.0, "blur_sigma_px": 1.0},
        "imaging": {
            "light_falloff_fraction": 0.55, "light_unevenness_fraction": 0.2, "light_unevenness_scale_m": 1.5,
            # Magnetic-ballast fluorescent tubes (30-40 % flicker), mains 0.05 Hz off nominal, a rolling shutter.
            "flicker_fraction": 0.35, "flicker_hz": 100.1, "exposure_s": 0.015, "exposure_jitter_s": 0.002,
            "readout_s": 0.03, "motion_blur_samples": 3, "shot_noise_sigma_at_white": 6.0, "jpeg_quality": 50,
            "shadow_rate_per_min": 2.0, "shadow_duration_s": 6.0, "shadow_depth_fraction": 0.5, "shadow_size_m": 0.8,
        },
        "appearance": {"size_cv": 0.08, "brightness_cv": 0.12, "dark_fraction": 0.3},
        "population": HARD_POPULATION,
        "acoustics": HARD_ACOUSTICS,
    },
}


class PresetError(ValueError):
    pass


def chosen_preset(argument: str | None, in_file: str | None, where: str) -> str:
    """The preset to use: the caller's argument, else $POULBOT_SIM_PRESET, else the file's, else `easy`."""
    name = argument or os.environ.get(PRESET_ENV) or in_file or DEFAULT_PRESET
    if name not in PRESETS:
        source = ("the argument" if argument else f"${PRESET_ENV}" if os.environ.get(PRESET_ENV) else "preset:")
        raise PresetError(f"{where}: unknown preset {name!r} (from {source}); known: {', '.join(PRESETS)}")
    return name


def with_preset(name: str, section: str, raw: dict | None) -> dict:
    """The `section` mapping of a scenario (camera, imaging, appearance, population) over the preset's
    defaults."""
    if raw is not None and not isinstance(raw, dict):
        return raw  # left for the section's reader to refuse, naming it
    merged = dict(PRESETS[name].get(section, {}))
    merged.update(raw or {})
    return merged


def preset_population(name: str, **overrides):
    """The chick population (ChickPopulation) of preset `name`, with `overrides` (fields) on top."""
    from poulbot.sim.chick_model import ChickPopulation

    if name not in PRESETS:
        raise PresetError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return ChickPopulation(**{**PRESETS[name].get("population", {}), **overrides})


def preset_acoustics(name: str, **overrides):
    """How the arena sounds on preset `name` (poulbot.audio.simulation.Acoustics), with `overrides` on top."""
    from poulbot.audio.simulation import Acoustics

    if name not in PRESETS:
        raise PresetError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return Acoustics(**{**PRESETS[name].get("acoustics", {}), **overrides})
