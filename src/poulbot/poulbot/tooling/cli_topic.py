"""`poulbot topic list|echo|hz|info|pub`: the ros2 CLI's topic verbs, with its options and output."""
from __future__ import annotations

import argparse
import sys
import time

from poulbot.tooling.cli_ros import AS_THE_DAEMON_SEES_IT, add_listing_options, add_verb, add_verb_group, print_names
from poulbot.tooling.ros_graph import DEFAULT_SPIN_TIME_S, GraphError, add_spin_time_argument, graph_session, topic_name

RELIABILITY = ("reliable", "best_effort")
DURABILITY = ("volatile", "transient_local")
HISTORY = ("keep_last", "keep_all")


# ------------------------------------------------------------------------------------------------------- QoS

def add_qos_arguments(parser: argparse.ArgumentParser, role: str, default_text: str) -> None:
    group = parser.add_argument_group("QoS", f"the {role}'s QoS ({default_text})")
    group.add_argument("--qos-reliability", choices=RELIABILITY, default=None)
    group.add_argument("--qos-durability", choices=DURABILITY, default=None)
    group.add_argument("--qos-history", choices=HISTORY, default=None)
    group.add_argument("--qos-depth", type=int, default=None, metavar="N", help="queue depth (keep_last)")


def adapted_qos(publishers, args: argparse.Namespace):
    """A subscription QoS that connects to every discovered publisher (the rule of topic_tools and of
    `ros2 topic echo`): reliable only if all of them are, transient local only if all of them are; options given
    on the command line win."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    profiles = [info.qos_profile for info in publishers]
    reliable = bool(profiles) and all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = bool(profiles) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    # Remote endpoints do not announce their depth: take enough of a latched history (the project's events
    # keep 100) to receive it whole.
    depth = 100 if latched else 10
    return QoSProfile(
        depth=args.qos_depth or depth,
        history=HistoryPolicy.KEEP_ALL if args.qos_history == "keep_all" else HistoryPolicy.KEEP_LAST,
        reliability=_reliability(args.qos_reliability) if args.qos_reliability else (
            ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT),
        durability=_durability(args.qos_durability) if args.qos_durability else (
            DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE),
    )


def publisher_qos(args: argparse.Namespace, times: int | None):
    """Reliable and transient local by default, so that every subscriber matches and a late one still gets the
    last message; with --times N (or --once) the history holds all N, so a subscriber that matches late or
    acknowledges slowly still receives every one."""
    from rclpy.qos import HistoryPolicy, QoSProfile

    return QoSProfile(
        depth=args.qos_depth or max(1, times or 1),
        history=HistoryPolicy.KEEP_ALL if args.qos_history == "keep_all" else HistoryPolicy.KEEP_LAST,
        reliability=_reliability(args.qos_reliability or "reliable"),
        durability=_durability(args.qos_durability or "transient_local"),
    )


def _reliability(name: str):
    from rclpy.qos import ReliabilityPolicy

    return ReliabilityPolicy.RELIABLE if name == "reliable" else ReliabilityPolicy.BEST_EFFORT


def _durability(name: str):
    from rclpy.qos import DurabilityPolicy

    return DurabilityPolicy.TRANSIENT_LOCAL if name == "transient_local" else DurabilityPolicy.VOLATILE


def _other_types(graph, topic: str, message_class) -> list[str]:
    """The types other than message_class's that the graph shows on the topic (a likely mistake)."""
    from poulbot.tooling.message_yaml import type_name_of

    publishers, subscriptions = graph.topic_endpoints(topic)
    known = sorted({e.topic_type for e in (*publishers, *subscriptions) if e.node_name != graph.node.get_name()})
    return [] if not known or type_name_of(message_class) in known else known


def _one_type(topic: str, types: list[str]) -> str:
    if len(types) > 1:
        raise GraphError(f"topic '{topic}' carries several types ({', '.join(types)}): give the type to use "
                         f"after the topic name")
    return types[0]


# ------------------------------------------------------------------------------------------------------- list

