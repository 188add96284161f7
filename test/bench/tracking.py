"""Tracking cost per frame (particle filters + VB-GMM + track management) for 1, 5, 10, 20 and 50 chicks, on
foreground from simulated frames through the real detector (prepared beforehand, not timed), one thread; the
tracker knows where the camera is, as the node does from its calibration.
Side by side, scikit-learn's BayesianGaussianMixture fitted to the same frame's points (replicated by their
integer weights: it takes no sample weights) with the same priors and as many components as our seeds.
Goals: at most 5 ms per frame for 10 chicks, at least 20x faster than scikit-learn, about linear growth.

    python test/bench/tracking.py [--smoke] [--frames N] [--chicks N ...]
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[2]


def foreground_frames(chicks: int, count: int):
    import numpy as np

    from poulbot.sim.mujoco_arena import MujocoArena
    from poulbot.sim.scenario import load_scenario
    from poulbot.evaluation.sequences import observation
    from poulbot.vision.foreground import ForegroundDetector
    from poulbot.vision.robot_markers import STATUS_OK, RobotMarkerDetector, RobotModel

    scenario = load_scenario(ROOT / "poulbot_sim" / "config" / "scenarios" / "group_test.yaml")
    scenario = dataclasses.replace(scenario, chick_count=chicks, chick_classes=None, release_m=(1.3, 1.3),
                                   release_radius_m=0.2 + 0.05 * np.sqrt(chicks))
    arena = MujocoArena(scenario)
    geometry = scenario.camera.geometry()
    robots = RobotMarkerDetector(geometry, [RobotModel(r.robot_id, np.array(r.marker_colours)) for r in scenario.robots])
    foreground = ForegroundDetector(geometry)
    frames = []
    for _ in range(count):
        arena.set_command("poulbot1", 0.08, 0.2)
        arena.step_frame()
        image = arena.render()
        poses = np.array([r.pose for r in robots.detect(image) if r.status == STATUS_OK]).reshape(-1, 3)
        frames.append(observation(arena.time_s, foreground.detect(image, poses), poses[:, :2]))
    arena.close()
    return frames, tuple(float(v) for v in geometry.centre_m)


def main() -> None:
    import numpy as np
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import BayesianGaussianMixture
    from threadpoolctl import threadpool_limits

    from poulbot.tracking.tracker import ChickTracker, TrackerConfig

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true", help="a short run (CI)")
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--chicks", type=int, nargs="+", default=[1, 5, 10, 20, 50],
                        help="group sizes (the smoke run: 10)")
    args = parser.parse_args()
    count = 12 if args.smoke else args.frames
    print(f"tracking per frame, one thread, median over the last {count - 5} of {count} frames")
    with threadpool_limits(1):
        for chicks in ((10,) if args.smoke else args.chicks):
            frames, camera_position = foreground_frames(chicks, count)
            # As the node runs with its calibration: the robot's shadow and mask are taken into account.
            tracker = ChickTracker(TrackerConfig(camera_position_m=camera_position))
            ours, theirs = [], []
            for index, frame in enumerate(frames):
                time_s, points, weights, blobs, robots = (frame.time_s, frame.points, frame.weights, frame.blobs,
                                                          frame.robots)
                started = time.perf_counter()
                tracker.update(time_s, points, weights, blobs, robots)
                elapsed = time.perf_counter() - started
                if index < 5:
                    continue  # births and confirmations first
                ours.append(elapsed * 1e3)
                mixture = tracker.mixture
                replicated = np.repeat(points, np.maximum(np.round(weights).astype(int), 1), axis=0)
                peer = BayesianGaussianMixture(
                    n_components=max(len(tracker.filters.ids), 1), covariance_type="full",
                    weight_concentration_prior_type="dirichlet_distribution",
                    weight_concentration_prior=mixture.alpha0, mean_precision_prior=mixture.beta0,
                    degrees_of_freedom_prior=mixture.nu0, covariance_prior=mixture.covariance_prior,
                    max_iter=200, random_state=0)
                started = time.perf_counter()
                with warnings.catch_warnings():  # it stops at max_iter on the big frames; the time is what counts
                    warnings.simplefilter("ignore", ConvergenceWarning)
                    peer.fit(replicated)
                theirs.append((time.perf_counter() - started) * 1e3)
            mine, peer_ms = statistics.median(ours), statistics.median(theirs)
            goal = f"   goals <= 5 ms and >= 20x: {'met' if mine <= 5 and peer_ms / mine >= 20 else 'NOT met'}" \
                if chicks == 10 else ""
            print(f"  {chicks:2d} chicks: ours {mine:7.2f} ms   scikit-learn {peer_ms:8.2f} ms   "
                  f"ratio {peer_ms / mine:6.1f}x{goal}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
