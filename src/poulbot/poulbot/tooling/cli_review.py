"""`poulbot review RUN_FOLDER`: look at a tracked recording's frames with its tracks, jump to the moments worth
checking, and correct identities, in the browser.

    poulbot review clip_tracks/                 the output folder of `poulbot track clip.avi -o clip_tracks/`
    poulbot review clip_tracks/ --source clip.avi --port 8090 --no-browser
    poulbot review trial_03/ --video trial_03.avi [--calibration camera.yaml] [-o trial_03_review/]
                                                a live recording: the bag's tracking/chicks (the live ids) over
                                                the video the camera node recorded (with its .timestamps.csv)

The page (served on 127.0.0.1, with a token in the URL printed) shows the frames with the tracks, ids and trails,
a timeline, the ranked moments (tracks born or lost, two tracks closer than a body length, jumps of more than a
body length in one frame, low confidence) and the corrections: swap two ids from now on, move a track, delete it
from now on, split it, join two. Each is saved at once to RUN_FOLDER/corrections.yaml (the file
`poulbot track BAG --corrections` reads) with who made it, when and why; Apply writes
RUN_FOLDER/tracks_corrected.csv (`--apply` does that without the page; for a bag, both go to the -o folder;
`poulbot track BAG --corrections OUT/corrections.yaml` re-tracks the bag with them). Ctrl-C stops the server.
"""
from __future__ import annotations

import argparse
import sys


def _open(args: argparse.Namespace):
    from pathlib import Path

    from poulbot.review.bag_source import is_bag, open_bag_recording
    from poulbot.review.source import ReviewSourceError, open_run_folder

    path = Path(args.run_folder)
    if not is_bag(path) and not (path / "tracks.csv").exists() and is_bag(path / "bag"):
        # a `make demo` run folder: its bag, the camera video recorded beside it, its calibration
        args.video = args.video or (str(path / "camera.avi") if (path / "camera.avi").is_file() else None)
        args.calibration = args.calibration or (str(path / "calibration.yaml")
                                                if (path / "calibration.yaml").is_file() else None)
        args.output = args.output or str(path / "review")
        if not args.video:
            raise ReviewSourceError(f"{path} holds a bag ({path / 'bag'}) but no camera video: give --video FILE, or "
                                    f"run the demo with POULBOT_DEMO_VIDEO=1 (it records {path / 'camera.avi'})")
        path = path / "bag"
    if not is_bag(path):
        if args.video or args.calibration or args.output:
            raise ReviewSourceError(f"--video, --calibration and -o apply to a bag; {path} is not one (a run folder "
                                    f"of `poulbot track` takes --source)")
        return open_run_folder(path, args.source, args.body_length)
    if not args.video:
        raise ReviewSourceError(f"{path} is a bag: give the video the camera node recorded with it, --video FILE "
                                f"(its .timestamps.csv beside it)")
    output = Path(args.output) if args.output else path.with_name(path.stem + "_review")
    return open_bag_recording(path, args.video, output, args.calibration, args.body_length)


def _cmd_review(args: argparse.Namespace) -> int:
    from poulbot.bag.writer import BagError
    from poulbot.review.corrections import CorrectionError
    from poulbot.review.server import ReviewServer
    from poulbot.review.session import ReviewSession
    from poulbot.review.source import ReviewSourceError
    from poulbot.review.tracks import TracksTableError
    from poulbot.tracking.settings_file import SettingsFileError
    from poulbot.vision.camera_info_yaml import CalibrationFileError
    from poulbot.vision.footage import FootageError
    from poulbot.vision.sidecar import SidecarError

    if args.body_length is not None and not args.body_length > 0:
        print(f"poulbot review: --body-length {args.body_length:g}: give one animal's length (> 0) in the tracks' "
              f"unit", file=sys.stderr)
        return 2
    try:
        session = ReviewSession(_open(args))
    except (ReviewSourceError, TracksTableError, SettingsFileError, CalibrationFileError, FootageError,
            CorrectionError, BagError, SidecarError) as error:
        print(f"poulbot review: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # e.g. an output folder that cannot be made
        print(f"poulbot review: {error}", file=sys.stderr)
        return 2
    if args.apply:
        applied = session.apply()
        print(f"applied {applied['corrections']} corrections of {applied['corrections_file']}: wrote "
              f"{applied['tracks_csv']} ({applied['rows']} rows, {len(applied['ids'])} tracks)")
        return 0
    try:
        server = ReviewServer(session, args.host, args.port)
    except OSError as error:  # e.g. the port is taken
        print(f"poulbot review: cannot serve on {args.host}:{args.port}: {error}", file=sys.stderr)
        return 2
    info = session.info()
    print(f"reviewing {info['source']}: {info['frames']} frames, {len(session.source.table.ids())} tracks, "
          f"{len(session.moments())} moments to check; {len(session.log.edits)} corrections loaded", flush=True)
    if info["left_out"]:
        print(f"poulbot review: {info['left_out']} tracks messages have no video frame of their stamp (frames the "
              f"recorder dropped): not shown", file=sys.stderr)
    print(f"open {server.url}", flush=True)
    if not args.no_browser:
        import webbrowser

        webbrowser.open(server.url)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0


def add_verbs(verbs) -> None:
    parser = verbs.add_parser("review", help="look at a tracked recording's frames and correct its identities in "
                              "the browser", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_folder", metavar="RUN_FOLDER|BAG",
                        help="the output folder of `poulbot track VIDEO -o OUT/`, or a recording's bag")
    from poulbot.tooling.cli import add_value_options

    add_value_options(parser, {
        "--source": ("VIDEO|FOLDER", "the footage tracked (default: the one settings.yaml names)"),
        "--video": ("FILE", "a bag: the video recorded with it (the camera node's, with its .timestamps.csv)"),
        "--calibration": ("FILE", "a bag: the camera's calibration, for moving tracks (pixel -> metres)")})
    parser.add_argument("-o", "--output", default=None, metavar="DIR",
                        help="a bag: where the corrections and the corrected tracks go (default BAG_review/)")
    parser.add_argument("--port", type=int, default=0, help="port to serve on (default: a free one)")
    parser.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1: this machine)")
    parser.add_argument("--body-length", type=float, default=None, metavar="L",
                        help="one animal's length in the tracks' unit (default: from settings.yaml)")
    parser.add_argument("--no-browser", action="store_true", help="print the URL, do not open a browser")
    parser.add_argument("--apply", action="store_true",
                        help="no page: apply the folder's corrections.yaml, write tracks_corrected.csv and exit")
    parser.set_defaults(handler=_cmd_review)