def cmd_list(args: argparse.Namespace) -> int:
    from poulbot.tooling.daemon import graph_answer

    listing = graph_answer(args, "topic_listing", include_hidden=args.include_hidden_topics)
    if args.count_topics:
        print(len(listing))
    elif args.verbose:
        for title, count_index in (("Published topics:", 2), ("Subscribed topics:", 3)):
            print(title)
            for entry in listing:
                count = entry[count_index]
                if count:
                    noun = ("publisher" if count_index == 2 else "subscriber") + ("s" if count > 1 else "")
                    print(f" * {entry[0]} [{', '.join(entry[1])}] {count} {noun}")
            print()
    else:
        for name, types, _, _ in listing:
            print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


# ------------------------------------------------------------------------------------------------------- echo

def cmd_echo(args: argparse.Namespace) -> int:
    from poulbot.tooling.message_yaml import get_field, get_message, message_to_csv, value_to_yaml

    topic = topic_name(args.topic)
    truncate = None if args.full_length else args.truncate_length
    with graph_session(args.spin_time) as graph:
        if args.message_type:
            message_class = get_message(args.message_type)
            # Publishers discovered within the spin time set the QoS; the subscription waits for later ones too.
            graph.wait_for(lambda: graph.node.count_publishers(topic) > 0)
            other = _other_types(graph, topic, message_class)
            if other:
                raise GraphError(f"topic '{topic}' carries {', '.join(other)}, not {args.message_type}; leave the "
                                 f"type out to use the topic's own")
        else:
            types = graph.wait_for_topic(topic, need_publisher=False)
            graph.wait_for(lambda: graph.node.count_publishers(topic) > 0)
            message_class = get_message(_one_type(topic, types))
        if args.field:
            get_field(message_class(), args.field)  # a wrong field name fails now, not at the first message
        qos = adapted_qos(graph.node.get_publishers_info_by_topic(topic), args)
        received = []

        def on_message(message):
            value = get_field(message, args.field) if args.field else message
            if args.csv:
                text = message_to_csv(value) if hasattr(value, "get_fields_and_field_types") else str(value)
                print(text, flush=True)
            else:
                print(value_to_yaml(value, truncate_length=truncate, no_arrays=args.no_arr, no_strings=args.no_str,
                                    flow_style=args.flow_style), end="---\n", flush=True)
            received.append(1)

        graph.node.create_subscription(message_class, topic, on_message, qos)
        deadline = time.monotonic() + args.timeout if args.timeout else None
        while not (args.once and received):
            if deadline is not None and not received and time.monotonic() > deadline:
                print(f"poulbot topic echo: no message on '{topic}' within --timeout {args.timeout:g} s",
                      file=sys.stderr)
                return 1
            graph.spin_once(0.1)
    return 0


# ------------------------------------------------------------------------------------------- hz, bw, delay

def _report_every_second(args: argparse.Namespace, on_message, report, raw: bool = True) -> int:
    """Subscribe to args.topic (once it has a publisher) with on_message(message, info), and print report() every
    second until Ctrl-C: 'no new messages' when none came since the last report, nothing before the first."""
    from poulbot.tooling.message_yaml import get_message

    topic = topic_name(args.topic)
    with graph_session(args.spin_time) as graph:
        types = graph.wait_for_topic(topic, need_publisher=True)
        message_class = get_message(_one_type(topic, types))
        qos = adapted_qos(graph.node.get_publishers_info_by_topic(topic), args)
        received = [0]

        def count(message, info) -> None:
            received[0] += 1
            on_message(message, info)

        graph.node.create_subscription(message_class, topic, count, qos, raw=raw)
        reported = 0
        next_report = time.monotonic() + 1.0
        while True:
            graph.spin_once(max(0.0, min(0.1, next_report - time.monotonic())))
            if time.monotonic() < next_report:
                continue
            next_report += 1.0
            text = report()
            if text is None:
                continue
            print("no new messages" if received[0] == reported else text, flush=True)
            reported = received[0]


def _received_s(info) -> float:
    # The middleware's receive time, not the callback's (which waits for the executor).
    return info["received_timestamp"] * 1e-9


