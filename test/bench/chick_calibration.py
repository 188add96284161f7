"""The simulated chick population beside the paper's figures (issue 24, item 1): per class, the individual test's
d_m (mean chick-robot distance), v_m (mean speed) and delta_m (mean absolute angle between the chick's velocity and
the direction to the robot) over simulated series, with their spread and how much the classes overlap, then
Fisher's LDA trained on one series and tested on the others (every rotation), beside the paper's 97 %.

The series are poulbot.sim.recordings.individual_series (the kinematic arena's population model, the behaviour's
individual_test.yaml driving the robot, ideal perception), features from poulbot.analysis.features, the
classifier poulbot.analysis.classify. The paper (Gribovskiy et al. 2010, section VI-A and Fig. 7) gives: 59 chicks
over three experimental series; imprinted chicks follow the robot, non-imprinted mainly stay on the spot where
released and sometimes sleep, avoiding chicks run along the walls keeping as far from the robot as they can; the
LDA trained on one series classifies the two others 97 % correctly. It prints no per-class numbers: Fig. 7 plots
the d_m - v_m clusters without a table, so the per-class targets are its qualitative description, and the check
that matters is the classifier's figure (within 3 points of 97 %, not at 100 %), with the directions the paper's
description and the definition of delta_m imply (heading at random gives 90 degrees).

Then the group test (VI-B, Fig. 8): the leadership test's behaviour leading a group of imprinted chicks of the same
preset from corner A to B and back (recordings' closed loop, ideal perception); the waiting and fetching episodes
counted, and the Fig. 8 measures (poulbot.analysis.leadership: correlation of the robot's and the group centre's
positions on the diagonal, and the following lag) printed beside the paper's description of its Fig. 8.

    python test/bench/chick_calibration.py [--preset lab] [--series 1 2 3] [--chicks 20] [--duration 45] [--dt 0.2]
                                           [--group-chicks 8] [--group-seeds 1 2 3] [--group-duration 400]
"""
from __future__ import annotations

import argparse
import itertools

import numpy as np

PAPER_CLASS_TEXT = {
    "imprinted": "follow the robot: d_m small, delta_m small (< 90 deg)",
    "non_imprinted": "stay on the spot, sometimes sleep: v_m low, delta_m ~90 deg (no attention to the robot)",
    "avoiding": "run along the walls, far from the robot: d_m large, v_m high, delta_m > 90 deg",
}
PAPER_FIG8 = ("after some initial time the group demonstrates a stable following behaviour; horizontal sections of "
              "the robot's trace (not in the corners) are the robot stopped, waiting until the chicks join it")
PAPER_CHICKS, PAPER_SERIES, PAPER_ACCURACY = 59, 3, 0.97
COLUMNS = (("d_m", "d_m m", 1.0), ("v_m", "v_m cm/s", 100.0), ("delta_m_rad", "delta_m deg", 180.0 / np.pi))


def simulated_tables(seeds, chicks: int, duration_s: float, dt_s: float, preset: str):
    from poulbot.analysis.features import FeatureTable, recording_features
    from poulbot.sim.presets import preset_population
    from poulbot.sim.recordings import individual_series

    population = preset_population(preset)
    return [FeatureTable.concatenate([recording_features(t) for t in
                                      individual_series(seed, chicks, duration_s, dt_s, population)])
            for seed in seeds]


def group_run(seed: int, chicks: int, duration_s: float, preset: str, imprinted_fraction: float = 1.0,
              dt_s: float = 0.1):
    """The leadership test with `chicks` chicks of `preset`, `imprinted_fraction` of them imprinted and the rest
    non-imprinted (as recordings.group_test, which has no population argument: its closed loop is used
    directly)."""
    from poulbot.analysis.trajectories import Trajectories
    from poulbot.sim import recordings
    from poulbot.sim.kinematic_arena import KinematicArena
    from poulbot.sim.presets import preset_population

    arena = KinematicArena(chick_count=chicks, seed=seed,
                           population=preset_population(preset, imprinted_fraction=imprinted_fraction,
                                                             avoiding_fraction=0.0))
    arena.robot.pose = np.array([0.3, 0.3, np.pi / 4])
    runner = recordings._runner("leadership_test", seed)
    times, xy, poses, events = recordings._run(arena, runner, duration_s, dt_s, 0.0)
    ids = [str(i + 1) for i in range(chicks)]
    return Trajectories(times, ids, xy, ["poulbot1"], poses[:, None, :2], poses[:, None, 2], events,
                        {i: int(c) for i, c in zip(ids, arena.classes)}, f"group_{preset}_seed{seed}")


