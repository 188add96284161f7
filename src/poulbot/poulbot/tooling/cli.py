"""The `poulbot` command: the platform's stand-in for the ros2 CLI, with the same verb names.

    poulbot launch FILE [--duration S] [--output-dir DIR]   start an experiment's nodes from a YAML launch file
    poulbot run PKG EXECUTABLE [args ... --ros-args ...]     run one node, as `ros2 run` does
    poulbot sim render SCENARIO [-o frame.png] [--time S]   write a PNG of a simulated camera frame
    poulbot calibrate --images DIR_OR_GLOB --board 9x6 --square-mm 30 --floor-points points.csv -o calibration.yaml
    poulbot calibrate --simulate SCENARIO -o calibration.yaml   calibrate the camera (error in mm on held-out points)
    poulbot calibrate --image PHOTO --targets targets.yaml     calibrate from printed markers in one photo
    poulbot track VIDEO|FOLDER [--animals N] [--contrast dark|bright|auto] -o OUT/
                                                            track a video or image folder: tracks.csv, settings.yaml,
                                                            contact_sheet.png in OUT/
    poulbot track BAG [--corrections YAML] [-o tracks.csv]  re-track a recording, applying manual corrections
    poulbot topic|node|param|interface ...                  look at the running graph, as the ros2 CLI does
    poulbot service list|type|find|call ...                 list and call services (e.g. the emergency stop)
    poulbot bag record|play|info|reindex ...                record and replay bags, as `ros2 bag` does
    poulbot series run SERIES.yaml [-o DIR]                 run a test series (trials, animals' records), resumable
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import typing
from pathlib import Path


def _cmd_launch(args: argparse.Namespace) -> int:
    from poulbot.tooling.launch_file import LaunchFileError, load_launch_file
    from poulbot.tooling.packages import PackageNotFoundError
    from poulbot.tooling.supervisor import Supervisor, new_run_dir

    try:
        if args.duration is not None and not (0 <= args.duration < float("inf")):
            raise LaunchFileError(f"--duration {args.duration:g}: give a number of seconds >= 0 (0 = until Ctrl-C)")
        launch = load_launch_file(args.file)
        if args.duration is not None:
            launch.duration_s = args.duration
        run_dir = new_run_dir(launch, args.output_dir)
        duration = launch.duration_s
        launch = load_launch_file(args.file, run_dir=run_dir)  # again, now that $(run_dir) is known
        launch.duration_s = duration
        supervisor = Supervisor(launch, run_dir)
    except (LaunchFileError, PackageNotFoundError) as error:
        print(f"poulbot launch: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # e.g. an output folder that cannot be created
        print(f"poulbot launch: cannot create the run folder: {error}", file=sys.stderr)
        return 2
    return supervisor.run()


def _cmd_run(args: argparse.Namespace) -> int:
    from poulbot.tooling.packages import PackageNotFoundError, executable_path

    try:
        path = executable_path(args.package, args.executable)
    except PackageNotFoundError as error:
        print(f"poulbot run: {error}", file=sys.stderr)
        return 2
    # Python ignores SIGPIPE and SIGXFSZ, and an ignored signal stays ignored across exec: give the node the
    # defaults it would get from a shell (as subprocess's restore_signals does), e.g. to die quietly under `| head`.
    for name in ("SIGPIPE", "SIGXFSZ"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_DFL)
    os.execv(str(path), [str(path), *args.arguments])
    return 0  # not reached


def scenario_file(value: str) -> Path:
    """A scenario as the nodes' `scenario` parameter takes it: a path, or a name of poulbot_sim's
    config/scenarios/ (group_test), installed or in this source tree."""
    from poulbot.sim.scenario import ScenarioError
    from poulbot.tooling.config_files import named_config_file

    source_tree_node = Path(__file__).resolve().parents[4] / "poulbot_sim" / "poulbot_sim" / "node.py"
    path = named_config_file(value, "poulbot_sim", "scenarios", source_tree_node)
    if not path.exists() and Path(value).suffix not in (".yaml", ".yml"):
        known = sorted(p.stem for p in path.parent.glob("*.yaml"))
        raise ScenarioError(f"no scenario file or name '{value}': give a YAML file, or one of poulbot_sim's "
                            f"scenarios: {', '.join(known) or 'none installed (make build)'}")
    return path


def _cmd_sim_render(args: argparse.Namespace) -> int:
    from poulbot.sim.render_frame import render_frame
    from poulbot.sim.scenario import ScenarioError

    try:
        path = render_frame(scenario_file(args.scenario), args.output, args.time, args.linear, args.angular,
                            args.preset)
    except (ScenarioError, OSError) as error:
        print(f"poulbot sim render: {error}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from poulbot.sim.scenario import ScenarioError
    from poulbot.tooling import cli_calibrate_photo

    if cli_calibrate_photo.wanted(args):  # printed markers in one photo (poulbot.vision.marker_targets)
        return cli_calibrate_photo.run(args)
    from poulbot.vision.calibration import BoardSpec, CalibrationError, calibrate_from_files, parse_image_size
    from poulbot.vision.camera_info_yaml import write_calibration

    try:
        if args.simulate is not None:
            from poulbot.sim.calibration_targets import calibrate_simulated, compare_with_truth, load_simulation

            distortion = None
            if args.sim_distortion is not None:
                try:
                    distortion = [float(v) for v in args.sim_distortion.split(",")]
                except ValueError:
                    raise CalibrationError(f"--sim-distortion {args.sim_distortion!r}: expected five numbers "
                                           f"K1,K2,P1,P2,K3") from None
            scenario, config = load_simulation(scenario_file(args.simulate), views=args.views, holdout=args.holdout,
                                               seed=args.seed, board=args.board, square_mm=args.square_mm,
                                               distortion=distortion)
            result, data = calibrate_simulated(scenario, config, args.method, args.distortion_model, args.save_data)
            print(f"simulated: {len(data.board_images)} board views ({config.board} inner corners, "
                  f"{config.board_spec.square_m * 1000:g} mm squares), {len(data.points)} surveyed targets detected")
            if args.save_data:
                print(f"wrote the renders and points.csv to {args.save_data}")
        else:
            if args.floor_points is None:
                raise CalibrationError("give --floor-points CSV (with --images and --board), or --simulate SCENARIO")
            board = (BoardSpec.parse(args.board or "9x6", args.square_mm if args.square_mm is not None else 30.0)
                     if args.images else None)
            size = parse_image_size(args.image_size) if args.image_size else None
            result, _ = calibrate_from_files(args.images, board, args.floor_points, args.holdout,
                                             args.seed if args.seed is not None else 0, args.method,
                                             args.distortion_model, size)
    except (CalibrationError, ScenarioError, OSError) as error:
        print(f"poulbot calibrate: {error}", file=sys.stderr)
        return 2
    print(result.summary())
    if args.simulate is not None:
        print(compare_with_truth(result, data))
    path = write_calibration(args.output, result.geometry, args.camera_name, error_mm=result.error_mm())
    held = result.held_out
    print(f"held-out error: mean {held.mean_mm:.3f} mm, max {held.max_mm:.3f} mm over {held.count} points, "
          f"reprojection RMS {held.reprojection_rms_px:.3f} px")
    print(f"wrote {path}")
    from poulbot.tooling.cli_calibrate_photo import held_out_verdict

    return held_out_verdict(held.mean_mm, args.max_error_mm)


def _is_bag(path: Path) -> bool:
    """A recording (a bag folder or its .mcap/.db3 file), as opposed to footage (a video or image folder); a
    missing path is taken as a bag unless it is named as a video."""
    from poulbot.vision.camera_source import VIDEO_EXTENSIONS

    if path.suffix.lower() in (".mcap", ".db3") or (not path.exists() and path.suffix.lower() not in VIDEO_EXTENSIONS):
        return True
    return path.is_dir() and ((path / "metadata.yaml").is_file()
                              or any(p.suffix.lower() in (".mcap", ".db3") for p in path.iterdir()))


def _cmd_track(args: argparse.Namespace) -> int:
    from poulbot.tooling.cli_retrack import bag_of_run_folder

    path = bag_of_run_folder(Path(args.input))  # a run folder holding its bag (make demo's): that bag
    args.input = str(path)
    footage_only = {"--animals": args.animals, "--contrast": args.contrast, "--background": args.background,
                    "--roi": args.roi, "--calibration": args.calibration, "--fps": args.fps,
                    "--threshold": args.threshold}
    if _is_bag(path):
        given = [name for name, value in footage_only.items() if value is not None] + \
            (["--overlay-video"] if args.overlay_video else [])
        if given:
            print(f"poulbot track: {', '.join(given)} apply to a video or an image folder; {path} is a bag "
                  f"(re-tracked from its recorded foreground)", file=sys.stderr)
            return 2
        return _retrack_bag(args)
    from poulbot.tooling.cli_retrack import after_footage, check_footage_corrections

    problem = check_footage_corrections(args)
    if problem:
        print(f"poulbot track: {problem}", file=sys.stderr)
        return 2
    return after_footage(args, _track_footage(args))


def _retrack_bag(args: argparse.Namespace) -> int:
    from poulbot.tooling.cli_retrack import retrack_bag

    return retrack_bag(args)


def _footage_settings(args: argparse.Namespace, footage):
    """The settings of a footage run: the --settings file's, then the options given on the command line."""
    from poulbot.tracking.footage_tracking import FootageTrackingError, parse_roi
    from poulbot.tracking.settings_file import Settings, read_settings
    from poulbot.vision.background import CONTRASTS

    settings = read_settings(args.settings) if args.settings else Settings({}, {})
    detector = settings.detector
    if args.contrast is not None:
        if args.contrast not in CONTRASTS:
            raise FootageTrackingError(f"--contrast {args.contrast!r}: give dark (animals darker than the "
                                       f"background), bright (lighter than it), either, or auto")
        detector["contrast"] = args.contrast
    if args.background is not None:
        detector["background_source"] = "median" if args.background == "median" else "file"
        detector["background_file"] = "" if args.background == "median" else str(Path(args.background).resolve())
    if args.roi is not None:
        detector["roi_px"] = parse_roi(args.roi, footage.width_px, footage.height_px)
    if args.calibration is not None:
        detector["calibration_file"] = str(Path(args.calibration).resolve())
    if args.threshold is not None:
        if not 0 <= args.threshold <= 255:
            raise FootageTrackingError(f"--threshold {args.threshold}: give grey levels 1..255, or 0 for automatic")
        detector["threshold"] = args.threshold
    if args.animals is not None and args.animals < 1:
        raise FootageTrackingError(f"--animals {args.animals}: give the number of animals in view (at least 1)")
    return settings


