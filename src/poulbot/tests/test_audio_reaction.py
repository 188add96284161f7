"""The distress-call reaction: turn to face the caller, or go to it and stop short; stale or absent calls end it.
Driven in closed loop through the differential-drive model the simulator uses."""
import math

import numpy as np
import pytest

from poulbot.audio.calls import DISTRESS, PLEASURE
from poulbot.audio.simulation import CallPolicy
from poulbot.behavior.experiment import Experiment
from poulbot.behavior.primitives import DistressReaction, DistressReactionParams
from poulbot.behavior.runner import ExperimentRunner
from poulbot.behavior.types import Observation


def _drive(primitive, pose, caller, seconds=40.0, dt=0.1):
    pose = np.array(pose, float)
    for k in range(int(seconds / dt)):
        obs = Observation(time_s=k * dt, pose=pose.copy(), pose_age_s=0.0,
                                 distress_call_m=np.array(caller), distress_call_age_s=1.0)
        command = primitive.step(obs, dt)
        if primitive.done:
            return pose, k * dt
        pose[2] += command.angular_radps * dt
        pose[0] += command.linear_mps * math.cos(pose[2]) * dt
        pose[1] += command.linear_mps * math.sin(pose[2]) * dt
    return pose, math.inf


def test_go_reaches_the_caller_and_stops_short_of_it():
    reaction = DistressReaction(DistressReactionParams(mode="go"))
    pose, when = _drive(reaction, (0.5, 0.5, math.pi), caller=(2.0, 1.8))
    distance = math.dist(pose[:2], (2.0, 1.8))
    assert when < 40 and 0.15 < distance <= 0.26


def test_turn_faces_the_caller_without_moving():
    reaction = DistressReaction(DistressReactionParams(mode="turn"))
    pose, when = _drive(reaction, (1.0, 1.0, 0.0), caller=(1.0, 2.5))
    assert when < 10 and np.allclose(pose[:2], (1.0, 1.0))
    assert abs(math.atan2(math.sin(pose[2] - math.pi / 2), math.cos(pose[2] - math.pi / 2))) <= 0.2


def test_no_fresh_call_stops_and_is_done():
    reaction = DistressReaction()
    stale = Observation(time_s=10.0, pose=np.array([1.0, 1.0, 0.0]), distress_call_m=np.array([2.0, 2.0]),
                               distress_call_age_s=30.0)
    command = reaction.step(stale, 0.1)
    assert reaction.done and command.linear_mps == 0.0
    plain = Observation(time_s=10.0, pose=np.array([1.0, 1.0, 0.0]))      # an observation with no audio at all
    reaction.reset()
    reaction.hear((2.0, 1.0), time_s=9.5)
    command = reaction.step(plain, 0.1)
    assert not reaction.done and command.linear_mps > 0.0


def test_mode_is_checked():
    with pytest.raises(ValueError, match="'turn' or 'go'"):
        DistressReactionParams(mode="run")


def test_call_policy_states_and_rates():
    chicks = np.array([[2.5, 2.5], [0.5, 0.5], [0.6, 0.5], [1.5, 0.5]])
    policy = CallPolicy(seed=1)
    states = policy.states(chicks, np.zeros((0, 2)))
    assert list(states) == [DISTRESS, PLEASURE, PLEASURE, DISTRESS]
    assert list(policy.states(chicks, np.array([[1.6, 0.6]]))) == [DISTRESS, PLEASURE, PLEASURE, PLEASURE]
    assert list(policy.states(chicks, np.zeros((0, 2)), sleeping=[True, False, False, False]))[0] == 0
    calls = []
    for k in range(600):
        calls += policy.step(k * 0.1, 0.1, chicks, np.zeros((0, 2)))
    per_chick = np.bincount([c.chick_index for c in calls], minlength=4) / 60.0
    # isolated: ~4 calls/s within bouts that fill 2/3 of the time; in company: ~0.4 calls/s
    assert 1.8 < per_chick[0] < 3.6 and 0.2 < per_chick[1] < 0.7
    assert {c.call_type for c in calls if c.chick_index == 0} == {DISTRESS}


def test_an_experiment_answers_a_distress_call_from_its_yaml():
    """The primitive is part of the experiment vocabulary: a state machine that rests until a distress call
    is heard, then goes to the caller."""
    document = {
        "experiment": {"name": "answer_distress", "trials": 1},
        "primitives": {"still": {"primitive": "stop"},
                       "answer": {"primitive": "distress_reaction", "mode": "go", "approach_distance_m": 0.25}},
        "initial": "listening",
        "states": {"listening": {"do": ["still"], "transitions": [{"when": "elapsed_s > 1", "to": "answering"}]},
                   "answering": {"do": ["answer"]}},
    }
    experiment = Experiment.from_dict(document, "answer_distress.yaml")
    runner = ExperimentRunner(experiment, dict(experiment.parameters))
    runner.start()
    pose, caller = np.array([1.0, 1.0, 0.0]), np.array([1.0, 2.0])
    commands = []
    for k in range(60):
        observation = Observation(time_s=0.1 * k, pose=pose.copy(), pose_age_s=0.0, tracking_age_s=0.0,
                                  proximity_age_s=0.0, distress_call_m=caller, distress_call_age_s=0.5)
        commands.append(runner.step(observation, 0.1))
    assert all(c.linear_mps == 0.0 and c.angular_radps == 0.0 for c in commands[:5])  # listening
    assert [c.status.active_primitive for c in commands[-1:]] == ["distress_reaction"]
    assert all(c.angular_radps > 0.1 for c in commands[15:])  # turning left, towards the caller (+y)
