"""Reading the project's YAML files (scenarios, experiments, calibrations, ASEBA tables, corrections) with errors
that name the file, within the bounds of `poulbot.safe_yaml` (size, aliases, depth, duplicate keys)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from poulbot.safe_yaml import SafeYamlError, read_yaml_file


def read_yaml(path: str | Path, error_type: type[Exception], what: str) -> Any:
    """The document in `path`; a missing file, bad YAML or a file over the bounds raises `error_type` saying
    which `what` file, and where in it."""
    try:
        return read_yaml_file(path, what)[0]
    except SafeYamlError as error:
        raise error_type(str(error)) from None
