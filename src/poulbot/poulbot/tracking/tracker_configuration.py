"""The tracker's whole configuration as one YAML text, recorded with the data so that a re-tracking runs the
tracker the live run ran.

The tracker node publishes it on `tracking/config` (std_msgs/String, transient local: a recorder that starts
later still gets it) at start and again whenever it is retuned; `poulbot track BAG` and `poulbot analyze
--retrack` build their tracker from the bag's, and `poulbot track BAG` writes it beside its table as a params
file (`--settings` gives it back). The text:

    tracker:
      ros__parameters: {animals: 8, ..., seed: 0, particles: 200, calibration_file: /abs/camera.yaml}
    camera_position_m: [1.0, 1.0, 2.6]   # from the calibration, null without one
    calibration_yaml: |                    # the calibration file's text, so that the bag alone is enough
      ...

`build_tracker` is the one construction of a ChickTracker from the node's parameters, live and offline.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import yaml

from poulbot.tracking.particle_filter import ParticleFilterBank
from poulbot.tracking.tracker import ChickTracker, TrackerConfig

CONFIG_TOPIC = "tracking/config"
# The node's parameters that configure the particle-filter bank, not TrackerConfig, with the bank's defaults.
FILTER_PARAMETERS = {"particles": 200, "alpha_per_s": 0.05, "seed": 0}
CONFIG_FIELDS = tuple(f.name for f in dataclasses.fields(TrackerConfig) if f.name != "camera_position_m")


class TrackerConfigurationError(ValueError):
    """A recorded or given tracker configuration that cannot be used: the message says which and why."""


@dataclasses.dataclass
class TrackerConfiguration:
    parameters: dict[str, Any]  # the tracker node's parameter values (those TrackerConfig or the bank do not know
    # are kept, and ignored by build_tracker)
    camera_position_m: tuple[float, float, float] | None = None
    calibration_yaml: str = ""

    def to_yaml(self) -> str:
        from poulbot.tracking.settings_file import yaml_value

        document = {"tracker": {"ros__parameters": {k: yaml_value(v) for k, v in self.parameters.items()}},
                    "camera_position_m": None if self.camera_position_m is None
                    else [float(v) for v in self.camera_position_m],
                    "calibration_yaml": self.calibration_yaml}
        return yaml.safe_dump(document, sort_keys=False, default_flow_style=False)

    def tracker_config(self) -> TrackerConfig:
        known = {name: self.parameters[name] for name in CONFIG_FIELDS if name in self.parameters}
        try:
            return TrackerConfig(camera_position_m=self.camera_position_m, **known)
        except TypeError as error:
            raise TrackerConfigurationError(f"tracker configuration: {error}") from None

    def build_tracker(self) -> ChickTracker:
        filters = {name: self.parameters.get(name, default) for name, default in FILTER_PARAMETERS.items()}
        return ChickTracker(self.tracker_config(),
                            filters=ParticleFilterBank(n_particles=int(filters["particles"]),
                                                       alpha_per_s=float(filters["alpha_per_s"]),
                                                       seed=int(filters["seed"])))

    def write_params_file(self, path: str | Path, header: str = "") -> Path:
        """A params file (the tracker's section) that `--settings` and the live node take; the calibration is
        written beside it when the configuration carries one, and `calibration_file` names that copy."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        parameters = dict(self.parameters)
        if self.calibration_yaml:
            calibration = path.with_name(path.stem + "_calibration.yaml")
            calibration.write_text(self.calibration_yaml)
            parameters["calibration_file"] = str(calibration.resolve())
        from poulbot.tracking.settings_file import yaml_value

        comment = "".join(f"# {line}\n" for line in header.splitlines())
        section = {"tracker": {"ros__parameters": {k: yaml_value(v) for k, v in parameters.items()}}}
        path.write_text(comment + yaml.safe_dump(section, sort_keys=False, default_flow_style=False))
        return path


def configuration_from_parameters(values: dict[str, Any]) -> TrackerConfiguration:
    """The configuration of a tracker node with these parameter values: the calibration (when named) read for
    the camera's position and kept as text."""
    from poulbot.vision.camera_info_yaml import CalibrationFileError, read_arena_geometry

    calibration_file = str(values.get("calibration_file", "") or "")
    if not calibration_file:
        return TrackerConfiguration(dict(values))
    try:
        centre = tuple(float(v) for v in read_arena_geometry(calibration_file).centre_m)
        text = Path(calibration_file).read_text()
    except (CalibrationFileError, OSError) as error:
        raise TrackerConfigurationError(f"calibration_file {calibration_file}: {error}") from None
    return TrackerConfiguration(dict(values), (centre[0], centre[1], centre[2]), text)


def configuration_from_yaml(text: str, where: str) -> TrackerConfiguration:
    """The configuration a `tracking/config` message carries (its text as `to_yaml` wrote it)."""
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise TrackerConfigurationError(f"{where}: not YAML ({error})") from None
    parameters = (document or {}).get("tracker", {}).get("ros__parameters") if isinstance(document, dict) else None
    if not isinstance(parameters, dict):
        raise TrackerConfigurationError(f"{where}: no 'tracker: ros__parameters:' mapping: not a tracker "
                                        f"configuration")
    position = document.get("camera_position_m")
    if position is not None and (not isinstance(position, list) or len(position) != 3):
        raise TrackerConfigurationError(f"{where}: camera_position_m {position!r} is not [x, y, z]")
    camera = None if position is None else (float(position[0]), float(position[1]), float(position[2]))
    return TrackerConfiguration(parameters, camera, str(document.get("calibration_yaml") or ""))


def configuration_from_settings(path: str | Path) -> TrackerConfiguration:
    """The tracker's section of a params file (a settings.yaml of `poulbot track VIDEO`, a tracker_config.yaml
    of `poulbot track BAG`, a live node's params file); keys it does not name keep their defaults."""
    from poulbot.tracking.footage_tracking import tracker_defaults
    from poulbot.tracking.settings_file import SettingsFileError, check_keys, read_settings

    settings = read_settings(path)
    known = {**tracker_defaults(), "future_stamp_tolerance_s": 1.0}
    try:
        check_keys(settings.tracker, known, "tracker", str(path))
        return configuration_from_parameters(settings.tracker)
    except TrackerConfigurationError as error:
        raise SettingsFileError(f"{path}: {error}") from None
