"""Tracking accuracy on the simulator, ours and its peers side by side on the same detector output (MOTA, IDF1,
identity switches, with motmetrics); the real clips are test/bench/tracking_real.py's:
(a) simulated group tests with 1, 5, 10 and 20 chicks: the robot shuttles along a wall and turns back through
    the group that follows it (clumps, chicks beside and behind its body); truth from the simulator, gate 5 cm;
(b) a clump: 25 chicks released within 10 cm of one point (the simulator widens the disc to keep chicks a body
    apart: the bench prints how far from the point they start), scored over the first 60 s from frame 0.
Peers: blob centroids + nearest-neighbour linking (the approach the paper rejected), trackpy's linker on the blob
centroids, scikit-learn's BayesianGaussianMixture on its own (N components, warm-started, covariance prior the
chick's spread measured from the run's blobs), and our tracker with scikit-learn's mixture inside.
Goals: (a) with 10 chicks MOTA >= 0.97, IDF1 >= 0.95, at most 1 switch per chick per 10 minutes; (b) IDF1 >= 0.9.

(a) runs once per simulator seed (--seeds) and scores the runs together, as one long run: one seed's minute
differs a lot from another's (10 chicks, one minute each: MOTA 0.95-0.997, 0-9 switches). The switch goal is a
rate of rare events (about 1 per 100 chick-minutes), so the default 5 minutes only sketch it: measure it over 40
minutes or more, e.g. --chicks 10 --seeds $(seq 81 120) --no-sklearn --no-zebrafish (about 20 min).

    python test/bench/tracking_accuracy.py [--smoke] [--duration S] [--chicks 1 5 10 20] [--seeds 21 22 23 24 25]
                                           [--no-sklearn] [--no-clump] [--no-cache]
    python test/bench/tracking_accuracy.py --chicks      # the clump only
"""
from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

# Switches come about once per 100 chick-minutes, in bursts (most minutes have none): over 40 minutes of 10 chicks
# one filter seed's count still varies by about +-6 around ~37.
RATE_MINUTES = 40


CLUMP_CHICKS, CLUMP_RADIUS_M, CLUMP_SECONDS = 25, 0.10, 60.0


def trackers(settings: dict, with_sklearn: bool, chicks: int, animals: int | None = None):
    """The settings' trackers (ours told N = `animals` when given and TrackerConfig knows it) and, with
    scikit-learn, the standalone mixture with `chicks` components, configured from each run's own blobs; ours
    with scikit-learn inside only when N is not given (with 25 chicks it takes about 4 CPU s a frame)."""
    from poulbot.evaluation.accuracy import IN_TRACKER_BGM, STANDALONE_BGM, ours_config, standard_trackers
    from poulbot.evaluation.peers import standalone_mixture_tracks

    options = dict(settings)
    config, _ = ours_config(animals, **options.pop("config"))
    chosen = standard_trackers(config, **options)
    if with_sklearn:
        chosen[STANDALONE_BGM] = lambda sequence: standalone_mixture_tracks(sequence, chicks)
    if not with_sklearn or animals is not None:
        chosen.pop(IN_TRACKER_BGM)
    return chosen


def simulated(use_cache: bool, **arguments):
    """simulated_sequence(**arguments), from the cache unless told not to (keyed by the simulator's and the
    detectors' sources and the scenario file)."""
    from poulbot.evaluation.cache import cached
    from poulbot.evaluation.sequences import DEFAULT_SCENARIO, simulated_sequence

    if not use_cache:
        return simulated_sequence(**arguments)
    return cached(simulated_sequence, [arguments.get("scenario_path") or DEFAULT_SCENARIO], **arguments)


def run_table(sequences, settings: dict, with_sklearn: bool, chicks: int, per_chick_rate: bool = True,
              animals: int | None = None) -> tuple[dict, object]:
    """Every tracker on each of `sequences` (independent runs), scored over all of them together."""
    from poulbot.evaluation.accuracy import format_table, pooled, score, switch_contexts

    results, seconds = {}, {}
    sequences = sequences if isinstance(sequences, list) else [sequences]
    for name, run in trackers(settings, with_sklearn, chicks, animals).items():
        started = time.process_time()
        sequence, tracks = pooled([(s, run(s)) for s in sequences])
        seconds[name] = time.process_time() - started
        results[name] = (score(sequence, tracks), score(sequence, tracks, visible=True))
        if name.startswith("ours"):
            contexts = switch_contexts(sequence, tracks)
    print(format_table(f"{sequence.name}: {len(sequence.observations)} frames, {sequence.duration_s:.0f} s", results,
                       chicks if per_chick_rate else None, sequence.duration_s))
    hidden = sum(int((~frame.visible).sum()) for frame in sequence.truth)
    objects = sum(len(frame.ids) for frame in sequence.truth)
    print(f"  truth: {objects} objects over the frames, {hidden} of them hidden behind the robot (a tracker that "
          f"never guesses where a hidden chick is scores MOTA <= {1 - hidden / max(objects, 1):.3f}); "
          "tracker CPU s: " + ", ".join(f"{name.split(' ')[0]} {s:.1f}" for name, s in seconds.items()))
    print("  where our identity switches happen: " + ", ".join(f"{n} {where}" for where, n in contexts.items()))
    sys.stdout.flush()
    return results, sequence


