"""`poulbot calibrate --image FILE --targets targets.yaml`: the calibration from one photo (or a short video) of
printed ArUco markers at surveyed points and ChArUco boards on the floor (`poulbot.vision.marker_targets`).

    poulbot calibrate --image arena.png --targets targets.yaml -o calibration.yaml
    poulbot calibrate --image arena.mp4 --targets targets.yaml --images boards/ --board 9x6 --square-mm 30
    poulbot calibrate --simulate SCENARIO --markers --sim-distortion -0.25,0,0,0,0 --save-data photo/

Besides the calibration YAML it writes CALIBRATION_check.png (the photo undistorted, the arena grid every
25 cm drawn over it, each target's error in mm beside it: red held out, blue fit) and
CALIBRATION_residuals.csv (per target: surveyed position, pixel, held_out, error_mm, reprojection residual).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    photo = parser.add_argument_group("from a photo of printed markers")
    photo.add_argument("--image", default=None, metavar="FILE",
                       help="a still or a short video of the arena with the printed targets in view")
    photo.add_argument("--targets", default=None, metavar="YAML",
                       help="the targets file: ArUco dictionary, markers (id, x_m, y_m, z_m) and ChArUco boards")
    photo.add_argument("--markers", action="store_true",
                       help="with --simulate: render printed markers (one photo) instead of discs and board views")
    photo.add_argument("--check-image", default=None, metavar="PNG",
                       help="undistorted photo with the arena grid (default: next to -o, NAME_check.png)")
    photo.add_argument("--residuals", default=None, metavar="CSV",
                       help="per-target errors in mm (default: next to -o, NAME_residuals.csv)")
    photo.add_argument("--arena-size", type=float, default=3.0, metavar="M", help="the arena's side for the grid")


def wanted(args: argparse.Namespace) -> bool:
    return args.image is not None or args.targets is not None or bool(args.markers)


def _inputs(args: argparse.Namespace):
    """(frames, TargetsFile, truth geometry or None) from a photo and targets file, or from a simulation."""
    from poulbot.vision.calibration import CalibrationError
    from poulbot.vision.marker_targets import TargetsFile, read_frames

    if args.markers:
        if args.simulate is None:
            raise CalibrationError("--markers renders a simulated photo: give --simulate SCENARIO too")
        from poulbot.sim.calibration_targets import load_simulation, render_marker_photo

        distortion = _distortion(args.sim_distortion)
        scenario, config = load_simulation(args.simulate, seed=args.seed, distortion=distortion)
        image, targets = render_marker_photo(scenario, config)
        if args.save_data:
            import cv2

            folder = Path(args.save_data)
            folder.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(folder / "photo.png"), image)
            targets.write(folder / "targets.yaml")
            print(f"wrote the photo and its targets to {folder / 'photo.png'}, {folder / 'targets.yaml'}")
        return [image], targets, scenario.camera.geometry()
    if args.image is None or args.targets is None:
        raise CalibrationError("a calibration from a photo needs both --image FILE and --targets YAML")
    return read_frames(args.image), TargetsFile.load(args.targets), None


def _distortion(text: str | None) -> list[float] | None:
    from poulbot.vision.calibration import CalibrationError

    if text is None:
        return None
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise CalibrationError(f"--sim-distortion {text!r}: expected five numbers K1,K2,P1,P2,K3") from None


def run(args: argparse.Namespace) -> int:
    from poulbot.sim.scenario import ScenarioError
    from poulbot.vision.calibration import BoardSpec, CalibrationError, detect_boards, list_images
    from poulbot.vision.camera_info_yaml import write_calibration
    from poulbot.vision.marker_targets import calibrate_photo, check_image

    try:
        frames, targets, truth = _inputs(args)
        boards = None
        if args.images:
            board = BoardSpec.parse(args.board or "9x6", args.square_mm if args.square_mm is not None else 30.0)
            boards = detect_boards(list_images(args.images), board)
        calibration = calibrate_photo(frames, targets, args.holdout, args.seed or 0, args.method,
                                      args.distortion_model, boards)
    except (CalibrationError, ScenarioError, OSError) as error:
        print(f"poulbot calibrate: {error}", file=sys.stderr)
        return 2
    result = calibration.result
    print(f"photo: {calibration.detections.frames} frame(s), {len(calibration.points)} targets found"
          + (f", not found: {', '.join(calibration.missed)}" if calibration.missed else ""))
    print(result.summary())
    if truth is not None:
        off_mm = 1000 * float(np.linalg.norm(result.geometry.centre_m - truth.centre_m))
        print(f"simulated truth: camera at {truth.centre_m.round(4)} m, distortion {truth.distortion.round(5)}; "
              f"calibrated camera centre {off_mm:.1f} mm off")
    output = Path(args.output)
    path = write_calibration(output, result.geometry, args.camera_name, error_mm=result.error_mm())
    check = Path(args.check_image or output.with_name(output.stem + "_check.png"))
    residuals = Path(args.residuals or output.with_name(output.stem + "_residuals.csv"))
    import cv2

    cv2.imwrite(str(check), check_image(frames[0], calibration, args.arena_size))
    calibration.write_residuals(residuals)
    held = result.held_out
    print(f"held-out error: mean {held.mean_mm:.3f} mm, max {held.max_mm:.3f} mm over {held.count} points")
    print(f"wrote {path}, {check}, {residuals}")
    return held_out_verdict(held.mean_mm, args.max_error_mm)


def held_out_verdict(mean_mm: float, max_error_mm: float | None) -> int:
    """Exit status of a calibration: 1 (and why on stderr) when the held-out mean error is above --max-error-mm."""
    if max_error_mm is not None and mean_mm > max_error_mm:
        print(f"poulbot calibrate: held-out mean error {mean_mm:.3f} mm is above --max-error-mm {max_error_mm:g}",
              file=sys.stderr)
        return 1
    return 0