SETTINGS_HEADER = """Settings of `poulbot track {input}`, every automatic value resolved.
Reproduce the run: poulbot track {input} --settings {settings} -o OUT/
Live nodes: poulbot run poulbot_vision detector --ros-args --params-file {settings}
            poulbot run poulbot_tracking tracker --ros-args --params-file {settings}"""


def _track_footage(args: argparse.Namespace) -> int:
    from poulbot.tracking.footage_tracking import FootageTracking, FootageTrackingError
    from poulbot.tracking.settings_file import SettingsFileError, write_settings
    from poulbot.vision.camera_info_yaml import CalibrationFileError
    from poulbot.vision.footage import FootageError, open_footage

    out = Path(args.output or f"{Path(args.input).stem}_tracks")
    try:
        footage = open_footage(args.input, args.fps)
        out.mkdir(parents=True, exist_ok=True)
        tracking = FootageTracking(footage, _footage_settings(args, footage), out, animals=args.animals)
        resolved = tracking.prepare()
        run = _run_with_outputs(tracking, footage, out, args.overlay_video)
    except (FootageError, FootageTrackingError, SettingsFileError, CalibrationFileError, OSError) as error:
        print(f"poulbot track: {error}", file=sys.stderr)
        return 2
    settings_path = out / "settings.yaml"
    header = SETTINGS_HEADER.format(input=args.input, settings=settings_path)
    unit = "m" if run.calibrated else "px"
    if run.learnt_weight_px is not None:
        header += (f"\nThe tracker learnt one animal: {run.learnt_weight_px:.0f} px of foreground, "
                   f"{run.learnt_length:.4g} {unit} long (animal_weight and animal_length_m at 0: learnt again "
                   f"on every run; set them to fix the size)")
    write_settings(settings_path, run.settings, header)
    tracks_path = out / "tracks.csv"
    d, animal = resolved.detector, run.animal
    print(f"{footage.kind} {footage.path}: {footage.width_px}x{footage.height_px} px at {footage.fps:g} frames/s; "
          f"{d['contrast']} animals, threshold {d['threshold']}; one animal ~{animal.weight_px:.0f} px, "
          f"at most {animal.most_animals} seen at once")
    learnt = (f"; the tracker learnt one animal as {run.learnt_weight_px:.0f} px, {run.learnt_length:.4g} {unit} long"
              if run.learnt_weight_px is not None else "")
    print(f"{run.frame_count} frames: {len(run.track_ids)} confirmed tracks "
          f"({'metres from ' + d['calibration_file'] if run.calibrated else 'pixels: no calibration'}){learnt}")
    print(f"wrote {tracks_path}, {settings_path}, {out / 'contact_sheet.png'}"
          + (f", {args.overlay_video}" if args.overlay_video else ""))
    return 0


