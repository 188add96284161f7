"""Simulation scenarios: which robots and chicks are in the arena, where they start, and how the camera sees
them, declared in YAML so that a new rehearsal needs no code.

    scenario:
      name: group_test
      preset: easy                                              # easy | lab | hard (poulbot.sim.presets)
      seed: 1
      arena: {size_m: 3.0, wall_height_m: 0.6}
      camera: {width_px: 1032, height_px: 778, rate_hz: 10, height_m: 2.6, fovy_deg: 64,
               distortion: [0, 0, 0, 0, 0], noise_sigma: 0, blur_sigma_px: 0}
      imaging: {light_falloff_fraction: 0.3, flicker_fraction: 0.1, jpeg_quality: 90}  # poulbot.sim.imaging
      physics: {time_step_s: 0.005, control_rate_hz: 50}
      robots:
        - {id: poulbot1, x_m: 0.3, y_m: 0.3, heading_rad: 0.785}    # markers: default colour set by index
      chicks:
        count: 8
        mix: {imprinted: 0.6, avoiding: 0.15}                   # the rest non-imprinted
        classes: [imprinted, imprinted, avoiding]               # optional: exact classes (overrides count/mix)
        release: {x_m: 0.4, y_m: 0.4, radius_m: 0.15}           # corner A by default
        imprinting_pattern: imprinting                          # the LED pattern name that attracts imprinted chicks
        population: {...}                                        # any ChickPopulation field
        appearance: {age_days: 3, size_cv: 0.03}                 # any ChickAppearance field
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from poulbot.arena import Arena
from poulbot.chicks import CLASS_CODES_BY_NAME
from poulbot.robot.body import MARKER_COLOUR_SETS, ROBOT_RADIUS_M, DiffDriveLimits
from poulbot.sim.appearance import ChickAppearance
from poulbot.sim.camera_model import CameraConfig
from poulbot.sim.chick_model import ChickPopulation
from poulbot.sim.imaging import ImagingConfig
from poulbot.sim.presets import DEFAULT_PRESET, PRESETS, PresetError, chosen_preset, with_preset
from poulbot.yaml_files import read_yaml


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the file, the key, and what is accepted."""


@dataclass(frozen=True)
class RobotSpec:
    robot_id: str
    start_m: tuple[float, float] = (0.3, 0.3)
    start_heading_rad: float = np.pi / 4
    marker_colours: tuple[tuple[float, float, float], ...] = MARKER_COLOUR_SETS[0]


