"""The simulator's presets side by side: one frame of a scenario per preset (easy, lab, hard) in a contact sheet
PNG, and what each does to the image, measured on it: the floor's grey level at the centre and in a corner,
its noise (standard deviation on a flat patch of floor, between two consecutive frames), the frame-to-frame
flicker of the mean floor level, and the chicks' blob areas (spread) from the label render.

    python test/bench/sim_presets.py [--scenario poulbot_sim/config/scenarios/group_test.yaml] [--frames 30]
                                     [--time 20] [-o /tmp/presets.png]
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[2]


def preset_frames(scenario_path: Path, preset: str, frames: int, time_s: float):
    """The frames of `preset` over `frames` camera periods after `time_s` of the robot turning on the spot,
    and the chick label render of the last one."""
    import numpy as np

    from poulbot.sim.mujoco_arena import MujocoArena
    from poulbot.sim.scenario import load_scenario

    scenario = load_scenario(scenario_path, preset=preset)
    arena = MujocoArena(scenario)
    images = []
    try:
        for index in range(int(round(time_s * scenario.camera.rate_hz)) + frames):
            for robot_id in arena.robots:
                arena.set_command(robot_id, 0.08, 0.4)
            arena.step_frame()
            if index >= int(round(time_s * scenario.camera.rate_hz)):
                images.append(arena.render())
        labels = arena.render_labels()
    finally:
        arena.close()
    return scenario, np.array(images), labels


def floor_statistics(scenario, images, labels) -> dict:
    """Grey levels of the bare floor: centre and corner means, noise sigma, frame-to-frame flicker."""
    import numpy as np

    grey = images.astype(np.float32).mean(axis=3)
    camera = scenario.camera
    floor = labels < 0

    def patch(x_m: float, y_m: float, half_px: int = 12):
        u, v = camera.project(np.array([[x_m, y_m, 0.0]]))[0].round().astype(int)
        window = (slice(v - half_px, v + half_px), slice(u - half_px, u + half_px))
        return grey[(slice(None), *window)], floor[window]

    centre, centre_floor = patch(1.5, 1.5)
    corner, corner_floor = patch(0.12, 2.88)
    centre_means = np.array([f[centre_floor].mean() for f in centre])
    noise = np.std(np.diff(centre[:, centre_floor], axis=0)) / np.sqrt(2)
    chick = (labels >= 0) & (labels < 1000)
    areas = np.bincount(labels[chick].ravel(), minlength=scenario.chick_count)
    return {"centre": centre_means.mean(), "corner": np.mean([f[corner_floor].mean() for f in corner]),
            "noise": noise, "flicker": centre_means.std(), "areas": areas[areas > 0]}


def main() -> None:
    import cv2
    import numpy as np

    from poulbot.sim.presets import PRESETS

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", type=Path,
                        default=ROOT / "poulbot_sim" / "config" / "scenarios" / "group_test.yaml")
    parser.add_argument("--frames", type=int, default=30, help="frames measured per preset")
    parser.add_argument("--time", type=float, default=20.0, metavar="S", help="sim time before the first")
    parser.add_argument("-o", "--output", default="/tmp/presets.png", help="contact sheet PNG")
    parser.add_argument("--smoke", action="store_true", help="a short sketch (CI): 3 frames after 1 s")
    args = parser.parse_args()
    if args.smoke:
        args.frames, args.time = 3, 1.0
        print("smoke sketch (3 frames a preset): its figures are NOT the result")
    tiles = []
    print(f"{args.scenario.name}, {args.frames} frames after {args.time:g} s; grey levels 0..255 of the bare floor")
    print(f"{'preset':8s} {'centre':>7s} {'corner':>7s} {'noise sd':>9s} {'flicker sd':>11s} "
          f"{'chick area px (min..max, cv)':>30s}")
    for preset in PRESETS:
        scenario, images, labels = preset_frames(args.scenario, preset, args.frames, args.time)
        s = floor_statistics(scenario, images, labels)
        areas = s["areas"]
        print(f"{preset:8s} {s['centre']:7.2f} {s['corner']:7.2f} {s['noise']:9.2f} {s['flicker']:11.3f} "
              f"{areas.min():>12d}..{areas.max():<5d} cv {areas.std() / areas.mean():.3f}")
        tile = images[-1].copy()
        cv2.putText(tile, preset, (20, 50), cv2.FONT_HERSHEY_SIMPLEX, 1.5, (255, 255, 255), 3)
        tiles.append(tile)
    sheet = np.concatenate(tiles, axis=1)
    cv2.imwrite(args.output, sheet)
    print(f"wrote {args.output} ({sheet.shape[1]}x{sheet.shape[0]})")


if __name__ == "__main__":
    main()