def _run_with_outputs(tracking, footage, out: Path, overlay_video: str | None):
    """Track with tracks.csv, the progress bar, the contact sheet and the overlay video fed frame by frame."""
    from poulbot.tooling.progress import Progress
    from poulbot.tracking.footage_output import ContactSheet, OverlayVideo, TrackDrawing, TracksCsv, sheet_frame_indices

    drawing = TrackDrawing(trail_frames=max(2, int(round(footage.fps))))  # a second of trail
    sheet = ContactSheet(sheet_frame_indices(footage.frame_count))
    video = OverlayVideo(overlay_video, footage.fps, footage.width_px, footage.height_px) if overlay_video else None
    table = TracksCsv(out / "tracks.csv", tracking.calibrated)
    progress = Progress(footage.frame_count)

    def on_frame(index, image, tracked):
        table.add(tracked)
        drawn = drawing.draw(image, tracked)
        sheet.add(drawn, tracked)
        if video is not None:
            video.add(drawn)
        progress.update()

    try:
        run = tracking.run(on_frame, keep_frames=False)
    finally:
        table.close()
        progress.close()
        if video is not None:
            video.close()
    sheet.write(out / "contact_sheet.png")
    return run


TRACK_DESCRIPTION = """Track a video file or a folder of images (the animals against their background), or
re-track a recording.

A video or an image folder: `poulbot track VIDEO|FOLDER [--animals N] [--contrast dark|bright|auto]
[--background median|FILE] [--threshold GREY] [--roi x0,y0,x1,y1] [--calibration FILE] [--settings FILE]
[--fps F] [--overlay-video FILE] -o OUT/` writes into OUT/:
  tracks.csv         frame, time_s, id, x_px, y_px (x_m, y_m with --calibration), status (tentative, confirmed,
                     coasting, lost)
  settings.yaml      every detector and tracker setting used, automatic ones resolved (contrast, threshold,
                     background image, the tracker's sizes from the animal's): give it back with --settings to
                     reproduce the run, or to the live nodes (`--ros-args --params-file settings.yaml`)
  contact_sheet.png  12 frames spread over the clip with the tracks drawn (ids, one-second trails)
  background.png     the median background (unless --background FILE); pixel_camera.yaml without --calibration
Without a calibration the tracker works in pixels. Errors (exit code 2): a file that cannot be read, a video
without frames, a folder without images or with images of different sizes, --animals far above what the clip
shows, an unknown contrast, a region outside the image.

A bag:
"""


