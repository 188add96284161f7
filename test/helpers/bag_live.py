"""Recording bag_graph_peer.py's live graph with the real `poulbot bag record`, for the record and play tests."""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from test.helpers.ros_testing import HELPERS, process, ros_node, wait_for  # noqa: F401 (wait_for: for the bag tests)

PEER = HELPERS / "bag_graph_peer.py"
TOPICS = ["/camera/image_raw", "/tracking/chicks", "/tracking/group", "/experiment/events"]
WIDTH, HEIGHT = 516, 389


def last_status(log: Path) -> dict[str, int]:
    """Messages per topic in the recorder's last status line."""
    lines = [line for line in log.read_text().splitlines() if line.startswith("[record] ") and " msgs " in line]
    return {topic: int(count) for topic, count in re.findall(r"(/\S+) (\d+) msgs", lines[-1])} if lines else {}


def type_hash(info) -> str:
    return f"RIHS{info.topic_type_hash.version:02d}_{bytes(info.topic_type_hash.value).hex()}"


def record_live_graph(tmp_path: Path, record_args: list[str], stop_signal: int, duration_s: float = 3.0):
    """Start the recorder, then the graph (so every topic appears during the recording); stop the recorder
    with `stop_signal` once the graph has sent everything. Returns the bag, the counts sent, the recorder's
    exit code and log, and the publishers' type hashes as rclpy reports them."""
    bag, counts = tmp_path / "bag", tmp_path / "sent.json"
    log = tmp_path / "record.log"
    command = ["poulbot", "bag", "record", "-o", str(bag), "--status-interval", "0.2", *record_args]
    with process(command, log) as recorder:
        wait_for(lambda: "recording to" in log.read_text(), 30, "the recorder to start")
        peer = [sys.executable, str(PEER), "--duration", str(duration_s), "--counts", str(counts),
                "--image-size", f"{WIDTH}x{HEIGHT}"]
        with process(peer, tmp_path / "peer.log"), ros_node("bag_record_test") as ros:
            wait_for(counts.exists, 60, "the graph to publish")
            sent = json.loads(counts.read_text())
            try:  # the status line says when everything arrived; if something never does, the bag shows it
                wait_for(lambda: all(last_status(log).get(t, 0) >= n for t, n in sent.items()), 15, "the recorder")
            except TimeoutError:
                pass
            hashes = {t: {type_hash(i) for i in ros.node.get_publishers_info_by_topic(t)} for t in TOPICS}
            recorder.send_signal(stop_signal)
            code = recorder.wait(timeout=30)
    return bag, sent, code, log.read_text(), hashes
