"""The settings file of an offline tracking run (`poulbot track VIDEO`): every setting of the detector and of
the tracker, in ROS 2's params-file form with one section per node, so that the file both reproduces the run
(`poulbot track VIDEO --settings settings.yaml`) and starts the live nodes
(`--ros-args --params-file settings.yaml` for `detector` and `tracker`):

    detector:
      ros__parameters: {calibration_file: /abs/camera.yaml, contrast: dark, threshold: 51, ...}
    tracker:
      ros__parameters: {chick_sigma_m: 1.9, confirm_frames: 3, ...}

Keys are the nodes' parameter names; values are what the run used, automatic ones resolved (the threshold it
chose, the contrast it found, the background image it computed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

SECTIONS = ("detector", "tracker")


class SettingsFileError(ValueError):
    """A settings file that cannot be used: the message names the file, the line where it can, and the fix."""


@dataclass
class Settings:
    detector: dict[str, Any]
    tracker: dict[str, Any]


def yaml_value(value: Any) -> Any:
    """A value as a ROS parameter can hold it: tuples become lists, numpy scalars plain numbers."""
    if isinstance(value, (tuple, list)):
        return [yaml_value(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        return value.item()
    return value


def write_settings(path: str | Path, settings: Settings, header: str = "") -> Path:
    """Write `settings` in params-file form (floats as Python's repr, so that they read back exactly)."""
    document = {name: {"ros__parameters": {key: yaml_value(value) for key, value in getattr(settings, name).items()}}
                for name in SECTIONS}
    for name, section in document.items():
        for key, value in section["ros__parameters"].items():
            if value is None or (isinstance(value, float) and not math.isfinite(value)):
                raise ValueError(f"{name}.{key} = {value!r}: a ROS parameter cannot hold it")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    comment = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    path.write_text(comment + yaml.safe_dump(document, sort_keys=False, default_flow_style=False))
    return path


def read_settings(path: str | Path) -> Settings:
    """The detector's and the tracker's parameters in a params file (sections named after the nodes, or '/**'
    for both). A file that is not a params file, or has neither section, is refused saying so."""
    from poulbot.tooling.ros_params import ParamsFileError, check_params_file

    path = Path(path)
    if not path.is_file():
        raise SettingsFileError(f"{path} does not exist: give the settings.yaml a run of `poulbot track` wrote")
    try:
        sections = [check_params_file(path, f"/{name}") for name in SECTIONS]
    except ParamsFileError as error:
        raise SettingsFileError(str(error)) from None
    if not any(sections):
        raise SettingsFileError(f"{path}: no parameters for the detector or the tracker: expected 'detector:' and "
                                f"'tracker:' sections, each with 'ros__parameters:' (as `poulbot track` writes)")
    return Settings(*({key: _plain(value) for key, value in section.items()} for section in sections))


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def check_keys(given: dict[str, Any], known: dict[str, Any], section: str, where: str) -> None:
    """Refuse keys that are not settings of `section`, and values of another type than the known default's."""
    from poulbot.tooling.ros_params import did_you_mean

    for key, value in given.items():
        if key not in known:
            raise SettingsFileError(f"{where}: {section}: '{key}' is not a setting of the {section}"
                                    f"{did_you_mean(key, list(known))}")
        default = known[key]
        number = (int, float)
        fits = (isinstance(value, bool) == isinstance(default, bool)
                and (isinstance(value, type(default)) or (isinstance(default, float) and isinstance(value, number))
                     or (isinstance(default, list) and isinstance(value, list))))
        if not fits:
            raise SettingsFileError(f"{where}: {section}: {key} = {value!r} is a {type(value).__name__}, expected a "
                                    f"{type(default).__name__} like {default!r}")