def add_value_options(group, options: dict[str, tuple[str, str]]) -> None:
    """Options that take one text value and default to None: {flag: (metavar, help)}."""
    for flag, (metavar, help_text) in options.items():
        group.add_argument(flag, default=None, metavar=metavar, help=help_text)


def _add_calibrate_arguments(parser: argparse.ArgumentParser) -> None:
    from poulbot.vision.calibration import METHODS

    source = parser.add_argument_group("a real session")
    source.add_argument("--images", action="append", default=None, metavar="DIR_OR_GLOB",
                        help="checkerboard images: a folder, a glob pattern or a file (repeatable)")
    add_value_options(source, {
        "--floor-points": ("CSV", "surveyed points: x_m,y_m,z_m,u_px,v_px[,held_out][,name] (z_m = height above the "
                                  "floor)"),
        "--image-size": ("WxH", "image size, for a floor-only calibration without --images")})
    sim = parser.add_argument_group("a simulated session")
    sim.add_argument("--views", type=int, default=None, help="board views to render (default 10)")
    add_value_options(sim, {
        "--simulate": ("SCENARIO", "render the board and targets in this scenario's arena with its camera (a file, or "
                                   "a name: group_test), then calibrate; a top-level 'calibration:' mapping in the "
                                   "file may set views, board, grid, post heights..."),
        "--sim-distortion": ("K1,K2,P1,P2,K3", "override the simulated camera's lens distortion, e.g. -0.2,0,0,0,0"),
        "--save-data": ("DIR", "also write the renders (boards/*.png, targets.png) and points.csv there")})
    parser.add_argument("--board", default=None, metavar="COLSxROWS",
                        help="checkerboard inner corners (default 9x6)")
    parser.add_argument("--square-mm", type=float, default=None,
                        help="checkerboard square side in mm (default 30; simulated: 100)")
    parser.add_argument("--holdout", type=float, default=None, metavar="FRACTION",
                        help="fraction of the surveyed points held out for the error report (default: the CSV's "
                             "held_out column, else 0.3)")
    parser.add_argument("--seed", type=int, default=None, help="seed of the held-out draw (and of the simulation)")
    parser.add_argument("--method", choices=METHODS, default="auto",
                        help="pose (and intrinsics) over the floor: pnp, joint bundle, floor-only (Tsai), or auto "
                             "(chosen by cross-validation on the fit points; default)")
    parser.add_argument("--distortion-model", default="k1k2p", choices=("none", "k1", "k1k2", "k1k2p", "full"),
                        help="distortion coefficients estimated (default k1k2p: k1 k2 p1 p2)")
    parser.add_argument("-o", "--output", default="calibration.yaml", help="calibration YAML to write")
    parser.add_argument("--camera-name", default="overhead")
    parser.add_argument("--max-error-mm", type=float, default=None,
                        help="exit with status 1 if the held-out mean error is above this")
    from poulbot.tooling import cli_calibrate_photo

    cli_calibrate_photo.add_arguments(parser)


