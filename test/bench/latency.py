"""Camera frame -> robot command latency through the whole loop: the simulator's camera (1032x778 bgr8, 10
chicks) -> detector (robot markers, foreground) -> tracker (`tracking/group`, stamped with the camera frame it
answered) -> behaviour node, which decides at once on each new pose and group state and publishes its command
with `behavior/status`, whose `input_stamp` is the camera frame the decision fully reflects (the older of the
pose's and the group state's stamps: a frame counts as decided on once the tracker's answer to it was used).
Side by side in the same run, a peer that does no work: a relay node answering each camera frame at once with a
BehaviorStatus carrying its stamp, so the ratio shows what the detector, tracker and behaviour add to DDS's own
two hops of a camera frame.

One observer process timestamps, on its own wall clock, each camera frame and each status naming that frame:
latency = status receipt - frame receipt (the frame's one-way transport to the observer is left out of both).
Goal (issue 26): p99 <= 30 ms, median <= 10 ms for 10 chicks. The machine's load average is printed beside.

    python test/bench/latency.py [--smoke] [--seconds S]
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 101))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

RELAY = r'''
import rclpy
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import Image
from poulbot_msgs.msg import BehaviorStatus
from poulbot.tooling.qos import sensor_qos, state_qos
rclpy.init()
node = rclpy.create_node("latency_relay")
pub = node.create_publisher(BehaviorStatus, "/bench/relay_status", state_qos())
def answer(image):
    pub.publish(BehaviorStatus(header=image.header, input_stamp=image.header.stamp, robot_id="relay"))
node.create_subscription(Image, "camera/image_raw", answer, sensor_qos())
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
'''


def percentile(values: list[float], share: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(share * (len(ordered) - 1))))]


def main() -> None:
    import signal

    import rclpy
    from poulbot_msgs.msg import BehaviorStatus
    from sensor_msgs.msg import Image

    from poulbot.sim.camera_model import CameraConfig
    from poulbot.tooling.qos import sensor_qos, state_qos
    from poulbot.vision.camera_info_yaml import write_calibration

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true", help="a short run (CI): 8 s of frames")
    parser.add_argument("--seconds", type=float, default=60.0, help="wall seconds of frames measured")
    args = parser.parse_args()
    seconds = 8.0 if args.smoke else args.seconds

    folder = Path(tempfile.mkdtemp(prefix="poulbot_latency_"))
    calibration = write_calibration(folder / "calibration.yaml", CameraConfig().geometry())
    sim_time = ["-p", "use_sim_time:=true"]
    commands = {
        "sim": ["poulbot", "run", "poulbot_sim", "mujoco_sim", "--ros-args", "-p", "scenario:=group_test",
                "-p", "chick_count:=10", "-p", "real_time_factor:=1.0"],
        "detector": ["poulbot", "run", "poulbot_vision", "detector", "--ros-args", "-p",
                     f"calibration_file:={calibration}", *sim_time],
        "tracker": ["poulbot", "run", "poulbot_tracking", "tracker", "--ros-args", *sim_time],
        "behavior": ["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", *sim_time, "-p",
                     "experiment:=leadership_test", "-p", "trials:=1"],
        "relay": [sys.executable, "-c", RELAY],
    }
    processes = [subprocess.Popen(command, stdout=open(folder / f"{name}.log", "wb"), stderr=subprocess.STDOUT,
                                  start_new_session=True) for name, command in commands.items()]
    rclpy.init()
    node = rclpy.create_node("latency_observer")
    frames: dict[int, float] = {}
    graph: dict[int, float] = {}
    relay: dict[int, float] = {}

    from poulbot.tooling.stamps import stamp_to_ns as stamp_ns

    def on_image(message):
        frames.setdefault(stamp_ns(message.header.stamp), time.monotonic())

    def answered(store):
        def callback(message):
            key = stamp_ns(message.input_stamp)
            if key in frames and key not in store:  # the first decision on that frame
                store[key] = time.monotonic() - frames[key]
        return callback

    node.create_subscription(Image, "camera/image_raw", on_image, sensor_qos())
    node.create_subscription(BehaviorStatus, "behavior/status", answered(graph), state_qos(depth=50))
    node.create_subscription(BehaviorStatus, "/bench/relay_status", answered(relay), state_qos(depth=50))
    try:
        deadline = time.monotonic() + 120.0
        while len(graph) < 5 and time.monotonic() < deadline:  # start-up, discovery, the first decisions
            rclpy.spin_once(node, timeout_sec=0.05)
        if len(graph) < 5:
            raise SystemExit(f"latency: no decisions within 120 s; logs in {folder}")
        graph.clear(), relay.clear()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for p in processes:
            try:
                os.killpg(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
        for p in processes:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
    ms_graph = [v * 1e3 for v in graph.values()]
    ms_relay = [v * 1e3 for v in relay.values()]
    if not ms_graph or not ms_relay:
        raise SystemExit(f"latency: too few answers (graph {len(ms_graph)}, relay {len(ms_relay)}); logs in {folder}")
    p99 = percentile(ms_graph, 0.99)
    median = statistics.median(ms_graph)
    print(f"camera frame -> command latency over {seconds:g} s ({len(ms_graph)} frames decided on), load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores:")
    print(f"  full loop (detector + tracker + behaviour): median {median:6.1f} ms, p99 {p99:6.1f} ms, "
          f"max {max(ms_graph):6.1f} ms")
    print(f"  relay peer (no work):                       median {statistics.median(ms_relay):6.1f} ms, p99 "
          f"{percentile(ms_relay, 0.99):6.1f} ms ({len(ms_relay)} frames)")
    print(f"  ratio graph / relay: median {median / statistics.median(ms_relay):.1f}x, "
          f"p99 {p99 / percentile(ms_relay, 0.99):.1f}x")
    print(f"  goal p99 <= 30 ms: {'met' if p99 <= 30 else 'NOT met'}; median <= 10 ms: "
          f"{'met' if median <= 10 else 'NOT met'}")


if __name__ == "__main__":
    main()