def leadership_lines(seeds, chicks: int, duration_s: float, preset: str, imprinted_fraction: float = 1.0) -> list[str]:
    """Per group run: trials done, waiting and fetching episodes (count, total time), the Fig. 8 measures."""
    from poulbot.analysis.leadership import leadership

    lines, totals = [], {"waiting": 0, "fetching": 0}
    for seed in seeds:
        trajectories = group_run(seed, chicks, duration_s, preset, imprinted_fraction)
        result = leadership(trajectories)
        summary = result.summary()
        trials = sum(e.kind == "trial_end" for e in trajectories.events)
        episodes = summary["episodes"]
        counts = {state: episodes.get(state, {"count": 0, "total_s": 0.0}) for state in ("waiting", "fetching")}
        for state in totals:
            totals[state] += counts[state]["count"]
        lines.append(f"seed {seed}: {summary['duration_s']:.0f} s, {trials} trials; waiting {counts['waiting']['count']} "
                     f"({counts['waiting']['total_s']:.0f} s), fetching {counts['fetching']['count']} "
                     f"({counts['fetching']['total_s']:.0f} s); robot-group distance mean "
                     f"{summary['robot_group_distance_mean_m']:.2f} m, dispersion mean {summary['dispersion_mean_m']:.2f} m; "
                     f"diagonal correlation {result.correlation:.2f}, following lag {result.lag_s:.1f} s "
                     f"(velocity correlation {result.lag_correlation:.2f})")
    lines.append(f"total over {len(seeds)} runs: waiting {totals['waiting']}, fetching {totals['fetching']}"
                 + ("" if totals["waiting"] + totals["fetching"] else "  (the robot never had to wait or fetch)"))
    lines.append(f"the paper (Fig. 8): {PAPER_FIG8}")
    return lines


def class_table(table) -> list[str]:
    """Per class and feature: mean +- sd and the 5-95 % range, beside the paper's description."""
    from poulbot.chicks import CLASS_CODES, CLASS_NAMES

    lines = [f"{'class':14s} {'n':>3s} " + " ".join(f"{label + ' mean+-sd [5-95 %]':>34s}" for _, label, _ in COLUMNS)
             + "   the paper (VI-A)"]
    for code in CLASS_CODES:
        rows = table.true_class == code
        cells = []
        for column, _, unit in COLUMNS:
            values = table.values[column][rows] * unit
            values = values[np.isfinite(values)]
            if len(values) == 0:
                cells.append(f"{'-':>34s}")
                continue
            low, high = np.percentile(values, [5, 95])
            cells.append(f"{values.mean():8.2f} +- {values.std():6.2f} [{low:6.2f}-{high:6.2f}]")
        name = CLASS_NAMES[code]
        lines.append(f"{name:14s} {int(rows.sum()):3d} " + " ".join(cells) + f"   {PAPER_CLASS_TEXT.get(name, '')}")
    return lines


def overlap_lines(table) -> list[str]:
    """How far apart each pair of classes is in the three features: the separation per feature (difference of
    means over the pooled sd, Cohen's d), and the fraction of the pair's chicks nearer (in
    standardised features) to the other class's mean than to their own."""
    from poulbot.chicks import CLASS_CODES, CLASS_NAMES

    x = table.matrix()
    usable = np.all(np.isfinite(x), axis=1)
    x, classes = x[usable], table.true_class[usable]
    z = (x - x.mean(axis=0)) / np.maximum(x.std(axis=0), 1e-12)
    lines = []
    for a, b in itertools.combinations(CLASS_CODES, 2):
        xa, xb = x[classes == a], x[classes == b]
        if len(xa) < 2 or len(xb) < 2:
            continue
        pooled = np.sqrt((xa.var(axis=0) + xb.var(axis=0)) / 2)
        separation = np.abs(xa.mean(axis=0) - xb.mean(axis=0)) / np.maximum(pooled, 1e-12)
        za, zb = z[classes == a], z[classes == b]
        ma, mb = za.mean(axis=0), zb.mean(axis=0)
        wrong = (np.sum(np.linalg.norm(za - mb, axis=1) < np.linalg.norm(za - ma, axis=1))
                 + np.sum(np.linalg.norm(zb - ma, axis=1) < np.linalg.norm(zb - mb, axis=1)))
        lines.append(f"{CLASS_NAMES[a]:>13s} / {CLASS_NAMES[b]:<13s} separation (|mean difference| / sd): "
                     + ", ".join(f"{label.split()[0]} {s:5.1f}" for (_, label, _), s in zip(COLUMNS, separation))
                     + f"; nearer the other class's mean: {wrong}/{len(za) + len(zb)}")
    return lines


