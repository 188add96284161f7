"""Sustained recording of the arena's traffic by `poulbot bag record`: raw 1032x778 bgr8 images at 10 Hz plus
tracks, group state, events and every other poulbot_msgs type and a CameraInfo at 10 Hz (bag_graph_peer.py
--extra-topics, in another process), on this machine's cores. Prints the rate written, the loss (messages
sent that are not in the bag) and the recorder process's CPU (user + sys time / wall time over the publishing
window). The peer is the rosbags Writer alone, without ROS, writing the same messages (the recording's upper
bound): the ratio is the recorder's CPU over the writer's for the same data.

Then rosbag2's compression (--compression-mode message|file, zstd) on camera images: the simulator's rendered
1032x778 frames and real footage (../shared/data's 14 zebrafish): bytes in the bag without and with
compression (the ratio) and the writer's CPU per image on one core. The live peer above sends random pixels,
which do not compress, so the ratio is measured on these frames, written by the recorder's own SplitBagWriter.

    python test/bench/record.py [--smoke] [--seconds S] [--storage mcap|sqlite3] [--rate HZ]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from test.helpers.ros_testing import wait_for  # noqa: E402
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 101))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
PEER = ROOT / "test" / "helpers" / "bag_graph_peer.py"
EXCLUDE = "^/(rosout|parameter_events)$"


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def recorded_total(log: Path) -> int:
    lines = [line for line in log.read_text().splitlines() if line.startswith("[record] ") and " msgs " in line]
    match = re.search(r"topics, (\d+) msgs", lines[-1]) if lines else None
    return int(match.group(1)) if match else 0


def start(command: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(command, stdout=log.open("wb"), stderr=subprocess.STDOUT, start_new_session=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))


def stop(popen: subprocess.Popen) -> int:
    if popen.poll() is None:
        os.killpg(popen.pid, signal.SIGINT)
        try:
            return popen.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(popen.pid, signal.SIGKILL)
    return popen.wait()


def record_live(folder: Path, seconds: float, storage: str, rate_hz: float) -> dict:
    bag, counts = folder / "bag", folder / "sent.json"
    record_log, peer_log = folder / "record.log", folder / "peer.log"
    recorder = start([sys.executable, "-m", "poulbot.tooling.cli", "bag", "record", "-a", "--exclude", EXCLUDE,
                      "-o", str(bag), "--storage", storage, "--status-interval", "0.5"], record_log)
    peer = None
    try:
        wait_for(lambda: "recording to" in record_log.read_text(), 60, "the recorder")
        peer = start([sys.executable, str(PEER), "--extra-topics", "--duration", str(seconds), "--counts",
                      str(counts), "--image-size", "1032x778", "--rate", str(rate_hz)], peer_log)
        wait_for(lambda: "publishing" in peer_log.read_text(), 60, "the peer to match the recorder")
        cpu0, wall0 = cpu_seconds(recorder.pid), time.monotonic()
        wait_for(counts.exists, seconds + 60, "the peer to finish")
        cpu1, wall1 = cpu_seconds(recorder.pid), time.monotonic()
        sent = json.loads(counts.read_text())
        try:
            wait_for(lambda: recorded_total(record_log) >= sum(sent.values()), 10, "the last messages")
        except TimeoutError:
            pass  # lost: the bag's counts show it
        code = stop(recorder)
    finally:
        stop(recorder)
        if peer is not None:
            stop(peer)
    if code != 0:
        raise RuntimeError(f"the recorder exited with {code}:\n{record_log.read_text()[-2000:]}")
    from ruamel.yaml import YAML

    info = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    got = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    size = sum((bag / name).stat().st_size for name in info["relative_file_paths"])
    return {"bag": bag, "sent": sent, "got": got, "bytes": size, "cpu": (cpu1 - cpu0) / (wall1 - wall0),
            "window_s": wall1 - wall0}


def direct_writer_cpu(bag: Path, storage: str, folder: Path) -> float:
    """CPU seconds the rosbags Writer alone spends writing the recorded messages again (no ROS)."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    from poulbot.bag.typestore import BagTypestore

    store = BagTypestore()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    spent = 0.0
    with AnyReader([bag]) as reader, Writer(folder / "direct", version=9, storage_plugin=plugin) as writer:
        connections = {}
        for connection in reader.connections:
            store.ensure(connection.msgtype)
            connections[connection.id] = writer.add_connection(connection.topic, connection.msgtype,
                                                               typestore=store.store)
        for connection, timestamp, data in reader.messages():
            data = bytes(data)
            started = time.process_time()
            writer.write(connections[connection.id], timestamp, data)
            spent += time.process_time() - started
        started = time.process_time()
    return spent + time.process_time() - started  # with the close (index, metadata)


