"""One-way latency of the tracker's input across processes: poulbot_msgs/Foreground (parallel float32
arrays) against the standard alternative a ROS user would reach for, sensor_msgs/PointCloud2 carrying the
same points (x, y, weight as float32 fields), side by side in the same run, with the same QoS.

    python test/bench/message_latency.py [--smoke] [--points N] [--messages M]

A peer process echoes each message back on another topic; latency = round trip / 2, measured with one
clock. Prints the median and 90th percentile per type and the ratio Foreground / PointCloud2.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 101))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

ECHO = r'''
import rclpy, sys
from rclpy.executors import ExternalShutdownException
from poulbot_msgs.msg import Foreground
from sensor_msgs.msg import PointCloud2
from poulbot.tooling.qos import state_qos
rclpy.init()
node = rclpy.create_node("latency_echo")
for cls, name in ((Foreground, "foreground"), (PointCloud2, "cloud")):
    pub = node.create_publisher(cls, f"/bench/{name}/back", state_qos())
    node.create_subscription(cls, f"/bench/{name}/out", lambda m, pub=pub: pub.publish(m), state_qos())
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
# Out without rclpy's teardown, which can hang with messages in flight (as node_runner's exit watchdog records).
sys.stdout.flush()
import os
os._exit(0)
'''


def foreground_message(points: int):
    import numpy as np
    from poulbot_msgs.msg import Foreground

    rng = np.random.default_rng(0)
    message = Foreground(feature_height_m=0.04, bin_size_m=0.01, foreground_pixel_count=points * 4)
    message.x_m = rng.uniform(0, 3, points).astype(np.float32)
    message.y_m = rng.uniform(0, 3, points).astype(np.float32)
    message.weight = rng.uniform(1, 4, points).astype(np.float32)
    return message


def cloud_message(points: int):
    import numpy as np
    from sensor_msgs.msg import PointCloud2, PointField

    rng = np.random.default_rng(0)
    data = np.column_stack([rng.uniform(0, 3, points), rng.uniform(0, 3, points),
                            rng.uniform(1, 4, points)]).astype(np.float32)
    fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
              for i, n in enumerate(("x", "y", "weight"))]
    return PointCloud2(height=1, width=points, fields=fields, is_bigendian=False, point_step=12,
                       row_step=12 * points, data=data.tobytes(), is_dense=True)


def measure(node, executor, name: str, message, cls, count: int) -> list[float]:
    from poulbot.tooling.qos import state_qos

    arrived: list[float] = []
    publisher = node.create_publisher(cls, f"/bench/{name}/out", state_qos())
    node.create_subscription(cls, f"/bench/{name}/back", lambda _m: arrived.append(time.perf_counter()), state_qos())
    deadline = time.monotonic() + 30
    while publisher.get_subscription_count() == 0 or node.count_publishers(f"/bench/{name}/back") == 0:
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            raise TimeoutError(f"echo peer not matched on /bench/{name}")
    # Matched from our side is not yet matched from the echo's: until its publisher sees our subscription, what
    # it sends back is lost. Send until one comes back (a clean-clone CI run lost message 0 on a loaded machine).
    while True:
        arrived.clear()
        publisher.publish(message)
        limit = time.monotonic() + 1.0
        while not arrived and time.monotonic() < limit:
            executor.spin_once(timeout_sec=0.01)
        if arrived:
            break
        if time.monotonic() > deadline:
            raise TimeoutError(f"no echo on /bench/{name}/back within 30 s of matching")
    drained = time.monotonic() + 0.3  # a late echo of an earlier probe must not be taken for a measured message's
    while time.monotonic() < drained:
        executor.spin_once(timeout_sec=0.01)
    latencies = []
    for index in range(count + 3):  # the first three warm the path up and are not counted
        arrived.clear()
        sent = time.perf_counter()
        publisher.publish(message)
        limit = time.monotonic() + 5
        while not arrived:
            executor.spin_once(timeout_sec=0.01)
            if time.monotonic() > limit:
                raise TimeoutError(f"no echo for /bench/{name} message {index}")
        if index >= 3:
            latencies.append((arrived[0] - sent) / 2 * 1e3)
    return latencies


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true", help="a short run (CI)")
    parser.add_argument("--points", type=int, default=5000, help="foreground bins per message")
    parser.add_argument("--messages", type=int, default=200)
    args = parser.parse_args()
    count = 20 if args.smoke else args.messages

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from poulbot_msgs.msg import Foreground
    from sensor_msgs.msg import PointCloud2

    echo = subprocess.Popen([sys.executable, "-c", ECHO], start_new_session=True)
    rclpy.init()
    try:
        node = rclpy.create_node("latency_bench")
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        results = {}
        # Interleave the two types in rounds so that machine load affects both alike.
        for _round in range(2):
            for name, message, cls in (("foreground", foreground_message(args.points), Foreground),
                                       ("cloud", cloud_message(args.points), PointCloud2)):
                results.setdefault(name, []).extend(measure(node, executor, name, message, cls, count // 2))
        print(f"one-way latency across processes, {args.points} points per message, {count} messages per type")
        for name, label in (("foreground", "poulbot_msgs/Foreground"), ("cloud", "sensor_msgs/PointCloud2")):
            values = sorted(results[name])
            print(f"  {label:26s} median {statistics.median(values):7.3f} ms   "
                  f"p90 {values[int(0.9 * (len(values) - 1))]:7.3f} ms")
        ratio = statistics.median(results["foreground"]) / statistics.median(results["cloud"])
        print(f"  ratio Foreground / PointCloud2 (median): {ratio:.2f}")
    finally:
        rclpy.try_shutdown()
        echo.terminate()
        try:
            echo.wait(timeout=10)
        except subprocess.TimeoutExpired:
            # The figures above are already measured: a stuck echo is killed rather than failing the bench.
            print("  (the echo process did not exit on SIGTERM within 10 s: killed)", file=sys.stderr)
            echo.kill()
            echo.wait(timeout=10)


if __name__ == "__main__":
    main()
