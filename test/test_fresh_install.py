"""The core library's dependencies are declared where they are used (issue 25).

- Every third-party import in src/poulbot/poulbot (an AST walk: module level and inside functions) comes from a
  distribution that src/poulbot/pyproject.toml declares, in its core dependencies or in one of its extras.
- Every package.xml declares the ROS packages and the rosdep keys its nodes use, and the core modules they call.
- `pip install` of src/poulbot from its pyproject alone (pyproject.toml and poulbot/ copied, nothing else),
  with the analysis, eval, audio and sim extras, into a fresh venv without system site packages: every module
  of the core imports, and every third-party module the code imports lazily is found; the `ros` extra (the
  ROS wheels, about 330 MB) is left out, its imports are checked against its declaration above.
  It takes PyPI (constraints.txt's versions) the first time and keeps the wheels in a wheelhouse
  (POULBOT_WHEELHOUSE, default ~/.cache/poulbot/fresh-install-wheels): pip's own cache is not written on these
  machines. POULBOT_OFFLINE=1 skips it where no package index can be reached.
"""
from __future__ import annotations

import ast
import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
import time
import xml.etree.ElementTree as ElementTree
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the TOML reader pip itself carries
    from pip._vendor import tomli as tomllib

import pytest
from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "src" / "poulbot"
INSTALLED_EXTRAS = ("analysis", "eval", "audio", "sim", "cluster")
# A module that is the standard library's from Python 3.14 (the code falls back to backports.zstd before).
STDLIB_LATER = {"compression"}
# Imports whose rosdep key is the Python package's Debian name.
ROSDEP_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml", "cv2": "python3-opencv",
               "sklearn": "python3-sklearn", "serial": "python3-serial", "websockets": "python3-websockets"}
# Installed with pip (pyproject's extras), not through rosdep: no key of theirs is relied on.
PIP_ONLY = {"mujoco", "pyroomacoustics", "sounddevice", "soundfile", "rosbags", "mcap", "tqdm", "pyarrow",
            "matplotlib", "trackpy", "motmetrics", "pandas", "lz4", "ruamel", "backports"}
DEPEND_TAGS = ("depend", "exec_depend", "build_export_depend")


def imported_names(path: Path) -> set[str]:
    """Dotted names a file imports (absolute imports), with `from a import b` also giving a.b."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def third_party(names: set[str], *own: str) -> set[str]:
    tops = {name.split(".")[0] for name in names}
    return {top for top in tops if top not in sys.stdlib_module_names and top not in {"__future__", "poulbot", *own}}


def core_imports() -> dict[str, set[str]]:
    """Third-party top-level module -> the core files that import it."""
    found: dict[str, set[str]] = {}
    for path in sorted((CORE / "poulbot").rglob("*.py")):
        for top in third_party(imported_names(path)) - STDLIB_LATER:
            found.setdefault(top, set()).add(str(path.relative_to(CORE)))
    return found


def declared_requirements() -> dict[str, list[Requirement]]:
    """'' (the core) and each extra -> its requirements, as pyproject.toml says."""
    project = tomllib.loads((CORE / "pyproject.toml").read_text())["project"]
    groups = {"": [Requirement(text) for text in project["dependencies"]]}
    for extra, texts in project.get("optional-dependencies", {}).items():
        groups[extra] = [Requirement(text) for text in texts if not text.startswith("poulbot[")]
    return groups


def closure(requirements: list[Requirement]) -> set[str]:
    """The distributions these requirements bring in (installed metadata of this venv), canonical names."""
    seen: set[str] = set()
    pending = [(req, set(req.extras)) for req in requirements]
    while pending:
        req, extras = pending.pop()
        name = canonicalize_name(req.name)
        if name in seen:
            continue
        seen.add(name)
        try:
            requires = importlib.metadata.requires(req.name) or []
        except importlib.metadata.PackageNotFoundError:
            continue
        for text in requires:
            sub = Requirement(text)
            environments = [dict(default_environment(), extra=extra) for extra in (extras or {""})]
            if sub.marker is None or any(sub.marker.evaluate(env) for env in environments):
                pending.append((sub, set(sub.extras)))
    return seen


def test_every_third_party_import_of_the_core_is_declared_in_its_pyproject():
    groups = declared_requirements()
    brought = {group: closure(requirements) for group, requirements in groups.items()}
    distributions = importlib.metadata.packages_distributions()
    undeclared = []
    for top, files in sorted(core_imports().items()):
        names = {canonicalize_name(d) for d in distributions.get(top, [])}
        if not names:
            undeclared.append(f"{top} (not installed here: which distribution?) in {sorted(files)[:3]}")
        elif not any(names & dists for dists in brought.values()):
            undeclared.append(f"{top} ({', '.join(sorted(names))}) in {sorted(files)[:3]}")
    assert not undeclared, ("imported by the core but not declared in src/poulbot/pyproject.toml (add it to "
                            "dependencies or to an extra): " + "; ".join(undeclared))
    assert {"ros", "analysis", "eval", "sim", "audio"} <= set(groups)


def _package_imports(package: Path) -> set[str]:
    """What a ROS package's nodes import, and what the core modules they import do (one level)."""
    direct: set[str] = set()
    for path in (package / package.name).rglob("*.py"):
        direct |= imported_names(path)
    used = third_party(direct, package.name)
    for name in {name for name in direct if name.startswith("poulbot.")}:
        path = CORE / Path(*name.split("."))
        source = path.with_suffix(".py") if path.with_suffix(".py").is_file() else path / "__init__.py"
        if source.is_file():
            used |= third_party(imported_names(source), package.name)
    return used