def cmd_hz(args: argparse.Namespace) -> int:
    from poulbot.tooling.topic_rate import RateWindow

    rates = RateWindow(args.window)

    def report():
        statistics = rates.statistics()
        return None if statistics is None else statistics.report()

    # Raw bytes: the rate of 2 MB images is measured without paying for their deserialisation.
    return _report_every_second(args, lambda _, info: rates.add(_received_s(info)), report)


def cmd_bw(args: argparse.Namespace) -> int:
    from poulbot.tooling.topic_rate import BandwidthWindow

    window = BandwidthWindow(args.window)
    print(f"Subscribed to [{topic_name(args.topic)}]", flush=True)
    return _report_every_second(args, lambda data, info: window.add(_received_s(info), len(data)),
                                lambda: window.report(time.time()))


def cmd_delay(args: argparse.Namespace) -> int:
    from poulbot.tooling.stamps import stamp_to_ns
    from poulbot.tooling.topic_rate import DelayWindow

    delays = DelayWindow(args.window)

    def on_message(message, info) -> None:
        header = getattr(message, "header", None)
        if header is None:
            raise GraphError(f"{type(message).__name__} messages have no header: `topic delay` needs a stamp")
        delays.add((info["received_timestamp"] - stamp_to_ns(header.stamp)) * 1e-9)

    return _report_every_second(args, on_message, delays.report, raw=False)


# ------------------------------------------------------------------------------------------------------- info

def cmd_info(args: argparse.Namespace) -> int:
    from poulbot.tooling.daemon import graph_answer

    topic = topic_name(args.topic)
    info = graph_answer(args, "topic_info", topic=topic)
    if info is None:
        raise GraphError(f"topic '{topic}' is not published or subscribed by any node discovered within "
                         f"{args.spin_time:g} s; see `poulbot topic list` (or wait longer with --spin-time)")
    print(f"Type: {', '.join(info['types'])}")
    if args.verbose:
        print()
    for label, endpoints in (("Publisher count", info["publishers"]), ("Subscription count", info["subscriptions"])):
        print(f"{label}: {len(endpoints)}")
        if args.verbose:
            print()
            for endpoint in endpoints:
                print(endpoint)
                print()
    return 0


# ------------------------------------------------------------------------------------------------------- find

def cmd_find(args: argparse.Namespace) -> int:
    from poulbot.tooling.daemon import graph_answer

    parts = args.topic_type.strip("/").split("/")
    wanted = "/".join((parts[0], "msg", parts[1])) if len(parts) == 2 else "/".join(parts)
    listing = graph_answer(args, "topic_listing", include_hidden=args.include_hidden_topics)
    return print_names([name for name, types, _, _ in listing if wanted in types], args.count_topics)


# -------------------------------------------------------------------------------------------------------- pub

def cmd_pub(args: argparse.Namespace) -> int:
    from poulbot.tooling.message_yaml import get_message, message_from_yaml, type_name_of

    topic = topic_name(args.topic)
    message_class = get_message(args.message_type)
    if args.rate <= 0:
        raise GraphError(f"--rate must be positive, got {args.rate:g}")
    times = 1 if args.once else args.times
    wait_matching = args.wait_matching_subscriptions
    if wait_matching is None:
        wait_matching = 1 if times else 0
    with graph_session(DEFAULT_SPIN_TIME_S) as graph:
        now = lambda: graph.node.get_clock().now().to_msg()  # noqa: E731 - 'now' and 'auto' stamps
        message = message_from_yaml(message_class, args.values, now=now)  # bad values fail before anything starts
        publisher = graph.node.create_publisher(message_class, topic, publisher_qos(args, times))
        if wait_matching > 0:
            print(f"Waiting for at least {wait_matching} matching subscription(s)...", flush=True)
            # A subscriber of another type never matches: stop waiting when one shows up.
            matched = graph.wait_for(lambda: publisher.get_subscription_count() >= wait_matching
                                     or _other_types(graph, topic, message_class),
                                     timeout_s=args.max_wait_time_secs if args.max_wait_time_secs else 10 ** 9)
            if not matched:
                raise GraphError(f"fewer than {wait_matching} matching subscription(s) on '{topic}' after "
                                 f"{args.max_wait_time_secs:g} s (see `poulbot topic info {topic} -v`)")
        other = _other_types(graph, topic, message_class)
        if other:
            raise GraphError(f"topic '{topic}' carries {', '.join(other)}, not {type_name_of(message_class)}: "
                             f"these messages would reach none of its subscribers")
        print("publisher: beginning loop", flush=True)
        count = 0
        period = 1.0 / args.rate
        next_time = time.monotonic()
        while times is None or times == 0 or count < times:
            count += 1
            message = message_from_yaml(message_class, args.values, now=now)
            publisher.publish(message)
            if args.print and count % args.print == 0:
                print(f"publishing #{count}: {message!r}\n", flush=True)
            if times and count >= times:
                break
            next_time += period
            graph.spin_for(max(0.0, next_time - time.monotonic()))
        # Reliable readers acknowledge what they got; then stay a little so late joiners can still match.
        publisher.wait_for_all_acked()
        graph.spin_for(args.keep_alive)
    return 0


