"""Layers: what reads real recordings, drives the real robot or hears the real microphones imports nothing of the
simulators (poulbot.sim, the sound simulation): the shared facts live in poulbot.robot.body, poulbot.chicks and
poulbot.audio.calls. Checked in a fresh interpreter, so that no other test's imports hide a dependency."""
import subprocess
import sys

import pytest

REAL_SIDE = [
    "poulbot.analysis.classify", "poulbot.analysis.features", "poulbot.analysis.leadership", "poulbot.analysis.report",
    "poulbot.analysis.trajectories",
    "poulbot.robot.aseba_codec", "poulbot.robot.aseba_link", "poulbot.robot.aseba_stream", "poulbot.robot.aseba_table",
    "poulbot.robot.body", "poulbot.robot.commands", "poulbot.robot.wheels",
    "poulbot.audio.calls", "poulbot.audio.detection", "poulbot.audio.localisation", "poulbot.audio.frames",
    "poulbot.audio.recording", "poulbot.audio.pipeline", "poulbot.audio.fusion",
    "poulbot.chicks", "poulbot.behavior.random_walk", "poulbot.behavior.safety",
]
SIMULATION = ("poulbot.sim", "poulbot.audio.simulation")


@pytest.mark.parametrize("module", REAL_SIDE)
def test_real_side_imports_no_simulation(module):
    probe = (f"import sys, {module}\n"
             f"print(' '.join(sorted(m for m in sys.modules if m.startswith({SIMULATION!r}))))")
    loaded = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert loaded.returncode == 0, loaded.stderr
    assert loaded.stdout.split() == [], f"{module} pulls in {loaded.stdout.strip()}"