@dataclass
class Scenario:
    name: str = "default"
    seed: int = 0
    arena: Arena = field(default_factory=Arena)
    preset: str = DEFAULT_PRESET  # the preset it was read with; its values are already in camera, imaging, appearance
    camera: CameraConfig = field(default_factory=CameraConfig)
    imaging: ImagingConfig = field(default_factory=ImagingConfig)
    robots: list[RobotSpec] = field(default_factory=lambda: [RobotSpec("poulbot1")])
    chick_count: int = 8
    chick_classes: list[int] | None = None
    population: ChickPopulation = field(default_factory=ChickPopulation)
    appearance: ChickAppearance = field(default_factory=ChickAppearance)
    release_m: tuple[float, float] = (0.4, 0.4)
    release_radius_m: float = 0.15
    imprinting_pattern: str = "imprinting"
    time_step_s: float = 0.005
    control_rate_hz: float = 50.0
    limits: DiffDriveLimits = field(default_factory=DiffDriveLimits)

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ScenarioError(f"scenario {self.name}: unknown preset {self.preset!r}; known: {', '.join(PRESETS)}")
        ids = [r.robot_id for r in self.robots]
        if len(ids) != len(set(ids)):
            raise ScenarioError(f"scenario {self.name}: robot ids must be unique, got {ids}")
        if self.chick_classes is not None:
            self.chick_count = len(self.chick_classes)
        if not 0 <= self.chick_count <= 200:
            raise ScenarioError(f"scenario {self.name}: chick count {self.chick_count} outside 0..200")
        steps = 1.0 / (self.control_rate_hz * self.time_step_s)
        if not (abs(steps - round(steps)) < 1e-6 and steps >= 1):
            raise ScenarioError(f"scenario {self.name}: control period 1/{self.control_rate_hz:g} s must be a whole "
                                f"number of physics steps of {self.time_step_s:g} s")
        frame_steps = 1.0 / (self.camera.rate_hz * self.time_step_s)
        if abs(frame_steps - round(frame_steps)) > 1e-6:
            raise ScenarioError(f"scenario {self.name}: camera period 1/{self.camera.rate_hz:g} s must be a whole "
                                f"number of physics steps of {self.time_step_s:g} s")
        if self.imaging.exposure_s > 1.0 / self.camera.rate_hz:
            raise ScenarioError(f"scenario {self.name}: imaging exposure_s {self.imaging.exposure_s:g} s longer than "
                                f"the camera's frame period 1/{self.camera.rate_hz:g} s")
        for robot in self.robots:
            if not self.arena.contains(np.array(robot.start_m), margin_m=ROBOT_RADIUS_M)[0]:
                raise ScenarioError(f"scenario {self.name}: robot {robot.robot_id} starts at {robot.start_m}, "
                                    f"outside the arena (0..{self.arena.size_m} m, {ROBOT_RADIUS_M} m from the walls)")

    @property
    def steps_per_control(self) -> int:
        return int(round(1.0 / (self.control_rate_hz * self.time_step_s)))

    @property
    def steps_per_frame(self) -> int:
        return int(round(1.0 / (self.camera.rate_hz * self.time_step_s)))


def _build(cls, raw: Any, where: str, **extra):
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: expected a mapping, got {raw!r}")
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = set(raw) - known
    if unknown:
        raise ScenarioError(f"{where}: unknown keys {sorted(unknown)}; known: {sorted(known)}")
    try:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()}, **extra)
    except (TypeError, ValueError) as error:
        raise ScenarioError(f"{where}: {error}") from None


def scenario_from_dict(document: dict, where: str = "scenario", preset: str | None = None) -> Scenario:
    """The scenario of a parsed YAML document; ScenarioError naming `where` and the key for anything unusable.
    `preset` (else $POULBOT_SIM_PRESET, else the file's `preset:`, else easy) sets the defaults of the camera's,
    the imaging's and the chicks' appearance keys (poulbot.sim.presets); the file's own keys override them."""
    if not isinstance(document, dict) or "scenario" not in document:
        raise ScenarioError(f"{where}: expected a mapping with a top-level 'scenario' key")
    raw = dict(document["scenario"] or {})
    known = {"name", "preset", "seed", "arena", "camera", "imaging", "physics", "robots", "chicks", "limits"}
    unknown = set(raw) - known
    if unknown:
        raise ScenarioError(f"{where}: unknown keys {sorted(unknown)}; known: {sorted(known)}")
    robots = _robots_from(raw.get("robots") or [{"id": "poulbot1"}], where)
    chicks = dict(raw.get("chicks") or {})
    population_raw, classes = _chicks_from(chicks, where)
    release = chicks.get("release") or {}
    physics = raw.get("physics") or {}
    bad_physics = set(physics) - {"time_step_s", "control_rate_hz"}
    if bad_physics:
        raise ScenarioError(f"{where}: physics: unknown keys {sorted(bad_physics)}")
    try:
        preset = chosen_preset(preset, raw.get("preset"), where)
    except PresetError as error:
        raise ScenarioError(str(error)) from None
    return Scenario(
        name=str(raw.get("name", "scenario")), preset=preset, seed=int(raw.get("seed", 0)),
        arena=_build(Arena, raw.get("arena"), f"{where}: arena"),
        camera=_build(CameraConfig, with_preset(preset, "camera", raw.get("camera")), f"{where}: camera"),
        imaging=_build(ImagingConfig, with_preset(preset, "imaging", raw.get("imaging")), f"{where}: imaging"),
        robots=robots, chick_count=int(chicks.get("count", 8)), chick_classes=classes,
        population=_build(ChickPopulation, with_preset(preset, "population", population_raw),
                          f"{where}: chicks.population"),
        appearance=_build(ChickAppearance, with_preset(preset, "appearance", chicks.get("appearance")),
                          f"{where}: chicks.appearance"),
        release_m=(float(release.get("x_m", 0.4)), float(release.get("y_m", 0.4))),
        release_radius_m=float(release.get("radius_m", 0.15)),
        imprinting_pattern=str(chicks.get("imprinting_pattern", "imprinting")),
        time_step_s=float(physics.get("time_step_s", 0.005)),
        control_rate_hz=float(physics.get("control_rate_hz", 50.0)),
        limits=_build(DiffDriveLimits, raw.get("limits"), f"{where}: limits"),
    )


