"""Real-time factor of chick-call detection + localisation (poulbot.audio.pipeline: band-limited detection on
every block, SRP-PHAT on the floor for every call) for 8 channels at 48 kHz on one core, on a simulated arena
recording (one isolated chick giving distress calls, three together giving pleasure calls). Side by side,
pyroomacoustics' SRP-PHAT (doa.srp.SRP with near-field steering on a floor grid) localising the same calls.
Goal: at least 10x real time.

    python test/bench/audio.py [--smoke] [--seconds S]
"""
from __future__ import annotations

import argparse
import time


def main() -> None:
    import numpy as np
    from threadpoolctl import threadpool_limits

    from poulbot.audio.localisation import SrpPhatLocaliser, pyroomacoustics_srp_phat
    from poulbot.audio.pipeline import CallPipeline
    from poulbot.audio.calls import microphone_ring
    from poulbot.audio.simulation import CallPolicy, simulate_recording

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true", help="a short run (CI)")
    parser.add_argument("--seconds", type=float, default=60.0, help="length of the simulated recording")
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


if __name__ == "__main__":
    main()
