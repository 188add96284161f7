"""Two robots as one setting, from one launch YAML (experiments/two_robots.launch.yaml): `poulbot launch` starts
the MuJoCo arena (no images, ideal perception), the group statistics and one behaviour node per robot in its
namespace with its remappings derived and its own start corner and goal; both robots complete their leadership
trials (poulbot2, released in corner B, heads for A: its first trial is not "done in 0.0 s"), the run is
recorded by `poulbot bag record`, one web monitor (`robots: all`) serves both robots' behaviour panels on one
page, and the analysis report of the bag has the who-follows-whom table."""
from __future__ import annotations

import json
import re
import time

import pytest

from test.helpers.ros_testing import ROOT, process, ros_node

pytestmark = pytest.mark.graph

TRIALS = 2


def _monitor_panels(log_file, timeout_s: float) -> tuple[dict, dict]:
    """The one web monitor's hello (its behaviour nodes by robot) and the parameter panels it serves a page, by
    robot, read over its WebSocket once both panels are loaded."""
    from websockets.sync.client import connect

    deadline = time.monotonic() + timeout_s
    while True:
        log = log_file.read_text()
        port = re.search(r"\[web_monitor\].*web monitor on http://127\.0\.0\.1:(\d+)/", log)
        loaded = re.findall(r"\[web_monitor\].*parameter panel: \d+ parameters of (/\w+/behavior)", log)
        if port and len(set(loaded)) == 2:
            break
        if time.monotonic() > deadline:
            raise AssertionError(f"the web monitor did not load both robots' panels in {timeout_s:g} s: "
                                 f"{log[-3000:]}")
        time.sleep(0.5)
    hello, panels = {}, {}
    with connect(f"ws://127.0.0.1:{port.group(1)}/ws", open_timeout=10) as page:
        while not hello or len(panels) < 2:
            message = json.loads(page.recv(timeout=10))
            if message["type"] == "hello":
                hello = message
            elif message["type"] == "parameters":
                panels[message["robot"]] = message
    return hello, panels


@pytest.mark.timeout(480)  # about 90 s of sim time; 2-4 min of wall time on a loaded 2-core machine
def test_a_two_robot_leadership_run_from_one_yaml(tmp_path):
    from poulbot_msgs.msg import BehaviorStatus, ExperimentEvent

    from poulbot.analysis.report import analyze
    from poulbot.tooling.qos import event_qos, state_qos

    launch = ["poulbot", "launch", str(ROOT / "experiments" / "two_robots.launch.yaml"), "--duration", "400",
              "--output-dir", str(tmp_path / "runs")]
    record = ["poulbot", "bag", "record", "-o", str(tmp_path / "bag"), "tracking/chicks", "vision/robots",
              "experiment/events", "sim/ground_truth"]
    events: list = []
    statuses: dict[str, BehaviorStatus] = {}
    with process(record, tmp_path / "record.log"), ros_node("two_robots_observer") as ros:
        ros.node.create_subscription(ExperimentEvent, "/experiment/events", events.append, event_qos())
        for robot in ("poulbot1", "poulbot2"):  # each robot's status in its own namespace
            ros.node.create_subscription(BehaviorStatus, f"/{robot}/behavior/status",
                                         lambda m, r=robot: statuses.__setitem__(r, m), state_qos())
        ros.spin_until(lambda: (tmp_path / "bag").exists(), 20.0, "the recorder starting")

        def session_ends() -> set[str]:
            return {e.robot_id for e in events if e.type == ExperimentEvent.TYPE_SESSION_END}

        with process(launch, tmp_path / "launch.log"):
            ros.spin_until(lambda: len(statuses) == 2, 60.0, f"both robots' behavior/status (logs in {tmp_path})")
            hello, panels = _monitor_panels(tmp_path / "launch.log", 60.0)
            ros.spin_until(lambda: session_ends() >= {"poulbot1", "poulbot2"}, 200.0,
                           f"both robots' sessions ending (logs in {tmp_path})")
        seen = len(events)

        def recorded_events() -> int:
            counts = re.findall(r"/experiment/events (\d+) msgs", (tmp_path / "record.log").read_text())
            return int(counts[-1]) if counts else 0

        ros.spin_until(lambda: recorded_events() >= seen, 30.0, f"the recorder counting the {seen} events")
    log = (tmp_path / "launch.log").read_text()
    # One web monitor for both robots: each robot's behaviour node has its panel on the one page.
    assert len(re.findall(r"web monitor on http://", log)) == 1, log[-3000:]
    assert hello["behavior_nodes"] == {"poulbot1": "/poulbot1/behavior", "poulbot2": "/poulbot2/behavior"}, hello
    for robot in ("poulbot1", "poulbot2"):
        assert panels[robot]["node"] == f"/{robot}/behavior"
        values = {p["name"]: p["value"] for p in panels[robot]["parameters"]}
        assert values["robot_id"] == robot, values  # each node's own table, not a copy of the other's
    trial_ends = [e for e in events if e.type == ExperimentEvent.TYPE_TRIAL_END]
    for robot in ("poulbot1", "poulbot2"):
        ends = [e for e in trial_ends if e.robot_id == robot]
        completed = [e for e in ends if {kv.key: kv.value for kv in e.data}.get("completed") == "true"]
        assert len(completed) == TRIALS, [e.description for e in ends]
        durations = [float({kv.key: kv.value for kv in e.data}["duration_s"]) for e in completed]
        assert min(durations) > 5.0, (robot, durations)  # corner to corner, not "done in 0.0 s"
    starts = {e.robot_id: {kv.key: kv.value for kv in e.data} for e in events
              if e.type == ExperimentEvent.TYPE_TRIAL_START and e.trial == 1}
    assert float(starts["poulbot1"]["goal_x_m"]) > 1.5 > float(starts["poulbot2"]["goal_x_m"])  # B, then A
    report = analyze([tmp_path / "bag"], tmp_path / "report", kind="group")
    assert not report.skipped, report.skipped
    (result,) = report.results
    assert result.following, "no who-follows-whom table"
    robots = {row["robot"] for row in result.following}
    assert robots == {"poulbot1", "poulbot2"}
    follows = [row["follows"] for row in result.following if row["follows"]]
    assert len(follows) == len({row["chick_id"] for row in result.following})  # one verdict per chick
    assert set(follows) & {"poulbot1", "poulbot2"}  # some chick followed a robot
    table = (tmp_path / "report" / "recordings" / result.name / "who_follows_whom.csv").read_text().splitlines()
    assert table[0].startswith("chick_id,robot,tracked_s,near_s,near_fraction")
    assert "Who follows whom" in (tmp_path / "report" / "index.html").read_text()
    print("\nwho follows whom:\n" + "\n".join(table))
