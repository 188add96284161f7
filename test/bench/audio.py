"""Real-time factor of chick-call detection + localisation (poulbot.audio.pipeline: band-limited detection on
every block, SRP-PHAT on the floor for every call) for 8 channels at 48 kHz on one core, on a simulated arena
recording (one isolated chick giving distress calls, three together giving pleasure calls). Side by side,
pyroomacoustics' SRP-PHAT (doa.srp.SRP with near-field steering on a floor grid) localising the same calls.
Goal: at least 10x real time.

Then the accuracy per preset (poulbot.sim.presets' `acoustics`: easy = free field and white noise; lab = the
arena's reverberation by pyroomacoustics' image sources, the room's background, the robot's motor noise, callers'
head heights, the microphones' survey error, a warm arena's speed of sound): a kinematic arena of the preset's
chicks (some together, giving pleasure calls, some isolated, giving distress calls) with the robot driving
round, heard by the true microphones, detected and localised by the pipeline with the surveyed ones, each
localised call given to a chick by poulbot.audio.fusion with the chicks' true positions as ideal tracks. Per call
type: precision, recall, the localisation error (median, 90th percentile) and the share given to the right
chick. Goals on lab: precision and recall >= 0.9 per type, median error <= 10 cm, right caller >= 85 %.

    python test/bench/audio.py [--smoke] [--seconds S] [--presets easy lab] [--accuracy-seconds S]
"""
from __future__ import annotations

import argparse
import time


FS = 48000