def _add_track_arguments(track: argparse.ArgumentParser) -> None:
    footage = track.add_argument_group("a video or an image folder")
    footage.add_argument("--animals", type=int, default=None, metavar="N", help="the number of animals in view")
    footage.add_argument("--threshold", type=int, default=None, metavar="GREY",
                         help="grey levels from the background that are foreground (default: Otsu's, from the clip)")
    footage.add_argument("--fps", type=float, default=None, help="frame rate (required for an image folder)")
    add_value_options(footage, {
        "--contrast": ("dark|bright|auto", "animals darker or brighter than the background (default auto: found from "
                                           "the clip)"),
        "--background": ("median|FILE", "the background: the median of frames spread over the clip (default), or an "
                                        "image"),
        "--roi": ("x0,y0,x1,y1", "track only inside this rectangle of pixels (x1, y1 excluded)"),
        "--calibration": ("FILE", "camera_info YAML with arena_to_camera (`poulbot calibrate`): positions in metres "
                                  "too"),
        "--settings": ("FILE", "a settings.yaml a run wrote: reproduce it (options given here override it); for a bag, "
                               "the tracker's params file to re-track with (default: the bag's tracking/config)"),
        "--overlay-video": ("FILE", "also write the clip with the tracks drawn (.avi: MJPG, .mp4: mp4v)")})
    bag = track.add_argument_group("a bag")
    bag.add_argument("--corrections", default=None, metavar="YAML",
                     help="corrections to apply (format above): a bag is re-tracked with them; a video's table is "
                          "corrected into OUT/tracks_corrected.csv (a review's corrections.yaml)")
    bag.add_argument("--all-frames", action="store_true",
                     help="replay every foreground frame, also those the live tracker gave no tracks for")
    bag.add_argument("--recorded-corrections", action="store_true",
                     help="also apply the corrections recorded in the bag's experiment/events")
    track.add_argument("-o", "--output", default=None, metavar="OUT",
                       help="footage: the folder to write into (default INPUT-NAME_tracks); a bag: the CSV of the "
                            "corrected tracks (default tracks.csv)")


