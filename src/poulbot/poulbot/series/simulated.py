"""A series' trials in the simulator: the kinematic arena with the behaviour core driving the robot
(`poulbot.sim.recordings`, the analysis' own simulated recordings), perception as a tracker would give it: the
truth, but with a track lost now and then and reborn under a new id, so that one animal's track comes in
pieces (which the per-animal analysis merges)."""
from __future__ import annotations

import zlib

import numpy as np

from poulbot.analysis.trajectories import Trajectories
from poulbot.chicks import CLASS_CODES, CLASS_CODES_BY_NAME, IMPRINTED
from poulbot.series.schedule import PlannedTrial, Series

LOST_FOR_S = (0.5, 2.0)  # how long a lost track stays unseen before it is reborn


def chick_class(series: Series, chick_id: str) -> int:
    """A simulated chick's class: its `sim_class`, else drawn once per chick (seeded by the series and the id)
    in the population's proportions, so that it is the same animal in every trial."""
    from poulbot.sim.kinematic_arena import ChickPopulation

    chick = series.chicks[chick_id]
    if chick.sim_class:
        return CLASS_CODES_BY_NAME[chick.sim_class]
    population = ChickPopulation()
    fractions = np.array([population.class_fractions[c] for c in CLASS_CODES], float)
    rng = np.random.default_rng([series.seed, zlib.crc32(chick_id.encode())])
    return int(rng.choice(CLASS_CODES, p=fractions / fractions.sum()))


def fragment_tracks(trajectories: Trajectories, breaks_per_min: float, seed: int) -> Trajectories:
    """Every track cut where a Poisson process of `breaks_per_min` loses it: unseen for LOST_FOR_S, then a new
    track id. Classes (the simulator's truth) follow the pieces."""
    rng = np.random.default_rng([seed, 11])
    t = trajectories.time_s
    columns: list[np.ndarray] = []
    ids: list[str] = []
    classes: dict[str, int] = {}
    for j, track in enumerate(trajectories.chick_ids):
        xy = trajectories.chick_xy[:, j].copy()
        rate_per_s = breaks_per_min / 60.0
        breaks = np.sort(rng.uniform(t[0], t[-1], rng.poisson(rate_per_s * trajectories.duration_s)))
        edges = [t[0] - 1.0]
        for start in breaks:
            if start <= edges[-1]:
                continue
            gap = rng.uniform(*LOST_FOR_S)
            xy[(t >= start) & (t < start + gap)] = np.nan
            edges.append(start + gap)
        for low, high in zip(edges, edges[1:] + [t[-1] + 1.0]):
            piece = np.where(((t >= low) & (t < high))[:, None], xy, np.nan)
            if not np.any(np.isfinite(piece[:, 0])):
                continue
            new_id = str(len(ids) + 1)
            columns.append(piece)
            ids.append(new_id)
            if track in trajectories.chick_classes:
                classes[new_id] = trajectories.chick_classes[track]
    chick_xy = np.stack(columns, axis=1) if columns else np.empty((len(t), 0, 2))
    return Trajectories(t, ids, chick_xy, list(trajectories.robot_ids), trajectories.robot_xy,
                        trajectories.robot_heading, list(trajectories.events), classes, trajectories.source)


def simulate_trial(series: Series, trial: PlannedTrial) -> tuple[Trajectories, dict[str, str]]:
    """The trial's recording, and each chick's simulated class (by name) for the trial's metadata."""
    from poulbot.chicks import CLASS_NAMES
    from poulbot.sim.recordings import group_test, individual_test

    classes = {c: chick_class(series, c) for c in trial.chicks}
    if trial.trial_type == "individual":
        recording = individual_test(classes[trial.chicks[0]], trial.seed, trial.duration_s, series.dt_s,
                                    name=trial.key, **trial.parameters)
    else:
        share = float(np.mean([classes[c] == IMPRINTED for c in trial.chicks]))
        recording = group_test(trial.seed, len(trial.chicks), share, trial.duration_s, min(series.dt_s, 0.1),
                               name=trial.key, **trial.parameters)
    recording = fragment_tracks(recording, series.track_breaks_per_min, trial.seed)
    return recording, {c: CLASS_NAMES[k] for c, k in classes.items()}