def arena_scene(preset: str, seed: int, duration_s: float, step_s: float = 0.1, chicks: int = 8):
    """Chick and robot positions and sleep, every `step_s`, from a kinematic arena of `preset`'s chicks (half
    imprinted, the rest non-imprinted, released in two places so that some are isolated) with the robot driving
    a slow circle; returns the scene callable for simulate_recording and the chick positions (steps, N, 2)."""
    import numpy as np

    from poulbot.sim.kinematic_arena import KinematicArena
    from poulbot.sim.presets import preset_population

    arena = KinematicArena(chick_count=chicks, seed=seed, release_point_m=(0.9, 0.9),
                           population=preset_population(preset, imprinted_fraction=0.5, avoiding_fraction=0.0))
    arena.positions_m[: chicks // 4] = [[2.4, 0.6], [0.6, 2.4], [2.4, 2.4], [1.5, 2.5]][: chicks // 4]
    arena.robot.pose = np.array([1.5, 1.0, 0.0])
    steps = int(np.ceil(duration_s / step_s)) + 1
    chick_xy, robot_xy, asleep = np.empty((steps, chicks, 2)), np.empty((steps, 1, 2)), np.empty((steps, chicks), bool)
    for k in range(steps):
        chick_xy[k], robot_xy[k, 0], asleep[k] = arena.positions_m, arena.robot.pose[:2], arena.sleeping
        arena.robot.command(0.08, 0.12)
        arena.step(step_s)

    def scene(time_s: float):
        k = min(int(round(time_s / step_s)), steps - 1)
        return chick_xy[k], robot_xy[k], asleep[k]

    return scene, chick_xy


def accuracy_rows(preset: str, seconds: float, seed: int = 3) -> list[str]:
    """One line per call type: precision, recall, localisation error and right caller on `preset`."""
    import numpy as np

    from poulbot.audio.calls import CALL_TYPE_NAMES, DISTRESS, PLEASURE, microphone_ring
    from poulbot.audio.evaluation import matched_calls, score_detections
    from poulbot.audio.fusion import CallFusion, TrackEstimate
    from poulbot.audio.pipeline import CallPipeline
    from poulbot.audio.simulation import CallPolicy, simulate_recording
    from poulbot.sim.presets import preset_acoustics

    mics = microphone_ring(8)
    scene, chick_xy = arena_scene(preset, seed, seconds)
    samples, truth = simulate_recording(scene, seconds, mics, CallPolicy(seed=seed), FS, seed=seed,
                                        acoustics=preset_acoustics(preset))
    pipeline = CallPipeline(mics, FS)
    found = []
    for first in range(0, len(samples), 2400):
        found += pipeline.push(first, samples[first:first + 2400], first * 1000)
    found += pipeline.flush()
    detections = [c.event for c in found]
    matches = matched_calls(detections, truth, FS)
    fusion, rows = CallFusion(), []
    for call_type in (DISTRESS, PLEASURE):
        of_type = [c for c in truth if c.call_type == call_type]
        recall = score_detections(detections, of_type, FS).recall if of_type else float("nan")
        labelled = [d for d in detections if d.call_type == call_type]
        precision = score_detections(labelled, truth, FS).precision if labelled else float("nan")
        errors, right = [], []
        for call, match in zip(found, matches):
            if match is None or match.call_type != call_type or not call.localisation.localised:
                continue
            errors.append(np.linalg.norm(call.localisation.position_m[:2] - match.position_m[:2]))
            k = min(int(round(match.start_s / 0.1)), len(chick_xy) - 1)
            tracks = [TrackEstimate(i, chick_xy[k, i], np.eye(2) * 0.01 ** 2) for i in range(chick_xy.shape[1])]
            attribution = fusion.attribute(call.localisation.position_m, call.localisation.covariance_m2, tracks)
            right.append(attribution.likely_track_id == match.chick_index)
        err = np.array(errors) * 100
        rows.append(f"{preset:5s} {CALL_TYPE_NAMES[call_type]:9s} {len(of_type):5d} {len(labelled):5d} "
                    f"{precision:9.2f} {recall:6.2f} "
                    + (f"{np.median(err):8.1f} {np.percentile(err, 90):8.1f} {np.mean(right):8.0%}" if len(err)
                       else f"{'-':>8s} {'-':>8s} {'-':>8s}"))
    return rows


def main() -> None:
    import numpy as np
    from threadpoolctl import threadpool_limits

    from poulbot.audio.calls import microphone_ring
    from poulbot.audio.localisation import SrpPhatLocaliser, pyroomacoustics_srp_phat
    from poulbot.audio.pipeline import CallPipeline
    from poulbot.audio.simulation import CallPolicy, simulate_recording

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true", help="a short run (CI)")
    parser.add_argument("--seconds", type=float, default=60.0, help="length of the simulated recording")
    parser.add_argument("--presets", nargs="*", default=["easy", "lab"], help="accuracy per preset (none: skip)")
    parser.add_argument("--accuracy-seconds", type=float, default=120.0, metavar="S",
                        help="length of each preset's recording for the accuracy")
    args = parser.parse_args()
    seconds = 5.0 if args.smoke else args.seconds
    fs, block = 48000, 2400
    mics = microphone_ring(8)
    chicks = np.array([[2.413, 2.287], [0.611, 0.596], [0.757, 0.624], [0.618, 0.809]])   # off the 5 cm grid
    samples, truth = simulate_recording(lambda _t: (chicks, np.array([[0.85, 0.85]]), None), seconds, mics,
                                        CallPolicy(seed=1), fs, seed=2)
    with threadpool_limits(1):
        pipeline = CallPipeline(mics, fs)
        pipeline.localiser.locate(samples[:4096])    # the lag table is built once per array: not timed
        start = time.perf_counter()
        calls = []
        for first in range(0, len(samples), block):
            calls += pipeline.push(first, samples[first:first + block], first * 1000)
        calls += pipeline.flush()
        elapsed = time.perf_counter() - start

        localiser = pipeline.localiser
        segments = [samples[max(0, c.event.start_index - 360):c.event.end_index + 720] for c in calls]
        ours_s, peer_s, ours_err, peer_err = [], [], [], []
        grid = SrpPhatLocaliser(mics, fs, grid_step_m=0.05).grid       # pyroomacoustics loops over points
        positions = np.array([c.position_m[:2] for c in truth])
        starts = np.array([c.start_s for c in truth])
        for call, segment in list(zip(calls, segments))[:2 if args.smoke else 10]:
            t0 = time.perf_counter()
            ours = localiser.locate(segment).position_m[:2]
            t1 = time.perf_counter()
            peer = pyroomacoustics_srp_phat(segment, mics, fs, grid)
            t2 = time.perf_counter()
            # overlapping calls are heard as one: the error is to the nearest of the calls sounding then
            sounding = positions[(starts > call.event.start_index / fs - 0.3) & (starts < call.event.end_index / fs)]
            ours_s.append(t1 - t0)
            peer_s.append(t2 - t1)
            ours_err.append(np.linalg.norm(sounding - ours, axis=1).min())
            peer_err.append(np.linalg.norm(sounding - peer, axis=1).min())
    detect_only = elapsed - sum(ours_s) / len(ours_s) * len(calls)
    factor = seconds / elapsed
    peer_factor = seconds / (max(detect_only, 1e-9) + np.mean(peer_s) * len(calls))
    print(f"{seconds:.0f} s of 8-channel 48 kHz audio, {len(calls)} calls: detection + localisation "
          f"{elapsed:.2f} s on one core = {factor:.1f}x real time (goal >= 10x)")
    print(f"per call: ours {np.median(ours_s) * 1e3:.1f} ms on a 2 cm + 2.5 mm grid (median error "
          f"{np.median(ours_err) * 100:.2f} cm); pyroomacoustics SRP-PHAT {np.median(peer_s) * 1e3:.0f} ms on a "
          f"5 cm grid (median error {np.median(peer_err) * 100:.2f} cm): {np.median(peer_s) / np.median(ours_s):.0f}x "
          f"slower")
    print(f"with pyroomacoustics as the localiser the same stream would run at {peer_factor:.1f}x real time; "
          f"ours / peer = {factor / peer_factor:.1f}")
    if args.presets:
        seconds = 10.0 if args.smoke else args.accuracy_seconds
        print(f"accuracy per preset ({seconds:.0f} s each; goals on lab: precision, recall >= 0.90 per type, "
              f"median error <= 10 cm, right caller >= 85 %):")
        print(f"{'preset':5s} {'type':9s} {'calls':>5s} {'found':>5s} {'precision':>9s} {'recall':>6s} "
              f"{'err50 cm':>8s} {'err90 cm':>8s} {'caller':>8s}")
        with threadpool_limits(1):
            for preset in args.presets:
                print("\n".join(accuracy_rows(preset, seconds)))


if __name__ == "__main__":
    main()