class LazyVerbs(argparse._SubParsersAction):
    """Verbs that finish their parser (a description from a module's docstring, arguments from its constants) only
    when chosen: `poulbot node list` must not import SciPy and OpenCV to describe `track` and `calibrate`."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._on_choice: dict[str, list] = {}

    def on_choice(self, name: str, finish) -> None:
        """Call finish(parser) before verb `name`'s own arguments are parsed."""
        self._on_choice.setdefault(name, []).append(finish)

    def add_module_verb(self, name: str, help_text: str, add_verbs) -> None:
        """Verb `name`, whose parser add_verbs(self) builds (importing what it needs) only when it is chosen."""
        self.add_parser(name, help=help_text)

        def rebuild(_) -> None:
            del self._name_parser_map[name]
            self._choices_actions = [action for action in self._choices_actions if action.dest != name]
            add_verbs(self)

        self.on_choice(name, rebuild)

    def __call__(self, parser, namespace, values, option_string=None):
        if values:
            for finish in self._on_choice.pop(values[0], []):
                finish(self.choices[values[0]])
        super().__call__(parser, namespace, values, option_string)

    def finish_all(self) -> None:
        """Every verb's parser finished now, and the action a plain one again (argcomplete walks the parsers
        before any verb is chosen, and only into plain subparser actions)."""
        for name in list(self._on_choice):
            for finish in self._on_choice.pop(name):
                finish(self.choices[name])
        self.__class__ = argparse._SubParsersAction  # type: ignore[assignment]


COMPLETION_SHELLS = ("bash", "zsh", "fish", "tcsh", "powershell")


def _cmd_completion(args: argparse.Namespace) -> int:
    import argcomplete

    print(argcomplete.shellcode(["poulbot"], shell=args.shell), end="")
    return 0


def _described_by(module_name: str, prefix: str = ""):
    """A finish(parser) for LazyVerbs: the parser's description is `prefix` and the module's docstring."""
    def finish(parser) -> None:
        import importlib

        parser.description = prefix + (importlib.import_module(module_name).__doc__ or "")

    return finish