# --------------------------------------------------------------------------------------------------- parsers

def add_verbs(verbs, run) -> None:
    """`run(handler, name)` wraps a handler with the CLI's error and Ctrl-C handling."""
    group = add_verb_group(verbs, "topic", "inspect and publish topics (like `ros2 topic`)",
                           "Inspect and publish topics. Every command first waits for DDS discovery (see "
                           "--spin-time); list, info and find ask the graph daemon.")
    for add in (_add_list, _add_find, _add_echo, _add_statistics, _add_info, _add_pub):
        add(group, run)


def _add_list(group, run) -> None:
    """`topic list`: the topics of the graph."""
    listing = add_verb(group, run, "topic list", cmd_list, "the topics in the graph",
                       description=f"Print the topics of the graph, {AS_THE_DAEMON_SEES_IT}.")
    listing.add_argument("-t", "--show-types", action="store_true", help="also show each topic's type")
    listing.add_argument("-v", "--verbose", action="store_true", help="publishers and subscribers per topic")
    add_listing_options(listing, "topics")


def _add_find(group, run) -> None:
    """`topic find`: the topics of a type."""
    find = add_verb(group, run, "topic find", cmd_find, "the topics of a given type",
                    description="Print the topics that carry TYPE (e.g. sensor_msgs/msg/Image).")
    find.add_argument("topic_type", metavar="TYPE", help="package/msg/Name (or package/Name)")
    add_listing_options(find, "topics")


def _add_echo(group, run) -> None:
    """`topic echo`: print the messages of a topic."""
    echo = add_verb(group, run, "topic echo", cmd_echo, "print the messages of a topic",
                    description="Print each message on TOPIC as YAML followed by '---', until Ctrl-C (or the first "
                                "one with --once).\nThe QoS connects to every discovered publisher: best effort "
                                "unless they are all reliable, transient local if they all are.\nWithout TYPE, the "
                                "topic must be discovered within --spin-time; with TYPE, it also waits for a "
                                "publisher that starts later.\nExample: poulbot topic echo tracking/group --field "
                                "centre.x")
    echo.add_argument("topic", help="topic name (relative names are resolved from '/')")
    echo.add_argument("message_type", nargs="?", default=None, metavar="TYPE",
                      help="e.g. std_msgs/msg/String (default: the type discovered on the topic)")
    echo.add_argument("--once", action="store_true", help="print the first message and exit")
    echo.add_argument("--field", default=None, metavar="a.b",
                      help="print only this field (dotted path; a number indexes a sequence: chicks.0.id)")
    echo.add_argument("--csv", action="store_true", help="one comma-separated line per message")
    echo.add_argument("--flow-style", action="store_true", help="YAML flow style ({a: 1, b: [2, 3]})")
    echo.add_argument("-f", "--full-length", action="store_true", help="do not truncate long arrays and strings")
    echo.add_argument("-l", "--truncate-length", type=int, default=128, metavar="N",
                      help="keep the first N elements of arrays and characters of strings (default 128)")
    echo.add_argument("--no-arr", action="store_true", help="show arrays by their type and length only")
    echo.add_argument("--no-str", action="store_true", help="show strings by their length only")
    echo.add_argument("--timeout", type=float, default=None, metavar="S",
                      help="exit with status 1 if no message arrives within S seconds")
    add_qos_arguments(echo, "subscription", "default: adapted to the publishers")
    add_spin_time_argument(echo)


