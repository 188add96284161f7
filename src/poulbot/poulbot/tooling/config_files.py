"""Where a node finds the configuration files of its package: the installed share folder (`make build`), else
the source tree beside the node's module (a node run from a checkout that was never built)."""
from __future__ import annotations

import os
from pathlib import Path

from poulbot.tooling.packages import PackageNotFoundError, package_share


def package_config_file(package: str, relative: str, node_file: str | os.PathLike) -> Path:
    """`config/<relative>` of ROS package `package`: in its share folder, else beside `node_file` (the node
    module's `__file__`, in <package>/<package>/) in the source tree."""
    try:
        return package_share(package) / "config" / relative
    except PackageNotFoundError:
        return Path(node_file).resolve().parents[1] / "config" / relative


def named_config_file(value: str, package: str, folder: str, node_file: str | os.PathLike) -> Path:
    """The file a parameter names: a path as given when it is one (a .yaml or .yml name, or a file that
    exists), else the package's `config/<folder>/<value>.yaml` (e.g. scenario `group_test`)."""
    path = Path(value)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return path
    return package_config_file(package, f"{folder}/{value}.yaml", node_file)