def _declared_keys(package: Path) -> set[str]:
    tree = ElementTree.parse(package / "package.xml")
    return {element.text.strip() for tag in DEPEND_TAGS for element in tree.iter(tag) if element.text}


PYTHON_PACKAGES = sorted(p.parent.name for p in ROOT.glob("poulbot_*/setup.py"))


@pytest.mark.parametrize("name", PYTHON_PACKAGES)
def test_package_xml_declares_what_the_package_uses(name):
    package = ROOT / name
    needed = set()
    for top in _package_imports(package) - PIP_ONLY - STDLIB_LATER:
        needed.add(ROSDEP_KEYS.get(top, top))  # anything else is a ROS package, its key its name
    missing = sorted(needed - _declared_keys(package))
    assert not missing, f"{name}/package.xml does not declare {missing}: add <exec_depend> lines"


def test_the_interface_package_declares_every_package_its_definitions_name():
    package = ROOT / "poulbot_msgs"
    named = set()
    for path in [*package.glob("msg/*.msg"), *package.glob("srv/*.srv"), *package.glob("action/*.action")]:
        for line in path.read_text().splitlines():
            match = re.match(r"\s*([a-z][a-z0-9_]*)/[A-Z]\w*", line.split("#")[0])
            if match:
                named.add(match.group(1))
    assert named, "no field of another package found: the scan is broken"
    missing = sorted(named - _declared_keys(package) - {"poulbot_msgs"})
    assert not missing, f"poulbot_msgs/package.xml does not declare {missing}: add <depend> lines"


# --- the fresh venv ----------------------------------------------------------------------------------------------
CHECK_SCRIPT = r"""
import ast, importlib, importlib.util, json, pkgutil, sys
from pathlib import Path
import poulbot
skip = set(sys.argv[1].split(","))
failed = {}
modules = [m.name for m in pkgutil.walk_packages(poulbot.__path__, "poulbot.")]
for name in modules:
    try:
        importlib.import_module(name)
    except Exception as error:
        failed[name] = f"{type(error).__name__}: {error}"
missing = {}
root = Path(poulbot.__file__).parent
for path in root.rglob("*.py"):
    for node in ast.walk(ast.parse(path.read_text())):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
            [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module else [])
        for top in {n.split(".")[0] for n in names} - skip - set(sys.stdlib_module_names):
            if importlib.util.find_spec(top) is None:
                missing.setdefault(top, str(path.relative_to(root)))
print(json.dumps({"modules": len(modules), "failed": failed, "missing": missing,
                  "location": str(root)}))
"""


