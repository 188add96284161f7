"""`poulbot bag play` start-up and timing: a bag of 1032x778 bgr8 images and TrackedChickArray messages, each at
10 Hz, is played to a subscriber in this process. Prints the start-up time (from starting the command to the
first message received), where it goes (the `poulbot` CLI's parser, rclpy's context and node, opening the
bag), the time after the last message until the player exits, and the timing error: each message's arrival
minus its recorded time, less the median of that offset (p50, p99, max, per topic). No peer figure: rosbag2's
player is not installable here (PLATFORM.md).

    python test/bench/bag_play.py [--smoke] [--seconds S] [--rate R]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 101))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(ROOT / "config" / "fastdds.xml"))
from test.helpers.ros_testing import ros_node  # noqa: E402

WIDTH, HEIGHT = 1032, 778
PERIOD_NS = 100_000_000
START_NS = 1_797_000_000_000_000_000


def write_bag(path: Path, seconds: float) -> int:
    """The bench's bag; each message's header stamp is its recorded time (so that arrivals can be matched)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    from poulbot.bag.typestore import BagTypestore
    from poulbot.bag.writer import SplitBagWriter

    zero = QosTime(0, 0)
    best_effort = Qos(QosHistory.KEEP_LAST, 5, QosReliability.BEST_EFFORT, QosDurability.VOLATILE, zero, zero,
                      QosLiveliness.AUTOMATIC, zero, False)
    reliable = best_effort._replace(reliability=QosReliability.RELIABLE, depth=10)
    store = BagTypestore()
    types = store.store.types
    writer = SplitBagWriter(path, "mcap", typestore=store)
    image = writer.add_topic("/camera/image_raw", "sensor_msgs/msg/Image", [best_effort])
    chicks = writer.add_topic("/tracking/chicks", "poulbot_msgs/msg/TrackedChickArray", [reliable])
    pixels = np.random.default_rng(0).integers(0, 255, (HEIGHT, WIDTH, 3), dtype=np.uint8).reshape(-1)
    count = int(seconds * 1e9 / PERIOD_NS)
    for index in range(count):
        stamp_ns = START_NS + index * PERIOD_NS
        header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](
            sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id="camera")
        frame = types["sensor_msgs/msg/Image"](header=header, height=HEIGHT, width=WIDTH, encoding="bgr8",
                                               is_bigendian=0, step=WIDTH * 3, data=pixels)
        writer.write(image, stamp_ns, bytes(store.store.serialize_cdr(frame, "sensor_msgs/msg/Image")))
        tracks_ns = stamp_ns + PERIOD_NS // 2
        header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](
            sec=tracks_ns // 10**9, nanosec=tracks_ns % 10**9), frame_id="arena")
        message = types["poulbot_msgs/msg/TrackedChickArray"](header=header, frame_number=index, chicks=[])
        writer.write(chicks, tracks_ns, bytes(store.store.serialize_cdr(message, message.__msgtype__)))
    writer.close()
    return 2 * count


def startup_parts(bag: Path) -> dict[str, float]:
    """Seconds spent, in a fresh process, on the steps before the first message: the CLI's parser, rclpy's
    context and node, and opening the bag (checked metadata, rosbags' reader)."""
    code = f"""
import time, json
t = time.perf_counter()
from poulbot.tooling.cli import build_parser
build_parser().parse_args(['bag', 'play', {str(bag)!r}])
parts = {{'cli parser': time.perf_counter() - t}}
t = time.perf_counter()
from poulbot.tooling.ros_context import private_node
ros = private_node('bench_player', with_executor=False)
parts['rclpy context and node'] = time.perf_counter() - t
t = time.perf_counter()
from poulbot.bag.reading import open_bag
with open_bag({str(bag)!r}) as reader:
    next(reader.messages())
parts['open the bag, first message'] = time.perf_counter() - t
ros.close()
print(json.dumps(parts))
"""
    import json

    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    if result.returncode != 0:
        raise RuntimeError(result.stderr[-2000:])
    return json.loads(result.stdout.strip().splitlines()[-1])


def play(bag: Path, expected: int, rate: float) -> dict:
    from poulbot_msgs.msg import TrackedChickArray
    from sensor_msgs.msg import Image

    from poulbot.tooling.qos import sensor_qos, state_qos

    arrivals: dict[str, list[tuple[int, int]]] = {"/camera/image_raw": [], "/tracking/chicks": []}

    def on(topic):
        def callback(message, info) -> None:
            received = info.get("received_timestamp", 0) or time.time_ns()
            stamp = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
            arrivals[topic].append((stamp, received))
        return callback

    with ros_node("bench_play_listener") as ros:
        ros.node.create_subscription(Image, "/camera/image_raw", on("/camera/image_raw"), sensor_qos(50))
        ros.node.create_subscription(TrackedChickArray, "/tracking/chicks", on("/tracking/chicks"), state_qos(50))
        started = time.monotonic()
        # --wait-for-subscribers: no message lost while discovery matches this process's subscriptions.
        player = subprocess.Popen(["poulbot", "bag", "play", str(bag), "--rate", str(rate), "--no-progress",
                                   "--wait-for-subscribers", "30"], stdout=subprocess.DEVNULL,
                                  stderr=subprocess.PIPE, text=True)
        ready: list[float] = []  # when the player said it starts playing (its announce line)
        reader = threading.Thread(target=_watch_announce, args=(player.stderr, ready), daemon=True)
        reader.start()
        first = ros.spin_until(lambda: any(arrivals.values()) and time.monotonic(), 120, "the first message")
        ros.spin_until(lambda: player.poll() is not None, 600, "the player to exit")
        exited, exited_ns = time.monotonic(), time.time_ns()
        reader.join(timeout=5)
        if player.returncode != 0:
            raise RuntimeError(f"the player exited with {player.returncode}")
    received = sum(map(len, arrivals.values()))
    last_ns = max(r for values in arrivals.values() for _s, r in values)
    return {"startup_s": first - started, "ready_s": (ready[0] - started) if ready else float("nan"),
            "total_s": exited - started, "arrivals": arrivals, "received": received,
            "after_last_s": max(exited_ns - last_ns, 0) / 1e9}


def _watch_announce(stream, ready: list[float]) -> None:
    for line in stream:
        if not ready and " messages on " in line:
            ready.append(time.monotonic())
        if line.startswith("poulbot bag play: error"):
            sys.stderr.write(line)


def timing_errors_ms(arrivals: dict[str, list[tuple[int, int]]], rate: float) -> dict[str, np.ndarray]:
    """Per topic: |arrival - recorded time / rate - the median offset| in ms (all topics share the median)."""
    offsets = {topic: np.array([received - (START_NS + (stamp - START_NS) / rate) for stamp, received in values])
               for topic, values in arrivals.items() if values}
    median = np.median(np.concatenate(list(offsets.values())))
    return {topic: np.abs(values - median) / 1e6 for topic, values in offsets.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="a short bag")
    parser.add_argument("--seconds", type=float, default=None, help="the bag's length (default 15, smoke 3)")
    parser.add_argument("--rate", type=float, default=1.0, help="playback rate")
    args = parser.parse_args()
    seconds = args.seconds or (3.0 if args.smoke else 15.0)
    with tempfile.TemporaryDirectory(prefix="bench_bag_play_") as tmp:
        bag = Path(tmp) / "bag"
        expected = write_bag(bag, seconds)
        size_mb = sum(p.stat().st_size for p in bag.glob("*.mcap")) / 1e6
        parts = startup_parts(bag)
        result = play(bag, expected, args.rate)
    span_s = (expected / 2 - 1) * PERIOD_NS / 1e9 + PERIOD_NS / 2e9
    print(f"poulbot bag play, {os.cpu_count()} cores (load average {os.getloadavg()[0]:.1f}): {seconds:g} s bag, "
          f"{expected} messages ({size_mb:.0f} MB: {WIDTH}x{HEIGHT} bgr8 images and tracks, 10 Hz each), rate "
          f"{args.rate:g}")
    print(f"  start-up: command started -> player ready (publishers matched) {result['ready_s']:.2f} s, -> first "
          f"message received {result['startup_s']:.2f} s; in a fresh process: "
          + ", ".join(f"{name} {value:.2f} s" for name, value in parts.items()))
    print(f"  whole run {result['total_s']:.2f} s for {span_s / args.rate:.2f} s of messages; "
          f"{result['after_last_s']:.2f} s from the last message to the player's exit")
    print(f"  received {result['received']} of {expected} messages")
    for topic, errors in timing_errors_ms(result["arrivals"], args.rate).items():
        print(f"  timing error {topic}: p50 {np.percentile(errors, 50):.2f} ms, p99 {np.percentile(errors, 99):.2f} "
              f"ms, max {errors.max():.2f} ms over {len(errors)} messages")


if __name__ == "__main__":
    main()