def _robots_from(entries: list, where: str) -> list[RobotSpec]:
    """The `robots:` list: an id each, a start pose, and a colour set (by default the next of
    MARKER_COLOUR_SETS)."""
    robots = []
    for index, entry in enumerate(entries):
        if not isinstance(entry, dict) or "id" not in entry:
            raise ScenarioError(f"{where}: robots[{index}] needs an 'id'")
        extra = set(entry) - {"id", "x_m", "y_m", "heading_rad", "markers"}
        if extra:
            raise ScenarioError(f"{where}: robots[{index}]: unknown keys {sorted(extra)}")
        markers = entry.get("markers") or MARKER_COLOUR_SETS[index % len(MARKER_COLOUR_SETS)]
        if len(markers) != 3 or any(len(c) != 3 for c in markers):
            raise ScenarioError(f"{where}: robots[{index}].markers must be three RGB triples in 0..1")
        robots.append(RobotSpec(str(entry["id"]), (float(entry.get("x_m", 0.3)), float(entry.get("y_m", 0.3))),
                                float(entry.get("heading_rad", np.pi / 4)),
                                tuple((float(c[0]), float(c[1]), float(c[2])) for c in markers)))
    return robots


def _chicks_from(chicks: dict, where: str) -> tuple[dict, list[int] | None]:
    """The `chicks:` mapping's population fields (a `mix` of class fractions folded in) and its explicit
    classes, as codes (None if not given)."""
    extra = set(chicks) - {"count", "mix", "classes", "release", "imprinting_pattern", "population", "appearance"}
    if extra:
        raise ScenarioError(f"{where}: chicks: unknown keys {sorted(extra)}")
    population_raw = dict(chicks.get("population") or {})
    mix = chicks.get("mix") or {}
    bad_mix = set(mix) - set(CLASS_CODES_BY_NAME)
    if bad_mix:
        raise ScenarioError(f"{where}: chicks.mix: unknown classes {sorted(bad_mix)}; "
                            f"known: {', '.join(CLASS_CODES_BY_NAME)}")
    if "imprinted" in mix:
        population_raw["imprinted_fraction"] = float(mix["imprinted"])
    if "avoiding" in mix:
        population_raw["avoiding_fraction"] = float(mix["avoiding"])
    if "non_imprinted" in mix and "imprinted" in mix and "avoiding" not in mix:
        population_raw["avoiding_fraction"] = max(0.0, 1.0 - float(mix["imprinted"]) - float(mix["non_imprinted"]))
    classes = chicks.get("classes")
    if classes is not None:
        try:
            classes = [CLASS_CODES_BY_NAME[c] for c in classes]
        except KeyError as error:
            raise ScenarioError(f"{where}: chicks.classes: unknown class {error}; "
                                f"known: {', '.join(CLASS_CODES_BY_NAME)}") from None
    return population_raw, classes


def load_scenario(path: str | Path, preset: str | None = None) -> Scenario:
    """The scenario in the YAML file `path`, on `preset` if given (see scenario_from_dict)."""
    path = Path(path)
    document = read_yaml(path, ScenarioError, "scenario")
    return scenario_from_dict(document, str(path), preset)
