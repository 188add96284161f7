"""Tracking on real clips nobody tuned the tracker on, ours and its peers side by side on the same detections
(MOTA, IDF1, identity switches with motmetrics):
(a) FastTrack's 14 zebrafish, all 200 frames, dark contrast, N = 14, gate 15 px; scored as before (the touching
    fish the reference leaves out are ignore regions) and, beside it, plainly (every reference fish, every track);
(b) SLEAP's two flies, all 1,100 frames, bright contrast, N = 2, against the reference's centroids, gate 40 px;
(c) the scale check: each clip's frames resized by 0.5 and 1.5 (the reference and gate with them), ours only:
    the same number of tracks and IDF1 within 0.02 of the full-size run.
Each clip is given nothing but N and its contrast: the detector takes the median of the clip's frames as its
background and chooses its threshold; ours is ChickTracker(TrackerConfig(animals=N)); the peers are configured
from the clip's own blobs (one animal's weight and spread, poulbot.evaluation.peers.AnimalSize) and N: blob
centroids + Hungarian nearest neighbour, trackpy's linker, and scikit-learn's BayesianGaussianMixture on its own
(N components, warm-started frame to frame, its covariance prior the animal's spread). "ours with scikit-learn's
BGM inside" is our tracker with its mixture swapped, not a peer: it is not counted in "every peer".
Goals: (a) and (b) IDF1 >= 0.95 and fewer switches than every peer; (c) as above.
Detected sequences are cached (poulbot.evaluation.cache; $POULBOT_CACHE or ~/.cache/poulbot).

    python test/bench/tracking_real.py [--smoke] [--no-sklearn] [--no-cache] [--clips zebrafish flies scale]
"""
from __future__ import annotations

import argparse
import sys
import time

SMOKE_FRAMES = {"zebrafish": 40, "flies": 100}
CLIP_ANIMALS = {"zebrafish": 14, "flies": 2}


def build(clip: str, frames: int | None, resize: float, use_cache: bool):
    from poulbot.evaluation.cache import POULBOT_ROOT, cached
    from poulbot.evaluation.real_clips import FLIES_FOLDER, ZEBRAFISH_FOLDER, flies_sequence, zebrafish_sequence

    if clip == "zebrafish":
        builder, data = zebrafish_sequence, [*sorted((ZEBRAFISH_FOLDER / "frames").glob("*.pgm")),
                                             *sorted((ZEBRAFISH_FOLDER / "reference").rglob("*.*"))]
    else:
        builder, data = flies_sequence, [FLIES_FOLDER / "video.mp4", FLIES_FOLDER / "reference_tracks.csv"]
    # The detector is told one animal's size by the tracker's own estimate, as `poulbot track` does.
    data += [POULBOT_ROOT / "tracking" / name for name in ("footage_tracking.py", "animal_model.py", "tracker.py")]
    if not use_cache:
        return builder(frames=frames, resize=resize)
    return cached(builder, data, frames=frames, resize=resize)


def available(clip: str) -> bool:
    from poulbot.evaluation.real_clips import FLIES_FOLDER, ZEBRAFISH_FOLDER

    folder = ZEBRAFISH_FOLDER / "frames" if clip == "zebrafish" else FLIES_FOLDER / "video.mp4"
    if not folder.exists():
        print(f"{clip}: no data at {folder}; skipped")
    return folder.exists()


def track_count(tracks) -> int:
    return len({int(i) for ids, _ in tracks for i in ids})


def run_clip(clip: str, sequence, with_sklearn: bool) -> dict:
    """Every tracker on the clip: {name: (score with ignore regions, plain score, distinct tracks, CPU s)}."""
    from poulbot.evaluation.accuracy import clip_trackers, score
    from poulbot.evaluation.peers import AnimalSize

    animals = CLIP_ANIMALS[clip]
    size = AnimalSize.from_sequence(sequence, animals)
    print(f"{sequence.name}: {len(sequence.observations)} frames, N = {animals}; measured from its blobs: one "
          f"animal {size.weight_px:.0f} px, spread {size.variance_m2 ** 0.5:.1f} px, body "
          f"{size.body_length_m:.0f} px")
    results = {}
    for name, run in clip_trackers(sequence, animals, with_sklearn, size).items():
        started = time.process_time()
        tracks = run(sequence)
        seconds = time.process_time() - started
        results[name] = (score(sequence, tracks), score(sequence, tracks, ignore=False), track_count(tracks), seconds)
    print(f"  {'tracker':40s} {'MOTA':>6s} {'IDF1':>6s} {'ID sw':>6s} {'misses':>7s} {'false +':>8s} | "
          f"{'plain: MOTA':>11s} {'IDF1':>6s} {'ID sw':>6s} | {'tracks':>6s} {'CPU s':>6s}")
    for name, (scored, plain, count, seconds) in results.items():
        print(f"  {name:40s} {scored.mota:6.3f} {scored.idf1:6.3f} {scored.id_switches:6d} {scored.misses:7d} "
              f"{scored.false_positives:8d} | {plain.mota:11.3f} {plain.idf1:6.3f} {plain.id_switches:6d} | "
              f"{count:6d} {seconds:6.1f}")
    sys.stdout.flush()
    return results


