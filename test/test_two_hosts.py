"""The graph spread over two "computers": two network namespaces joined by a veth pair, as the paper's set-up
spreads the work over a camera PC and a control PC. The camera host runs the simulator (camera, robot, chicks)
and the detector; the control host runs the tracker, the behaviour and the web monitor. Between them there is
only UDP over the link: the control host's processes have no shared-memory transport (config/fastdds_udp.xml),
discovery is multicast over the veth (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET), and no LOCALHOST restriction.

It shows the closed loop across the link: detections cross to the tracker, whose tracks and the robot's pose drive
the behaviour, whose commands cross back and move the simulated robot; a viewer on the camera host watches the
control host's web monitor. The camera -> command latency across the link is printed (the two hosts share the
machine's monotonic clock), not asserted: speed is the benches' to judge."""
from __future__ import annotations

import math
import statistics
import sys
from contextlib import ExitStack
from pathlib import Path

import pytest

from test.helpers.network_namespaces import skip_reason, two_hosts
from test.helpers.ros_testing import ROOT, process, wait_for

pytestmark = pytest.mark.graph

UDP_PROFILE = ROOT / "config" / "fastdds_udp.xml"
CAMERA_HOST_PROFILE = ROOT / "config" / "fastdds.xml"  # shared memory between camera and detector, UDP outward
OBSERVER = ROOT / "test" / "helpers" / "host_observer.py"


def read_lines(path: Path, kind: str) -> list[list[str]]:
    if not path.exists():
        return []
    return [line.split()[1:] for line in path.read_text().splitlines() if line.startswith(kind + " ")]


def test_the_closed_loop_runs_across_two_hosts_over_udp(tmp_path):
    reason = skip_reason()
    if reason:
        pytest.skip(f"two-hosts test skipped: {reason}")
    from poulbot.sim.camera_model import CameraConfig
    from poulbot.vision.camera_info_yaml import write_calibration

    calibration = write_calibration(tmp_path / "calibration.yaml", CameraConfig().geometry())
    sim_time = ["-p", "use_sim_time:=true"]
    port = 18080
    with two_hosts() as (camera_host, control_host), ExitStack() as stack:
        def start(host, profile: Path, name: str, argv: list[str]) -> None:
            environment = ["env", f"FASTRTPS_DEFAULT_PROFILES_FILE={profile}", "ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET"]
            stack.enter_context(process(host.command([*environment, *argv]), tmp_path / f"{name}.log"))

        start(camera_host, CAMERA_HOST_PROFILE, "sim", [
            "poulbot", "run", "poulbot_sim", "mujoco_sim", "--ros-args", "-p", "scenario:=group_test",
            "-p", "real_time_factor:=1.0"])
        start(camera_host, CAMERA_HOST_PROFILE, "detector", [
            "poulbot", "run", "poulbot_vision", "detector", "--ros-args", "-p", f"calibration_file:={calibration}",
            *sim_time])
        start(control_host, UDP_PROFILE, "tracker", [
            "poulbot", "run", "poulbot_tracking", "tracker", "--ros-args", "-p", f"calibration_file:={calibration}",
            *sim_time])
        start(control_host, UDP_PROFILE, "behavior", [
            "poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", *sim_time,
            "-p", "experiment:=leadership_test", "-p", "trials:=1", "-p", "corner_inset_m:=1.4"])
        start(control_host, UDP_PROFILE, "monitor", [
            "poulbot", "run", "poulbot_monitor", "web_monitor", "--ros-args", "-p", "host:=0.0.0.0",
            "-p", f"port:={port}", "-p", f"allowed_hosts:={control_host.address}"])
        camera_seen, control_seen = tmp_path / "camera_host.txt", tmp_path / "control_host.txt"
        viewer_seen = tmp_path / "viewer.txt"
        # The two observers alike (UDP only), so that the same detection's receipt on each gives the link's cost.
        start(camera_host, UDP_PROFILE, "camera_observer", [
            sys.executable, str(OBSERVER), "--role", "camera_host", "--out", str(camera_seen)])
        start(camera_host, UDP_PROFILE, "viewer", [
            sys.executable, str(OBSERVER), "--role", "viewer", "--out", str(viewer_seen),
            "--monitor", f"ws://{control_host.address}:{port}/ws"])
        start(control_host, UDP_PROFILE, "control_observer", [
            sys.executable, str(OBSERVER), "--role", "control_host", "--out", str(control_seen)])

        def robot_moved():
            path = [(float(x), float(y)) for x, y in read_lines(camera_seen, "robot")]
            return len(path) > 1 and math.dist(path[0], path[-1]) > 0.3

        logs = f"(logs in {tmp_path})"
        wait_for(lambda: any(int(n) > 0 for (n,) in read_lines(control_seen, "tracks")), 120.0,
                 f"chick tracks on the control host from the camera host's detections {logs}")
        wait_for(lambda: len(read_lines(control_seen, "decision")) >= 20, 60.0,
                 f"the behaviour's decisions on camera frames {logs}")
        wait_for(robot_moved, 60.0, f"the robot in the camera host's simulator moving on the control host's "
                                    f"commands {logs}")
        wait_for(lambda: any(int(n) > 0 for (n,) in read_lines(viewer_seen, "page")), 60.0,
                 f"the control host's web monitor showing chicks to a viewer on the camera host {logs}")

    # A decision names the camera frame it was made on, and that frame's robot pose came over the link.
    detections = {int(stamp): (int(sent), int(received)) for stamp, sent, received in read_lines(control_seen, "robots")}
    decisions = {int(stamp): int(t) for stamp, t in reversed(read_lines(control_seen, "decision"))}  # the first
    named = [stamp for stamp in decisions if stamp in detections]
    assert len(named) >= 0.5 * len(decisions), f"{len(named)} of {len(decisions)} decisions name a received pose"
    link_ms = [(received - sent) * 1e-6 for sent, received in detections.values()]
    decision_ms = [(decisions[stamp] - detections[stamp][0]) * 1e-6 for stamp in named]
    print(f"two hosts over UDP (one run, this machine's load): a robot detection crosses the link in median "
          f"{statistics.median(link_ms):.2f} ms, p99 {percentile(link_ms, 0.99):.2f} ms ({len(link_ms)}); detector "
          f"output -> command on the other host median {statistics.median(decision_ms):.1f} ms, p99 "
          f"{percentile(decision_ms, 0.99):.1f} ms ({len(decision_ms)} decisions)")


def percentile(values: list[float], share: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(share * (len(ordered) - 1)))]
