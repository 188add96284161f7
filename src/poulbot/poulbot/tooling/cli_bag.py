"""`poulbot bag record|play|info|reindex`: rosbag2 bags (MCAP by default, or SQLITE3) recorded, replayed and described
without rosbag2, with `ros2 bag`'s verb names and options. Built on rclpy and rosbags (poulbot.bag)."""
from __future__ import annotations

import argparse
import sys

RECORD_DESCRIPTION = """\
Record topics of the live graph to a rosbag2 bag (MCAP by default).

Topics and their types are discovered live, also those that appear during the recording. Each topic is
recorded with a QoS that connects to all its publishers (reliable only if they all are, transient local only
if they all are), as serialized messages stamped with their receive time (with --use-sim-time: the /clock time
they arrived at). A status line goes to stderr: rewritten in place on a terminal, else printed every 10 s with
the messages and bytes per topic. Ctrl-C or SIGTERM closes the bag; if the recorder is killed (SIGKILL),
everything but the last --flush-interval of data stays readable.

Compression, as rosbag2's: --compression-mode file compresses each closed file to NAME.zstd, message compresses
each message (a zstd frame). Raw camera images get 3x (real footage) to 40x (the simulator's frames) smaller
(test/bench/record.py prints the ratio). rosbags and `poulbot bag info|play` read both; the mcap tools read a
message-compressed MCAP file with each payload decompressed, and a file-compressed one once decompressed.

examples:
  poulbot bag record -a -o trial_03
  poulbot bag record -o trial_03 camera/image_raw tracking/chicks experiment/events --max-bag-duration 600
  poulbot bag record -a --exclude '^/(rosout|parameter_events)$' -o trial_03 --storage sqlite3
  poulbot bag record -e '^/tracking/' -o trial_03 --compression-mode file --max-bag-size 4000000000
  poulbot bag record -a -o sim_run --use-sim-time     # stamped on the simulator's /clock
"""

PLAY_DESCRIPTION = """\
Publish a bag's messages on their topics with the original timing (relative to the receive times, scaled by
--rate) and the recorded publishers' QoS. A bag split into several files plays as one.

One clock: with --clock, /clock carries the recording's time, so that nodes started with use_sim_time:=true
(tracking, analysis) run on it. A bag that holds /clock (recorded from the simulator) has its own /clock
played and the player adds none; a bag without one gets the player's /clock at HZ from the recorded times.

On a terminal: space pauses and resumes, s (or the right arrow) plays the next message while paused, the up
and down arrows change the rate by 10 %; a progress line is rewritten in place (elsewhere: every 10 s).

examples:
  poulbot bag play trial_03
  poulbot bag play trial_03 --rate 2 --topics camera/image_raw --clock
  poulbot bag play trial_03 --remap tracking/chicks:=replay/chicks --exclude '^/experiment/'
  poulbot bag play trial_03 --start-offset 120 --start-paused
"""

REINDEX_DESCRIPTION = """\
Make a bag whose recorder was killed (SIGKILL, power cut) whole again: the file it was writing gets an index
(its complete chunks, or committed SQLITE3 transactions, are kept) and metadata.yaml lists every file. Run it
before `bag info` or `bag play` on such a bag; on a closed bag it does nothing. It also rebuilds a damaged
metadata.yaml (kept as metadata.yaml.damaged) from the bag's files, and one that lists a file that is missing,
empty, cut short or not a bag file: each such file is named (one that is not a bag file is set aside, e.g.
DIR_1.mcap.empty, never overwritten).
"""

INFO_DESCRIPTION = """\
Print a bag's files, size, storage, duration, start and end, and per topic its type and count. First every
chunk and message is read and checked (MCAP CRCs where the file has them, as poulbot's recorder writes them;
every message as valid CDR of its type; the index against the data): a damaged bag gets one line saying
which file, chunk or row and time, and exit status 2.
"""


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text}: must be > 0")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text}: must be >= 0")
    return value


def _default_bag_name() -> str:
    import time

    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