def clip_goal(clip: str, results: dict) -> str:
    from poulbot.evaluation.accuracy import IN_TRACKER_BGM, OURS

    ours = results[OURS][0]
    peers = {name: r[0].id_switches for name, r in results.items() if name not in (OURS, IN_TRACKER_BGM)}
    fewest = min(peers.values()) if peers else None
    met = ours.idf1 >= 0.95 and (fewest is None or ours.id_switches < fewest)
    unbeatable = " (a peer made none: fewer is not possible)" if fewest == 0 else ""
    return (f"{clip}: IDF1 {ours.idf1:.3f} >= 0.95 (plain {results[OURS][1].idf1:.3f}), {ours.id_switches} "
            f"switches < every peer's (fewest {fewest}, of {len(peers)} peers){unbeatable}: "
            f"{'met' if met else 'NOT met'}")


def scale_check(clip: str, frames: int | None, use_cache: bool) -> str:
    """Ours on the clip at 0.5, 1 and 1.5 times its size: tracks and IDF1 (scored with ignore regions)."""
    from poulbot.evaluation.accuracy import OURS, clip_trackers, score

    rows = {}
    for factor in (0.5, 1.0, 1.5):
        sequence = build(clip, frames, factor, use_cache)
        tracks = clip_trackers(sequence, CLIP_ANIMALS[clip], with_sklearn=False)[OURS](sequence)
        rows[factor] = (track_count(tracks), score(sequence, tracks).idf1)
        print(f"  {clip} x{factor:g}: ours {rows[factor][0]} tracks, IDF1 {rows[factor][1]:.3f}")
    same = len({count for count, _ in rows.values()}) == 1
    spread = max(i for _, i in rows.values()) - min(i for _, i in rows.values())
    met = same and spread <= 0.02
    return (f"scale ({clip}): tracks {[rows[f][0] for f in rows]} the same, IDF1 spread {spread:.3f} <= 0.02: "
            f"{'met' if met else 'NOT met'}")


def main() -> None:
    from threadpoolctl import threadpool_limits

    from poulbot.evaluation.accuracy import ours_config

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true", help="a short sketch (CI): 40 fish frames, 100 fly frames")
    parser.add_argument("--no-sklearn", action="store_true", help="leave out the (slow) scikit-learn rows")
    parser.add_argument("--no-cache", action="store_true", help="detect again rather than use cached sequences")
    parser.add_argument("--clips", nargs="+", default=["zebrafish", "flies", "scale"],
                        choices=["zebrafish", "flies", "scale"])
    args = parser.parse_args()
    if args.smoke:
        print("SMOKE RUN: a sketch on the first " + " and ".join(f"{n} {c} frames" for c, n in SMOKE_FRAMES.items())
              + "; its figures are NOT the result (run without --smoke for the whole clips)")
    if not ours_config(1)[1]:
        print("note: TrackerConfig has no `animals` field yet: ours runs without N")
    goals = []
    with threadpool_limits(1):
        for clip in ("zebrafish", "flies"):
            if clip in args.clips and available(clip):
                frames = SMOKE_FRAMES[clip] if args.smoke else None
                results = run_clip(clip, build(clip, frames, 1.0, not args.no_cache), not args.no_sklearn)
                goals.append(clip_goal(clip, results))
        if "scale" in args.clips:
            for clip in ("flies",) if args.smoke else ("flies", "zebrafish"):  # the smoke run: flies only
                if available(clip):
                    goals.append(scale_check(clip, SMOKE_FRAMES[clip] if args.smoke else None, not args.no_cache))
    prefix = "goal (smoke sketch, not the result) " if args.smoke else "goal "
    for line in goals:
        print(prefix + line)


if __name__ == "__main__":
    main()
