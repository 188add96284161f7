"""Tracking accuracy, ours and three peers side by side on the same detector output (MOTA, IDF1, identity
switches, with motmetrics):
(a) simulated group tests with 1, 5, 10 and 20 chicks: the robot shuttles along a wall and turns back through
    the group that follows it (clumps, chicks beside and behind its body); truth from the simulator, gate 5 cm;
(b) the real frames of FastTrack's 14 zebrafish against FastTrack's reference tracking (gate 15 px; touching
    fish, which the reference leaves out, are ignore regions).
Peers: blob centroids + nearest-neighbour linking (the approach the paper rejected), scikit-learn's
BayesianGaussianMixture seeded like ours inside the same tracker, and trackpy's linker on the blob centroids.
Goals: (a) with 10 chicks MOTA >= 0.97, IDF1 >= 0.95, at most 1 switch per chick per 10 minutes; (b) IDF1 >=
0.85 and fewer switches than every peer.

(a) runs once per simulator seed (--seeds) and scores the runs together, as one long run: one seed's minute
differs a lot from another's (10 chicks, one minute each: MOTA 0.95-0.997, 0-9 switches). The switch goal is a
rate of rare events (about 1 per 100 chick-minutes), so the default 5 minutes only sketch it: measure it over 40
minutes or more, e.g. --chicks 10 --seeds $(seq 81 120) --no-sklearn --no-zebrafish (about 20 min).

    python test/bench/tracking_accuracy.py [--smoke] [--duration S] [--chicks 1 5 10 20] [--seeds 21 22 23 24 25]
                                           [--no-sklearn] [--no-zebrafish]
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


def trackers(settings: dict, with_sklearn: bool):
    from poulbot.evaluation.accuracy import settings_trackers

    chosen = settings_trackers(settings)
    if not with_sklearn:
        chosen.pop("scikit-learn BGM, seeded alike")
    return chosen


def run_table(sequences, settings: dict, with_sklearn: bool, chicks: int | None) -> tuple[dict, object]:
    """Every tracker on each of `sequences` (independent runs), scored over all of them together."""
    from poulbot.evaluation.accuracy import format_table, pooled, score, switch_contexts

    results, seconds = {}, {}
    sequences = sequences if isinstance(sequences, list) else [sequences]
    for name, run in trackers(settings, with_sklearn).items():
        started = time.process_time()
        sequence, tracks = pooled([(s, run(s)) for s in sequences])
        seconds[name] = time.process_time() - started
        results[name] = (score(sequence, tracks), score(sequence, tracks, visible=True))
        if name.startswith("ours"):
            contexts = switch_contexts(sequence, tracks)
    print(format_table(f"{sequence.name}: {len(sequence.observations)} frames, {sequence.duration_s:.0f} s", results,
                       chicks, sequence.duration_s))
    hidden = sum(int((~frame.visible).sum()) for frame in sequence.truth)
    objects = sum(len(frame.ids) for frame in sequence.truth)
    print(f"  truth: {objects} objects over the frames, {hidden} of them hidden behind the robot (a tracker that "
          f"never guesses where a hidden chick is scores MOTA <= {1 - hidden / max(objects, 1):.3f}); "
          "tracker CPU s: " + ", ".join(f"{name.split(' ')[0]} {s:.1f}" for name, s in seconds.items()))
    print("  where our identity switches happen: " + ", ".join(f"{n} {where}" for where, n in contexts.items()))
    sys.stdout.flush()
    return results, sequence


def main() -> None:
    from threadpoolctl import threadpool_limits

    from poulbot.evaluation.accuracy import CHICK_SETTINGS, FISH_SETTINGS, switches_per_chick_per_10_min
    from poulbot.evaluation.sequences import ZEBRAFISH_FOLDER, simulated_sequence, zebrafish_sequence

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true", help="a short run (CI): 5 chicks for 8 s, 40 fish frames")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds per scenario")
    parser.add_argument("--chicks", type=int, nargs="+", default=[1, 5, 10, 20])
    # Seeds 1-20 were used to develop the tracker; the default runs are other ones.
    parser.add_argument("--seeds", type=int, nargs="+", default=[21, 22, 23, 24, 25],
                        help="simulator seeds: one run each, scored together (the runs differ a lot)")
    parser.add_argument("--no-sklearn", action="store_true", help="leave out the (slow) scikit-learn peer")
    parser.add_argument("--no-zebrafish", action="store_true")
    args = parser.parse_args()
    duration, counts = (8.0, [5]) if args.smoke else (args.duration, args.chicks)
    with_sklearn = not args.no_sklearn
    goals = []
    with threadpool_limits(1):
        for chicks in counts:
            seeds = args.seeds[:1] if args.smoke else args.seeds
            results, sequence = run_table([simulated_sequence(chicks, duration, seed=seed) for seed in seeds],
                                          CHICK_SETTINGS, with_sklearn, chicks)
            if chicks == 10:
                ours = results["ours (VB-GMM + particle filters)"][0]
                rate = switches_per_chick_per_10_min(ours, chicks, sequence.duration_s)
                scores_met = ours.mota >= 0.97 and ours.idf1 >= 0.95
                verdict = "met" if scores_met and rate <= 1.0 else "NOT met"
                minutes = sequence.duration_s / 60.0
                if minutes < RATE_MINUTES:  # switches are rare: a short run's rate is mostly chance
                    verdict = (f"{'not judged' if scores_met else 'NOT met'}: {minutes:.0f} min is too short to "
                               f"judge the switch rate (run >= {RATE_MINUTES} min, e.g. --chicks 10 --seeds "
                               "$(seq 81 120))")
                goals.append(f"(a) 10 chicks: MOTA {ours.mota:.3f} >= 0.97, IDF1 {ours.idf1:.3f} >= 0.95, "
                             f"{rate:.2f} switches per chick per 10 min <= 1: {verdict}")
        if not args.no_zebrafish:
            if not (ZEBRAFISH_FOLDER / "frames").is_dir():
                print(f"zebrafish: no frames at {ZEBRAFISH_FOLDER}; skipped")
            else:
                sequence = zebrafish_sequence(frames=40 if args.smoke else None)
                results, _ = run_table(sequence, FISH_SETTINGS, with_sklearn, None)
                ours = results.pop("ours (VB-GMM + particle filters)")[0]
                fewest = min(r[0].id_switches for r in results.values())
                met = ours.idf1 >= 0.85 and ours.id_switches < fewest
                goals.append(f"(b) zebrafish: IDF1 {ours.idf1:.3f} >= 0.85, {ours.id_switches} switches < every "
                             f"peer's (fewest {fewest}): {'met' if met else 'NOT met'}")
    for line in goals:
        print("goal " + line)


if __name__ == "__main__":
    main()
