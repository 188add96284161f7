"""The core's lint and type checks: ruff and mypy over src/poulbot/poulbot with src/poulbot/pyproject.toml.

Like ros2/examples' linter tests, a finding is a failing test whose message is the tool's report. The tools are
the venv's (pinned in requirements.txt): a venv without them skips these tests, naming what to install.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

PROJECT_DIR = Path(__file__).resolve().parents[1]  # src/poulbot: pyproject.toml and the poulbot package
PYPROJECT = PROJECT_DIR / "pyproject.toml"
PACKAGE_DIR = PROJECT_DIR / "poulbot"
TOOL_TIMEOUT_S = 280  # below pytest.ini's 300 s; a cold mypy cache takes about a minute on a busy 2-core machine


def _tool(name: str) -> Path:
    """The venv's executable `name` next to this Python, or a skip saying how to get it."""
    path = Path(sys.executable).parent / name
    if not path.is_file():
        pytest.skip(f"{name} is not installed next to {sys.executable}: pip install -r requirements.txt")
    return path


def _run(command: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        command, cwd=PROJECT_DIR, capture_output=True, text=True, timeout=TOOL_TIMEOUT_S, check=False
    )


def test_pyproject_configures_both_tools() -> None:
    text = PYPROJECT.read_text(encoding="utf-8")
    assert "[tool.ruff" in text and "[tool.mypy]" in text, f"{PYPROJECT} lost its ruff or mypy configuration"


def test_ruff_finds_nothing() -> None:
    ruff = _tool("ruff")
    result = _run([str(ruff), "check", "--config", str(PYPROJECT), "--no-fix", "--output-format=concise",
                   str(PACKAGE_DIR)])
    assert result.returncode == 0, (
        f"ruff check (config {PYPROJECT}) found problems; `ruff check --fix` mends the import order:\n"
        f"{result.stdout}{result.stderr}"
    )


def test_mypy_finds_nothing() -> None:
    mypy = _tool("mypy")
    # The cache (src/poulbot/.mypy_cache, ignored by the .gitignore mypy writes in it) keeps a warm run short.
    result = _run([str(mypy), "--config-file", str(PYPROJECT), str(PACKAGE_DIR)])
    assert result.returncode == 0, f"mypy (config {PYPROJECT}) found problems:\n{result.stdout}{result.stderr}"