def _ros_modules() -> set[str]:
    """Top-level modules that only the `ros` extra brings (left out of the fresh venv)."""
    ros = closure(declared_requirements()["ros"])
    others = set().union(*(closure(reqs) for group, reqs in declared_requirements().items() if group != "ros"))
    distributions = importlib.metadata.packages_distributions()
    return {top for top, dists in distributions.items()
            if {canonicalize_name(d) for d in dists} & ros and not {canonicalize_name(d) for d in dists} & others}


def _pip(python: Path, *arguments: str, timeout_s: float) -> subprocess.CompletedProcess:
    return subprocess.run([str(python), "-m", "pip", "--disable-pip-version-check", *arguments],
                          capture_output=True, text=True, timeout=timeout_s)


def _fill_wheelhouse(python: Path, wheelhouse: Path, target: str) -> None:
    """Wheels of everything the install needs (sdists built once), and the build backend, from the index."""
    constraints = ["-c", str(ROOT / "constraints.txt")]
    steps = [("wheel", "-w", str(wheelhouse), "--find-links", str(wheelhouse), target, *constraints),
             ("download", "-d", str(wheelhouse), "setuptools>=64", "wheel")]
    for step in steps:
        result = _pip(python, *step, timeout_s=600)
        if result.returncode != 0:
            pytest.fail(f"pip {step[0]} from the package index failed (set POULBOT_OFFLINE=1 to skip this test "
                        f"where no index can be reached):\n{result.stdout[-2000:]}\n{result.stderr[-3000:]}")
    for built in wheelhouse.glob("poulbot-*.whl"):
        built.unlink()  # our own wheel: always built afresh from the source


@pytest.mark.timeout(1200)
@pytest.mark.skipif(os.environ.get("POULBOT_OFFLINE") == "1", reason="POULBOT_OFFLINE=1: no package index here, "
                    "and the fresh install needs one the first time (its wheels are then kept)")
def test_the_core_installs_into_a_fresh_venv_from_its_pyproject_alone_and_every_module_imports(tmp_path):
    started = time.monotonic()
    source = tmp_path / "poulbot-src"
    source.mkdir()
    shutil.copy2(CORE / "pyproject.toml", source)
    shutil.copytree(CORE / "poulbot", source / "poulbot", ignore=shutil.ignore_patterns("__pycache__"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    assert "include-system-site-packages = false" in (venv / "pyvenv.cfg").read_text()
    wheelhouse = Path(os.environ.get("POULBOT_WHEELHOUSE", Path.home() / ".cache/poulbot/fresh-install-wheels"))
    wheelhouse.mkdir(parents=True, exist_ok=True)
    target = f"{source}[{','.join(INSTALLED_EXTRAS)}]"
    install = ("install", "--no-index", "--find-links", str(wheelhouse), "--no-compile", target,
               "-c", str(ROOT / "constraints.txt"))
    result = _pip(python, *install, timeout_s=600)
    missing_wheel = ("No matching distribution", "ResolutionImpossible", "conflict is caused by")
    if result.returncode != 0 and any(text in result.stderr + result.stdout for text in missing_wheel):
        _fill_wheelhouse(python, wheelhouse, target)  # the first run, or a new dependency
        result = _pip(python, *install, timeout_s=600)
    assert result.returncode == 0, f"pip install failed:\n{result.stdout[-2000:]}\n{result.stderr[-3000:]}"
    installed_s = time.monotonic() - started
    not_installed = sorted(_ros_modules() | STDLIB_LATER)
    checked = subprocess.run([str(python), "-I", "-c", CHECK_SCRIPT, ",".join(not_installed)],
                             capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert checked.returncode == 0, checked.stderr[-3000:]
    import json

    report = json.loads(checked.stdout.strip().splitlines()[-1])
    print(f"fresh venv: installed in {installed_s:.0f} s, {report['modules']} modules imported in "
          f"{time.monotonic() - started - installed_s:.0f} s")
    assert report["location"].startswith(str(venv)), "the venv imported poulbot from elsewhere"
    assert report["modules"] > 100
    assert not report["failed"], f"modules that do not import in a fresh install: {report['failed']}"
    assert not report["missing"], f"lazily imported modules the install does not bring: {report['missing']}"
