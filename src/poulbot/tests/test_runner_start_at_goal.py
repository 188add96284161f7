"""A leadership trial whose start and goal coincide would end "done in 0.0 s" at every trial: the runner
refuses it at the session's start with the reason, the trial unfinished (poulbot.behavior.runner)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from poulbot.behavior.experiment import Experiment
from poulbot.behavior.runner import ExperimentRunner
from poulbot.behavior.types import Observation

EXPERIMENTS = Path(__file__).resolve().parents[3] / "poulbot_behavior" / "config" / "experiments"


def _started(name: str, **values) -> tuple[ExperimentRunner, list]:
    experiment = Experiment.load(EXPERIMENTS / f"{name}.yaml")
    runner = ExperimentRunner(experiment, {**experiment.parameters, **values})
    runner.start()
    pose = np.array([2.7, 2.7, 0.0])
    decision = runner.step(Observation(pose=pose, pose_age_s=0.0, tracking_age_s=0.0), 0.1)
    return runner, decision.events


def test_a_leadership_session_whose_start_is_its_goal_is_refused_with_the_reason():
    runner, events = _started("leadership_test", start_point="corner_b", goal_point="corner_b")
    assert not runner.running and runner.trials_done == 0
    ends = {e.kind: e for e in events if e.kind in ("trial_end", "session_end")}
    assert ends["trial_end"].data["completed"] == "false"
    reason = ends["session_end"].data["reason"]
    assert "start (corner_b) and the goal (corner_b)" in reason and "start_point / goal_point" in reason, reason


def test_a_leadership_session_from_a_to_b_starts_and_an_individual_test_ignores_its_goal():
    runner, events = _started("leadership_test", start_point="corner_a", goal_point="corner_b")
    assert runner.running or runner.trials_done == 1  # the robot placed at B ends trial 1: not refused
    assert not any("refused" in e.data.get("reason", "") for e in events)
    experiment = Experiment.load(EXPERIMENTS / "individual_test.yaml")
    runner = ExperimentRunner(experiment, dict(experiment.parameters))
    runner.experiment.settings["goal"] = runner.experiment.settings["start"]
    runner.start()
    assert runner.running  # it never heads for a goal: nothing to refuse