def _add_launch_and_run(verbs: LazyVerbs) -> None:
    launch = verbs.add_parser("launch", help="start the nodes of a YAML launch file",
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs.on_choice("launch", _described_by("poulbot.tooling.launch_file"))
    launch.add_argument("file", type=Path, help="the experiment's launch YAML")
    launch.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after S seconds (overrides the file's duration_s; 0 = until Ctrl-C)")
    launch.add_argument("--output-dir", default=None, metavar="DIR",
                        help="folder for run folders (default: the file's output_dir, else ./runs)")
    launch.set_defaults(handler=_cmd_launch)

    run = verbs.add_parser("run", help="run one executable of a package (like `ros2 run`)")
    run.add_argument("package")
    run.add_argument("executable")
    run.add_argument("arguments", nargs=argparse.REMAINDER, help="arguments, including --ros-args ...")
    run.set_defaults(handler=_cmd_run)


def _add_completion(verbs: LazyVerbs) -> None:
    completion = verbs.add_parser("completion", help="print the shell code of poulbot's tab completion",
                                  description='Print the shell code that completes poulbot\'s verbs and options '
                                              'with the Tab key (argcomplete). In ~/.bashrc, after sourcing env.sh: '
                                              'eval "$(poulbot completion bash)"')
    completion.add_argument("shell", nargs="?", default="bash", choices=COMPLETION_SHELLS)
    completion.set_defaults(handler=_cmd_completion)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="poulbot", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = typing.cast(LazyVerbs, parser.add_subparsers(dest="verb", metavar="VERB", action=LazyVerbs))
    verbs.required = True

    _add_launch_and_run(verbs)

    from poulbot.sim import render_frame

    sim = verbs.add_parser("sim", help="the simulator without ROS").add_subparsers(dest="sim_verb", metavar="VERB")
    sim.required = True
    render = sim.add_parser("render", help="write a PNG of a rendered camera frame", description=render_frame.__doc__)
    render_frame.add_arguments(render)
    render.set_defaults(handler=_cmd_sim_render)

    calibrate = verbs.add_parser("calibrate", help="calibrate the overhead camera (intrinsics, distortion, pose "
                                 "over the floor) and report its error in mm on held-out points",
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs.on_choice("calibrate", _described_by("poulbot.vision.calibration"))
    verbs.on_choice("calibrate", _add_calibrate_arguments)
    calibrate.set_defaults(handler=_cmd_calibrate)

    # The ros2 CLI's introspection verbs (topic, node, param, interface) and the recorder (bag) live in their
    # own modules; each adds its verbs here.
    from poulbot.tooling import cli_analyze, cli_bag, cli_ros

    track = verbs.add_parser("track", help="track a video or an image folder, or re-track a recording (bag)",
                             formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs.on_choice("track", _described_by("poulbot.tracking.retrack", TRACK_DESCRIPTION))
    track.add_argument("input", metavar="VIDEO|FOLDER|BAG",
                       help="a video file or a folder of images to track; or a recording's bag folder (.mcap) with "
                            "vision/foreground and vision/robots to re-track")
    _add_track_arguments(track)
    track.set_defaults(handler=_cmd_track)

    cli_ros.add_verbs(verbs)
    cli_bag.add_verbs(verbs)
    verbs.add_module_verb("analyze", "turn recordings into behavioural measures, classification and leadership "
                          "plots (an HTML report)", cli_analyze.add_verbs)
    from poulbot.tooling import cli_review

    cli_review.add_verbs(verbs)
    from poulbot.tooling import cli_series

    cli_series.add_verbs(verbs)
    _add_completion(verbs)
    if "_ARGCOMPLETE" in os.environ:  # completing: argcomplete needs every parser now
        verbs.finish_all()
    return parser


NEGATIVE_VALUE_OPTIONS = ("--sim-distortion",)  # their values may start with '-' (e.g. -0.25,0,0,0,0)


def _attach_negative_values(argv: list[str]) -> list[str]:
    """`--opt -0.25,...` as `--opt=-0.25,...`: argparse takes a value that starts with '-' for an option."""
    joined: list[str] = []
    for item in argv:
        if joined and joined[-1] in NEGATIVE_VALUE_OPTIONS and item.startswith("-") and item[1:2].isdigit():
            joined[-1] = f"{joined[-1]}={item}"
        else:
            joined.append(item)
    return joined


def _quiet_stdout() -> None:
    """The reader of stdout went away (`poulbot topic list | head -1`): nothing more to say, and no second error
    when Python flushes stdout at exit."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def main(argv: list[str] | None = None) -> None:
    try:
        parser = build_parser()
        if "_ARGCOMPLETE" in os.environ:
            import argcomplete

            argcomplete.autocomplete(parser)  # answers the shell and exits
        args = parser.parse_args(_attach_negative_values(sys.argv[1:] if argv is None else argv))
        status = args.handler(args)
        sys.stdout.flush()  # a closed pipe shows here, where it is handled
        sys.exit(status)
    except BrokenPipeError:
        _quiet_stdout()
        sys.exit(0)
    except KeyboardInterrupt:  # Ctrl-C before a verb installs its own handling (e.g. while importing)
        sys.exit(130)


if __name__ == "__main__":
    main()