def rotation_lines(tables, seeds) -> tuple[list[str], list[float]]:
    """LDA trained on each series, tested on the others together."""
    from poulbot.analysis import classify
    from poulbot.analysis.features import FeatureTable

    lines, accuracies = [], []
    for index, seed in enumerate(seeds):
        model = classify.train(tables[index])
        others = FeatureTable.concatenate([t for k, t in enumerate(tables) if k != index])
        scores = classify.score(others.true_class, classify.predict(model, others))
        accuracies.append(scores.accuracy)
        lines.append(f"trained on series {seed} ({len(tables[index])} chicks, training {model.training_accuracy:.1%}), "
                     f"tested on the {len(seeds) - 1} others ({scores.count} chicks): {scores.accuracy:.1%}")
    return lines, accuracies


def main() -> None:
    from poulbot.analysis.features import FeatureTable
    from poulbot.sim.presets import PRESETS

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--series", type=int, nargs="+", default=[1, 2, 3], help="simulator seeds, one per series")
    parser.add_argument("--chicks", type=int, default=20, help="chicks per series (the paper: 59 over 3 series)")
    parser.add_argument("--duration", type=float, default=45.0, metavar="S", help="length of each individual test")
    parser.add_argument("--dt", type=float, default=0.2, metavar="S", help="time step of the simulation")
    parser.add_argument("--preset", choices=sorted(PRESETS), default="lab", help="the chicks' preset (default lab)")
    parser.add_argument("--group-chicks", type=int, default=8, help="imprinted chicks in the group test")
    parser.add_argument("--group-seeds", type=int, nargs="*", default=[1, 2, 3],
                        help="one group test each (none: skip the group test)")
    parser.add_argument("--group-duration", type=float, default=400.0, metavar="S",
                        help="longest group test (it ends after the leadership test's trials)")
    parser.add_argument("--smoke", action="store_true",
                        help="a short sketch (CI): 2 series of 6 chicks for 10 s, one 30 s group test")
    args = parser.parse_args()
    if args.smoke:
        args.series, args.chicks, args.duration = args.series[:2], 6, 10.0
        args.group_seeds, args.group_duration = args.group_seeds[:1], 30.0
        print("smoke sketch (2 series x 6 chicks x 10 s, one 30 s group test): its figures are NOT the result")
    if len(args.series) < 2:
        parser.error("--series: at least two seeds (train on one, test on the others)")
    tables = simulated_tables(args.series, args.chicks, args.duration, args.dt, args.preset)
    everything = FeatureTable.concatenate(tables)
    print(f"preset {args.preset}; simulated: {len(args.series)} series x {args.chicks} chicks, {args.duration:g} s "
          f"individual tests (dt {args.dt:g} s); the paper: {PAPER_CHICKS} chicks over {PAPER_SERIES} series")
    print("\n".join(class_table(everything)))
    print("class overlap (all series together):")
    print("\n".join("  " + line for line in overlap_lines(everything)))
    lines, accuracies = rotation_lines(tables, args.series)
    print("Fisher's LDA, trained on one series, tested on the others:")
    print("\n".join("  " + line for line in lines))
    mean = float(np.mean(accuracies))
    within = "within" if abs(mean - PAPER_ACCURACY) <= 0.03 else "NOT within"
    perfect = sum(a == 1.0 for a in accuracies)
    verdict = (f"{within} 3 points of the paper; {perfect} of {len(accuracies)} rotations at 100 % "
               + ("(the classes overlap less than the paper's)" if perfect else "(none perfect)"))
    print(f"  mean {mean:.1%} (range {min(accuracies):.1%}-{max(accuracies):.1%}); the paper: "
          f"{PAPER_ACCURACY:.0%} (one training series, two validation series): {verdict}")
    if args.group_seeds:
        print(f"group test (leadership_test.yaml, {args.group_chicks} imprinted chicks of preset {args.preset}, "
              f"up to {args.group_duration:g} s):")
        print("\n".join("  " + line for line in leadership_lines(args.group_seeds, args.group_chicks,
                                                                 args.group_duration, args.preset)))


if __name__ == "__main__":
    main()