def camera_sources(count: int) -> dict[str, list]:
    from test.bench.image_link import ZEBRAFISH, footage_frames, simulated_frames

    sources = {"simulator (easy preset), 10 chicks": simulated_frames("easy", count)}
    if ZEBRAFISH.is_dir():
        sources["zebrafish footage (real)"] = footage_frames(count)
    return sources


def compressed_size(images: list, folder: Path, storage: str, mode: str) -> tuple[int, float]:
    """Bytes of the bag's files and the writer's CPU seconds per image, for `images` as bgr8 Image messages
    at 10 Hz written with --compression-mode `mode`."""
    from poulbot.bag.typestore import BagTypestore
    from poulbot.bag.writer import Compression, SplitBagWriter

    store = BagTypestore()
    types = store.store.types
    messages = []
    for index, image in enumerate(images):
        height, width = image.shape[:2]
        header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=index // 10,
                                              nanosec=index % 10 * 100_000_000), frame_id="camera")
        frame = types["sensor_msgs/msg/Image"](header=header, height=height, width=width, encoding="bgr8",
                                               is_bigendian=0, step=width * 3, data=image.reshape(-1))
        messages.append(bytes(store.store.serialize_cdr(frame, "sensor_msgs/msg/Image")))
    bag = folder / f"{storage}_{mode}_{len(list(folder.iterdir()))}"
    started = time.process_time()
    writer = SplitBagWriter(bag, storage, typestore=store, compression=Compression(mode))
    record = writer.add_topic("/camera/image_raw", "sensor_msgs/msg/Image", [])
    for index, data in enumerate(messages):
        writer.write(record, 10**18 + index * 100_000_000, data)
    writer.close()
    spent = time.process_time() - started
    return sum(p.stat().st_size for p in writer.file_paths), spent / len(messages)


def print_compression(storage: str, count: int, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    print(f"compression of camera images ({storage}, {count} frames a source, zstd as rosbags writes it, one core):")
    for name, images in camera_sources(count).items():
        height, width = images[0].shape[:2]
        raw, raw_cpu = compressed_size(images, folder, storage, "none")
        for mode in ("message", "file"):
            size, cpu = compressed_size(images, folder, storage, mode)
            print(f"  {name} {width}x{height}: --compression-mode {mode}: {raw / size:.1f}x smaller "
                  f"({raw / count / 1024:.0f} -> {size / count / 1024:.0f} KiB a frame), writer CPU "
                  f"{1000 * cpu:.1f} ms a frame (uncompressed {1000 * raw_cpu:.1f} ms)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="a few seconds")
    parser.add_argument("--seconds", type=float, default=None, help="publishing time (default 20, smoke 3)")
    parser.add_argument("--storage", default="mcap", choices=("mcap", "sqlite3"))
    parser.add_argument("--rate", type=float, default=10.0, help="images (and every other topic) per second")
    args = parser.parse_args()
    seconds = args.seconds or (3.0 if args.smoke else 20.0)

    with tempfile.TemporaryDirectory(prefix="bench_record_") as tmp:
        folder = Path(tmp)
        result = record_live(folder, seconds, args.storage, args.rate)
        sent, got = result["sent"], result["got"]
        total_sent = sum(sent.values())
        lost = {t: n - got.get(t, 0) for t, n in sent.items() if n != got.get(t, 0)}
        window = result["window_s"]
        print(f"poulbot bag record ({args.storage}), {os.cpu_count()} cores: {window:.1f} s of 1032x778 bgr8 images "
              f"at {args.rate:g} Hz + {len(sent) - 1} other topics")
        print(f"  written: {total_sent / window:.0f} msgs/s, {result['bytes'] / window / 1e6:.1f} MB/s "
              f"({sent['/camera/image_raw'] / window:.1f} images/s)")
        print(f"  loss: {sum(max(0, v) for v in lost.values())} of {total_sent} messages"
              + (f" ({', '.join(f'{t} {n}' for t, n in lost.items())})" if lost else ""))
        print(f"  recorder CPU (user+sys / wall): {100 * result['cpu']:.1f} % of one core")
        peer_cpu = direct_writer_cpu(result["bag"], args.storage, folder) / window
        print(f"peer, the rosbags Writer alone on the same messages (no ROS): {100 * peer_cpu:.1f} % of one core")
        print(f"ratio recorder / writer alone: {result['cpu'] / peer_cpu:.1f}x the CPU")
        print_compression(args.storage, 3 if args.smoke else 30, folder / "compression")
        if lost:
            sys.exit(1)


if __name__ == "__main__":
    main()