def clump_goal(args, with_sklearn: bool) -> str:
    """25 chicks released in a clump, scored from frame 0 on every chick (hidden ones too)."""
    import numpy as np

    from poulbot.evaluation.accuracy import CHICK_SETTINGS, OURS, ours_config

    duration = 3.0 if args.smoke else CLUMP_SECONDS
    sequence = simulated(not args.no_cache, chicks=CLUMP_CHICKS, duration_s=duration, seed=args.seeds[0],
                         release_radius_m=CLUMP_RADIUS_M, preset=args.preset)
    start = sequence.truth[0].positions
    spread = np.linalg.norm(start - start.mean(axis=0), axis=1).max()
    print(f"clump: {CLUMP_CHICKS} chicks asked within {CLUMP_RADIUS_M * 100:.0f} cm of one point; at frame 0 they "
          f"are within {spread * 100:.1f} cm of their centre (the simulator keeps them a body apart)"
          + ("" if ours_config(1)[1] else "; TrackerConfig has no `animals` yet: ours runs without N"))
    # The standalone mixture takes over a CPU second a frame with 25 chicks: left out of the sketch.
    results, _ = run_table([sequence], CHICK_SETTINGS, with_sklearn and not args.smoke, CLUMP_CHICKS,
                           per_chick_rate=False, animals=CLUMP_CHICKS)
    ours = results[OURS][0]
    verdict = "met" if ours.idf1 >= 0.9 else "NOT met"
    if args.smoke:
        verdict = f"not judged: a {duration:.0f} s sketch, not the first {CLUMP_SECONDS:.0f} s"
    return f"(b) clump of {CLUMP_CHICKS}: IDF1 {ours.idf1:.3f} >= 0.9 over {duration:.0f} s from frame 0: {verdict}"


def main() -> None:
    from threadpoolctl import threadpool_limits

    from poulbot.evaluation.accuracy import CHICK_SETTINGS, OURS, switches_per_chick_per_10_min

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true", help="a short sketch (CI): 5 chicks for 8 s, the clump 3 s")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds per scenario")
    parser.add_argument("--chicks", type=int, nargs="*", default=[1, 5, 10, 20],
                        help="group sizes of (a); none (a bare --chicks) runs the clump (b) only")
    # Seeds 1-20 were used to develop the tracker; the default runs are other ones.
    parser.add_argument("--seeds", type=int, nargs="+", default=[21, 22, 23, 24, 25],
                        help="simulator seeds: one run each, scored together (the runs differ a lot)")
    parser.add_argument("--no-sklearn", action="store_true", help="leave out the (slow) scikit-learn peer")
    parser.add_argument("--no-clump", action="store_true", help="leave out the 25-chick clump")
    parser.add_argument("--no-cache", action="store_true", help="render again rather than use cached sequences")
    parser.add_argument("--preset", choices=["easy", "lab", "hard"], default=None,
                        help="simulator preset (poulbot.sim.presets); default: the scenario's")
    args = parser.parse_args()
    duration, counts = (8.0, [5]) if args.smoke else (args.duration, args.chicks)
    with_sklearn = not args.no_sklearn
    if args.smoke:
        print("SMOKE RUN: a sketch (5 chicks for 8 s, the clump for 3 s); its figures are NOT the result")
    goals = []
    with threadpool_limits(1):
        for chicks in counts:
            seeds = args.seeds[:1] if args.smoke else args.seeds
            results, sequence = run_table([simulated(not args.no_cache, chicks=chicks, duration_s=duration, seed=seed,
                                                     preset=args.preset)
                                           for seed in seeds], CHICK_SETTINGS, with_sklearn, chicks)
            if chicks == 10:
                ours = results[OURS][0]
                rate = switches_per_chick_per_10_min(ours, chicks, sequence.duration_s)
                scores_met = ours.mota >= 0.97 and ours.idf1 >= 0.95
                verdict = "met" if scores_met and rate <= 1.0 else "NOT met"
                minutes = sequence.duration_s / 60.0
                # Switches are rare: a short run's rate is mostly chance. (Pooled runs span their frames less one
                # frame's interval: 40 one-minute runs are 40 minutes.)
                if round(minutes) < RATE_MINUTES:
                    verdict = (f"{'not judged' if scores_met else 'NOT met'}: {minutes:.0f} min is too short to "
                               f"judge the switch rate (run >= {RATE_MINUTES} min, e.g. --chicks 10 --seeds "
                               "$(seq 81 120))")
                goals.append(f"(a) 10 chicks: MOTA {ours.mota:.3f} >= 0.97, IDF1 {ours.idf1:.3f} >= 0.95, "
                             f"{rate:.2f} switches per chick per 10 min <= 1: {verdict}")
        if not args.no_clump:
            goals.append(clump_goal(args, with_sklearn))
    for line in goals:
        print("goal " + line)


if __name__ == "__main__":
    main()