def _cmd_record(args: argparse.Namespace) -> int:
    from poulbot.bag.recorder import TopicSelection
    from poulbot.bag.writer import BagError, Compression
    from poulbot.tooling.bag_recorder import RecordOptions, record

    try:
        selection = TopicSelection.from_arguments(args.topics, args.all, args.exclude, args.regex)
        compression = Compression(args.compression_mode, args.compression_format)
        return record(RecordOptions(args.output or _default_bag_name(), selection, args.storage,
                                    args.max_bag_duration, args.flush_interval, args.status_interval,
                                    max_bag_size_bytes=args.max_bag_size, compression=compression,
                                    use_sim_time=args.use_sim_time))
    except (ValueError, BagError, OSError) as error:
        print(f"poulbot bag record: error: {error}", file=sys.stderr)
        return 2


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    return text or type(error).__name__


def _failed(verb: str, bag: str, error: BaseException) -> int:
    """The one line a broken bag gets (exit 2). Errors other than BagError are not expected from poulbot.bag's
    checked open path; if one comes anyway, it is still one line naming the bag, not a traceback."""
    from poulbot.bag.writer import BagError

    if isinstance(error, BagError):
        print(f"poulbot bag {verb}: error: {_one_line(error)}", file=sys.stderr)
    else:
        print(f"poulbot bag {verb}: error: {bag}: cannot be read ({type(error).__name__}: {_one_line(error)}); "
              f"`poulbot bag info {bag}` checks it", file=sys.stderr)
    return 2


def _cmd_play(args: argparse.Namespace) -> int:
    from poulbot.tooling.bag_player import PlayOptions, play

    try:
        return play(PlayOptions(args.bag, args.rate, args.loop, args.topics, args.clock or 0.0, args.delay,
                                args.wait_for_subscribers, args.exclude, args.remap or [], args.start_offset,
                                args.start_paused, keyboard=False if args.disable_keyboard_controls else None,
                                progress=not args.no_progress))
    except Exception as error:  # noqa: BLE001 - see _failed
        return _failed("play", args.bag, error)


def _print_lines(lines) -> None:
    """Print to stdout; a reader that went away (`| head`) ends the output quietly, as a Unix tool does."""
    try:
        for line in lines:
            print(line)
        sys.stdout.flush()
    except BrokenPipeError:
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error when Python exits


def _cmd_info(args: argparse.Namespace) -> int:
    from poulbot.bag.info import bag_info_text

    try:
        text = bag_info_text(args.bag, check=not args.no_check)
    except Exception as error:  # noqa: BLE001 - see _failed
        return _failed("info", args.bag, error)
    _print_lines([text])
    return 0


def _cmd_reindex(args: argparse.Namespace) -> int:
    from poulbot.bag.reindex import reindex

    try:
        _print_lines(reindex(args.bag))
    except Exception as error:  # noqa: BLE001 - see _failed
        return _failed("reindex", args.bag, error)
    return 0


def _size(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text}: must be >= 0 bytes")
    return value


