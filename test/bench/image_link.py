"""What a camera's image topic costs on a link between computers: bytes per frame raw (sensor_msgs/Image bgr8)
and compressed as the image_compressor node sends it (JPEG at quality 75 and 90, lossless PNG at level 1), the
bandwidth at 10 and 30 Hz as a share of a 1 Gbit/s Ethernet link, and the encoding time per frame on one core.
Frames: the MuJoCo arena's camera (1032x778, 10 chicks) on the `easy` and `hard` presets (hard adds noise,
uneven light and JPEG blocks: harder to compress) and the 14-zebrafish clip of ../shared/data (real footage).
The peer beside the codecs is the raw frame itself: the ratio says how many times smaller each codec is.

    python test/bench/image_link.py [--smoke] [--frames N]
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[2]
ZEBRAFISH = ROOT.parent / "shared" / "data" / "fasttrack-14-zebrafish" / "frames"
GIGABIT_BYTES_PER_S = 1e9 / 8


def simulated_frames(preset: str, count: int) -> list:
    from poulbot.behavior.random_walk import RandomWalk
    from poulbot.sim.mujoco_arena import MujocoArena
    from poulbot.sim.scenario import load_scenario

    scenario = load_scenario(ROOT / "poulbot_sim" / "config" / "scenarios" / "group_test.yaml", preset)
    scenario = dataclasses.replace(scenario, chick_count=10, chick_classes=None)
    arena = MujocoArena(scenario)
    walk = RandomWalk(seed=1)
    images = []
    try:
        for _ in range(count):
            arena.set_command("poulbot1", *walk.update(arena.robot_poses()[0], 0.1))
            arena.step_frame()
            images.append(arena.render())
    finally:
        arena.close()
    return images


def footage_frames(count: int) -> list:
    import cv2

    files = sorted(ZEBRAFISH.glob("*.pgm"))[:count]
    return [cv2.cvtColor(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE), cv2.COLOR_GRAY2BGR) for f in files]


def measure(images: list, codec) -> tuple[float, float]:
    """Median bytes per frame and median encoding ms per frame."""
    codec.encode(images[0])  # warm-up
    sizes, times = [], []
    for image in images:
        started = time.perf_counter()
        sizes.append(len(codec.encode(image)))
        times.append((time.perf_counter() - started) * 1e3)
    return statistics.median(sizes), statistics.median(times)


def main() -> None:
    import cv2

    from poulbot.vision.image_compression import ImageCompression

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true", help="3 frames a source (CI); the figures are a sketch")
    parser.add_argument("--frames", type=int, default=30, help="frames per source")
    args = parser.parse_args()
    count = 3 if args.smoke else args.frames
    cv2.setNumThreads(1)
    sources = {"simulator easy, 10 chicks": simulated_frames("easy", count),
               "simulator hard, 10 chicks": simulated_frames("hard", count)}
    if ZEBRAFISH.is_dir():
        sources["zebrafish footage"] = footage_frames(count)
    codecs = {"JPEG q75": ImageCompression("jpeg", 75), "JPEG q90": ImageCompression("jpeg", 90),
              "PNG level 1": ImageCompression("png", png_level=1)}
    print(f"image_link: {count} frames a source{' (smoke: a sketch, not the figure)' if args.smoke else ''}; "
          f"share of a 1 Gbit/s link at 10 / 30 Hz; encoding on one core")
    print(f"{'source':28} {'size':>10} {'codec':12} {'KiB/frame':>10} {'x smaller':>9} {'10 Hz':>7} "
          f"{'30 Hz':>7} {'encode ms':>9}")
    for name, images in sources.items():
        height, width = images[0].shape[:2]
        raw = images[0].nbytes
        rows = [("raw bgr8", raw, 0.0)] + [(label, *measure(images, codec)) for label, codec in codecs.items()]
        for label, size, encode_ms in rows:
            print(f"{name:28} {f'{width}x{height}':>10} {label:12} {size / 1024:10.1f} {raw / size:9.1f} "
                  f"{10 * size / GIGABIT_BYTES_PER_S:7.1%} {30 * size / GIGABIT_BYTES_PER_S:7.1%} "
                  f"{encode_ms:9.2f}")


if __name__ == "__main__":
    main()