# name, handler, help, description, default window
STATISTICS_VERBS = (
    ("hz", cmd_hz, "print the rate of a topic", "Print the average rate of TOPIC every second (receive times, over "
     "the last --window messages), until Ctrl-C.", 10000),
    ("bw", cmd_bw, "print the bandwidth of a topic", "Print the bytes per second TOPIC carries and its messages' "
     "sizes every second (serialised sizes, over the last --window messages), until Ctrl-C.", 100),
    ("delay", cmd_delay, "print the delay of a topic's messages from their header stamps", "Print the average "
     "delay between each message's header stamp and its arrival every second (over the last --window messages), "
     "until Ctrl-C. The publisher's stamps must be on this machine's clock (not sim time).", 10000),
)


def _add_statistics(group, run) -> None:
    """`topic hz`, `topic bw`, `topic delay`: a statistic of a topic, every second."""
    for name, handler, help_text, description, window in STATISTICS_VERBS:
        verb = add_verb(group, run, f"topic {name}", handler, help_text, description=description)
        verb.add_argument("topic")
        verb.add_argument("-w", "--window", type=int, default=window, metavar="N",
                          help=f"messages in the window (default {window})")
        add_qos_arguments(verb, "subscription", "default: adapted to the publishers")
        add_spin_time_argument(verb)


def _add_info(group, run) -> None:
    """`topic info`: the type and endpoints of a topic."""
    info = add_verb(group, run, "topic info", cmd_info, "type and endpoints of a topic",
                    description="Print the type of TOPIC and how many publishers and subscriptions it has; with -v, "
                                "each endpoint's node, type hash, GID and QoS.")
    info.add_argument("topic")
    info.add_argument("-v", "--verbose", action="store_true", help="each endpoint's node, GID and QoS profile")
    add_spin_time_argument(info, daemon=True)


def _add_pub(group, run) -> None:
    """`topic pub`: publish messages on a topic."""
    pub = add_verb(group, run, "topic pub", cmd_pub, "publish messages on a topic",
                   description="Publish a message given in YAML, at --rate Hz until Ctrl-C, or --once, or --times N."
                               "\nA Header given as 'auto' and a Time given as 'now' are stamped with the current "
                               "time.\nExample: poulbot topic pub poulbot1/cmd_vel geometry_msgs/msg/Twist "
                               "'{linear: {x: 0.08}}' --rate 10")
    pub.add_argument("topic")
    pub.add_argument("message_type", metavar="TYPE", help="e.g. geometry_msgs/msg/Twist")
    pub.add_argument("values", nargs="?", default="{}", help="the message's fields in YAML (default: all defaults)")
    pub.add_argument("-r", "--rate", type=float, default=1.0, metavar="HZ", help="publishing rate (default 1)")
    pub.add_argument("-1", "--once", action="store_true", help="publish one message and exit")
    pub.add_argument("-t", "--times", type=int, default=None, metavar="N", help="publish N messages and exit")
    pub.add_argument("-w", "--wait-matching-subscriptions", type=int, default=None, metavar="N",
                     help="first wait for N matching subscriptions (default 1 with --once or --times, else 0)")
    pub.add_argument("--max-wait-time-secs", type=float, default=None, metavar="S",
                     help="give up (status 1) if those subscriptions do not match within S seconds (default: wait)")
    pub.add_argument("--keep-alive", type=float, default=0.1, metavar="S",
                     help="stay this long after the last message (default 0.1)")
    pub.add_argument("-p", "--print", type=int, default=1, metavar="N",
                     help="print every N-th message published (0: none; default 1)")
    add_qos_arguments(pub, "publisher", "default: reliable, transient local, depth 1 or the --times count")