def _bag_verb(bag_verbs, name: str, summary: str, description: str, handler):
    """A verb that takes one bag folder."""
    verb = bag_verbs.add_parser(name, help=summary, description=description,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    verb.add_argument("bag", metavar="DIR", help="the bag's folder")
    verb.set_defaults(handler=handler)
    return verb


def add_verbs(verbs) -> None:
    bag = verbs.add_parser("bag", help="record, replay and describe rosbag2 bags (like `ros2 bag`)",
                           description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    bag_verbs = bag.add_subparsers(dest="bag_verb", metavar="VERB")
    bag_verbs.required = True
    _add_record(bag_verbs)
    _add_play(bag_verbs)
    info = _bag_verb(bag_verbs, "info", "describe and check a bag (files, duration, topics, counts)",
                     INFO_DESCRIPTION, _cmd_info)
    info.add_argument("--no-check", action="store_true",
                      help="do not read every message first (faster on a large bag; damage goes unnoticed)")
    _bag_verb(bag_verbs, "reindex", "recover a bag whose recorder was killed", REINDEX_DESCRIPTION, _cmd_reindex)


def _add_record(bag_verbs) -> None:
    record = bag_verbs.add_parser("record", help="record live topics to a bag", description=RECORD_DESCRIPTION,
                                  formatter_class=argparse.RawDescriptionHelpFormatter)
    record.add_argument("topics", nargs="*", metavar="TOPIC", help="topics to record (relative names get a '/')")
    record.add_argument("-a", "--all", action="store_true", help="record every topic (with --exclude: but those)")
    record.add_argument("-o", "--output", default=None, metavar="DIR",
                        help="the bag's folder, which must not exist (default rosbag2_YYYY_MM_DD-HH_MM_SS)")
    record.add_argument("-s", "--storage", default="mcap", choices=("mcap", "sqlite3"),
                        help="storage format (default mcap)")
    record.add_argument("-e", "--regex", default=None, metavar="REGEX",
                        help="also record every topic whose name matches this regular expression")
    record.add_argument("-x", "--exclude", default=None, metavar="REGEX",
                        help="skip topics whose name matches this regular expression")
    record.add_argument("-d", "--max-bag-duration", type=_non_negative, default=0.0, metavar="S",
                        help="start a new file every S seconds (0: no duration limit, the default)")
    record.add_argument("-b", "--max-bag-size", type=_size, default=0, metavar="BYTES",
                        help="start a new file before one holds more than BYTES of messages (0: no size limit)")
    record.add_argument("--compression-mode", default="none", choices=("none", "file", "message"),
                        help="zstd compression of each closed file or of each message (default none)")
    record.add_argument("--compression-format", default="zstd", choices=("zstd",),
                        help="the compressor (rosbag2's; default zstd)")
    record.add_argument("--use-sim-time", action="store_true",
                        help="stamp messages with the /clock time they arrive at (the simulator's time), not the "
                             "system time")
    record.add_argument("--flush-interval", type=_positive, default=1.0, metavar="S",
                        help="write buffered messages to disk at least every S seconds: at most this much is "
                             "lost if the recorder is killed (default 1)")
    record.add_argument("--status-interval", type=_non_negative, default=None, metavar="S",
                        help="print the status line every S seconds (0: only at the end; default 1 on a "
                             "terminal, where it is rewritten in place, else 10)")
    record.set_defaults(handler=_cmd_record)


def _add_play(bag_verbs) -> None:
    play = _bag_verb(bag_verbs, "play", "replay a bag with its original timing and QoS", PLAY_DESCRIPTION, _cmd_play)
    play.add_argument("-r", "--rate", type=_positive, default=1.0, help="speed factor (default 1: real time)")
    play.add_argument("-l", "--loop", action="store_true", help="start again at the end, until Ctrl-C")
    play.add_argument("--topics", nargs="+", default=None, metavar="TOPIC", help="play only these topics")
    play.add_argument("-x", "--exclude", default=None, metavar="REGEX",
                      help="do not play the topics whose name matches this regular expression")
    play.add_argument("-m", "--remap", nargs="+", default=None, metavar="FROM:=TO",
                      help="publish topic FROM under the name TO (e.g. tracking/chicks:=replay/chicks)")
    play.add_argument("--start-offset", type=_non_negative, default=0.0, metavar="S",
                      help="start S seconds into the bag")
    play.add_argument("-p", "--start-paused", action="store_true",
                      help="start paused (space on the terminal starts the replay)")
    play.add_argument("--disable-keyboard-controls", action="store_true",
                      help="ignore the keyboard even on a terminal")
    play.add_argument("--no-progress", action="store_true", help="print no progress line")
    play.add_argument("--clock", type=_positive, nargs="?", const=40.0, default=None, metavar="HZ",
                      help="publish /clock with the recording's time: the recorded /clock if the bag has one, "
                           "else the player's at HZ (default 40)")
    play.add_argument("-d", "--delay", type=_non_negative, default=0.0, metavar="S",
                      help="wait S seconds before the first message")
    play.add_argument("--wait-for-subscribers", type=_non_negative, default=0.0, metavar="S",
                      help="before starting, wait up to S seconds until every played topic has a subscriber")
