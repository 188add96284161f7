"""`poulbot topic list|echo|hz|info|pub`, run as the real command against peers in other processes: the values,
rates and endpoints it prints are the ones the peers publish; unknown names fail clearly; Ctrl-C stops the
long-running verbs with status 0."""
from __future__ import annotations

import json
import os
import re
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from test.helpers.poulbot_command import POULBOT, SPIN, poulbot, poulbot_together
from test.helpers.ros_testing import ROOT, process, ros_node

pytestmark = pytest.mark.graph



class Streaming:
    """A long-running `poulbot` command whose output is read as it comes, then stopped with SIGINT."""

    def __init__(self, *args: str):
        self.popen = subprocess.Popen([POULBOT, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                      start_new_session=True)
        self.output = ""
        self.selector = selectors.DefaultSelector()
        self.selector.register(self.popen.stdout, selectors.EVENT_READ)
        os.set_blocking(self.popen.stdout.fileno(), False)

    def read_until(self, predicate, timeout_s: float, what: str) -> str:
        deadline = time.monotonic() + timeout_s
        while not predicate(self.output):
            if time.monotonic() > deadline or self.popen.poll() is not None:
                raise AssertionError(f"no {what} after {timeout_s:g} s (exit {self.popen.poll()}); output:\n"
                                     f"{self.output}\nstderr:\n{self.stop_and_stderr()}")
            if self.selector.select(timeout=0.1):
                self.output += self.popen.stdout.read() or ""
        return self.output

    def interrupt(self) -> tuple[int, str]:
        os.killpg(self.popen.pid, signal.SIGINT)
        code = self.popen.wait(timeout=10)
        return code, self.stop_and_stderr()

    def stop_and_stderr(self) -> str:
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, signal.SIGKILL)
            self.popen.wait()
        if self.stderr is None:
            self.output += self.popen.stdout.read() or ""
            self.stderr = self.popen.stderr.read()
        return self.stderr

    stderr: str | None = None

    def close(self):
        self.stop_and_stderr()
        self.selector.close()
        self.popen.stdout.close()
        self.popen.stderr.close()


def read_then_interrupt(args: tuple[str, ...], predicate, timeout_s: float, what: str) -> tuple[str, int, str]:
    """Runs `poulbot *args` until its output satisfies `predicate`, then stops it with SIGINT: (the output read
    until then, the exit code, stderr)."""
    stream = Streaming(*args)
    try:
        output = stream.read_until(predicate, timeout_s, what)
        code, stderr = stream.interrupt()
    finally:
        stream.close()
    return output, code, stderr


def peer(*args: str, log: Path):
    return process([sys.executable, "-m", "test.helpers.cli_peer", *args], log, cwd=ROOT)


@pytest.fixture(scope="module")
def peers(tmp_path_factory):
    """/cli/counter: numbered strings at 20 Hz, reliable; /cli/camera: small images at 10 Hz, best effort;
    /cli/twist: Twists with angular.z counting, transient local."""
    logs = tmp_path_factory.mktemp("peers")
    with peer("--topic", "cli/counter", "--rate", "20", "--node-name", "counter_peer", log=logs / "counter.log"), \
         peer("--topic", "cli/camera", "--type", "image", "--rate", "10", "--best-effort",
              "--node-name", "camera_peer", log=logs / "camera.log"), \
         peer("--topic", "cli/twist", "--type", "twist", "--rate", "10", "--transient-local",
              "--node-name", "twist_peer", log=logs / "twist.log"):
        with ros_node("peers_ready") as ros:
            # Started, not just spawned: the listings must not race the peers' own start-up.
            ros.spin_until(lambda: all(ros.node.count_publishers(t) for t in ("/cli/counter", "/cli/camera",
                                                                                 "/cli/twist")), 60, "the peers")
        yield logs


def test_list_shows_every_published_topic_with_its_type(peers):
    expected = {"/cli/counter": "std_msgs/msg/String", "/cli/camera": "sensor_msgs/msg/Image",
                "/cli/twist": "geometry_msgs/msg/Twist", "/rosout": "rcl_interfaces/msg/Log"}
    deadline = time.monotonic() + 60
    while True:
        # A list is what a new participant discovered before the graph settled; on a loaded machine a peer can
        # announce itself later than that, so the three listings are taken again until each shows every peer.
        typed, plain, count = poulbot_together(("topic", "list", "-t", *SPIN), ("topic", "list", *SPIN),
                                               ("topic", "list", "-c", *SPIN))
        assert typed.returncode == plain.returncode == count.returncode == 0, typed.stderr + plain.stderr
        typed_lines, names = typed.stdout.splitlines(), plain.stdout.splitlines()
        complete = ({f"{name} [{kind}]" for name, kind in expected.items()} <= set(typed_lines)
                    and set(expected) <= set(names) and int(count.stdout) >= len(expected))
        if complete or time.monotonic() > deadline:
            break
    assert complete, f"{typed.stdout}\n{plain.stdout}\n{count.stdout}"
    assert typed_lines == sorted(typed_lines) and names == sorted(names)
    assert all(" " not in name for name in names)


def test_echo_once_prints_the_published_message_as_yaml(peers):
    echo = poulbot("topic", "echo", "cli/twist", "--once", *SPIN)
    assert echo.returncode == 0, echo.stderr
    document, separator, rest = echo.stdout.partition("---\n")
    assert separator and rest == ""
    message = yaml.safe_load(document)
    assert message["linear"] == {"x": 0.08, "y": 0.0, "z": 0.0}
    assert message["angular"]["z"] >= 1.0 and float(message["angular"]["z"]).is_integer()


def test_echo_field_of_a_best_effort_topic_and_truncation(peers):
    # A best-effort publisher: a reliable subscription would never match it, so this also checks the QoS rule.
    field, truncated, full = poulbot_together(
        ("topic", "echo", "cli/camera", "--once", "--field", "header.frame_id", *SPIN),
        ("topic", "echo", "/cli/camera", "sensor_msgs/msg/Image", "--once", "-l", "3", *SPIN),
        ("topic", "echo", "cli/camera", "--once", "--full-length", "--field", "data", *SPIN))
    assert field.returncode == 0, field.stderr
    assert re.fullmatch(r"frame \d+\n---\n", field.stdout), field.stdout
    message = yaml.safe_load(truncated.stdout.split("---\n")[0])
    assert message["data"] == [0, 1, 2, "..."] and message["width"] == 300
    assert message["encoding"] == "mon..."  # strings are truncated too
    assert yaml.safe_load(full.stdout.split("---\n")[0]) == list(range(256)) * 2 + [0] * 88


def test_echo_streams_every_message_in_order_and_stops_on_ctrl_c(peers):
    output, code, stderr = read_then_interrupt(("topic", "echo", "cli/counter", *SPIN),
                                               lambda text: text.count("---\n") >= 5, 60, "five messages")
    numbers = [int(yaml.safe_load(doc)["data"].split()[1]) for doc in output.split("---\n")[:5]]
    assert numbers == list(range(numbers[0], numbers[0] + 5)), output  # reliable: none lost, none repeated
    assert code == 0 and "Traceback" not in stderr, stderr


def test_echo_of_a_wrong_field_or_topic_fails_clearly(peers):
    field, missing, silent = poulbot_together(
        ("topic", "echo", "cli/counter", "--field", "dat", *SPIN),
        ("topic", "echo", "/cli/nowhere", "--spin-time", "1.5"),
        ("topic", "echo", "/cli/silent", "std_msgs/msg/String", "--timeout", "1", "--spin-time", "1"))
    assert silent.returncode == 1 and "no message on '/cli/silent' within --timeout 1 s" in silent.stderr
    assert field.returncode == 1
    assert "'dat'" in field.stderr and "its fields: data" in field.stderr
    assert missing.returncode == 1
    assert "'/cli/nowhere'" in missing.stderr and "poulbot topic list" in missing.stderr


def test_hz_reports_the_publishers_rate(peers):
    output, code, stderr = read_then_interrupt(("topic", "hz", "cli/counter", *SPIN),
                                               lambda text: text.count("average rate:") >= 3, 60, "three rate reports")
    reports = re.findall(r"average rate: (\d+\.\d{3})\n\tmin: (\d+\.\d{3})s max: (\d+\.\d{3})s "
                         r"std dev: (\d+\.\d{5})s window: (\d+)", output)
    assert len(reports) >= 3, output
    rate, _, _, _, window = reports[-1]
    assert abs(float(rate) - 20.0) < 0.15 * 20.0, output
    assert int(window) > int(reports[0][4])  # the window grows as messages arrive
    assert code == 0 and "Traceback" not in stderr, stderr


def _type_hash(type_name: str) -> str:
    package, kind, name = type_name.split("/")
    from ament_index_python.packages import get_package_share_directory

    description = json.loads((Path(get_package_share_directory(package)) / kind / f"{name}.json").read_text())
    return next(h["hash_string"] for h in description["type_hashes"] if h["type_name"] == type_name)


def test_info_counts_endpoints_and_shows_their_qos(peers):
    info, verbose, missing = poulbot_together(("topic", "info", "cli/twist", *SPIN),
                                              ("topic", "info", "/cli/camera", "-v", *SPIN),
                                              ("topic", "info", "/cli/nowhere", "--spin-time", "1.5"))
    assert info.returncode == 0, info.stderr
    assert info.stdout == "Type: geometry_msgs/msg/Twist\nPublisher count: 1\nSubscription count: 0\n"
    verbose = verbose.stdout
    assert verbose.startswith("Type: sensor_msgs/msg/Image\n\nPublisher count: 1\n\nNode name: camera_peer\n"
                              "Node namespace: /\nTopic type: sensor_msgs/msg/Image\n")
    assert f"Topic type hash: {_type_hash('sensor_msgs/msg/Image')}\n" in verbose
    assert "Endpoint type: PUBLISHER\n" in verbose
    assert re.search(r"\nGID: ([0-9a-f]{2}\.){15}[0-9a-f]{2}\n", verbose)
    assert "QoS profile:\n  Reliability: BEST_EFFORT\n" in verbose and "  Durability: VOLATILE\n" in verbose
    assert verbose.endswith("Subscription count: 0\n\n")
    assert missing.returncode == 1 and "'/cli/nowhere'" in missing.stderr and "poulbot topic list" in missing.stderr


def test_pub_once_reaches_a_subscriber_with_the_given_values(tmp_path):
    from geometry_msgs.msg import Twist

    from poulbot.tooling.qos import command_qos

    with ros_node("pub_listener") as ros:
        received = []
        ros.node.create_subscription(Twist, "cli/cmd", received.append, command_qos())
        with process([POULBOT, "topic", "pub", "--once", "cli/cmd", "geometry_msgs/msg/Twist",
                      "{linear: {x: 0.25}, angular: {z: -1}}"], tmp_path / "pub.log") as pub:
            ros.spin_until(lambda: received, 60, "the published Twist")
            code = pub.wait(timeout=30)
    assert code == 0, (tmp_path / "pub.log").read_text()
    assert (received[0].linear.x, received[0].angular.z) == (0.25, -1.0) and len(received) == 1
    log = (tmp_path / "pub.log").read_text()
    assert "Waiting for at least 1 matching subscription(s)..." in log
    assert "publishing #1: geometry_msgs.msg.Twist(linear=geometry_msgs.msg.Vector3(x=0.25" in log


def test_pub_feeds_a_project_node_whose_output_echo_prints(tmp_path):
    """tracking/chicks in (two confirmed chicks), tracking/group out of the real group_stats node."""
    chicks = ("{header: auto, chicks: [{status: 1, pose: {pose: {position: {x: 1.0, y: 2.0}}}}, "
              "{status: 1, pose: {pose: {position: {x: 2.0, y: 2.0}}}}, "
              "{status: 0, pose: {pose: {position: {x: 9.0, y: 9.0}}}}]}")
    with process([POULBOT, "run", "poulbot_tracking", "group_stats"], tmp_path / "group_stats.log"), \
         process([POULBOT, "topic", "pub", "--rate", "5", "tracking/chicks", "poulbot_msgs/msg/TrackedChickArray",
                  chicks], tmp_path / "pub.log") as pub:
        echo = poulbot("topic", "echo", "tracking/group", "--once", *SPIN)
        assert echo.returncode == 0, echo.stderr + (tmp_path / "group_stats.log").read_text()
        group = yaml.safe_load(echo.stdout.split("---\n")[0])
        assert group["count"] == 2 and group["centre"] == {"x": 1.5, "y": 2.0, "z": 0.0}
        assert group["header"]["stamp"]["sec"] > 1_700_000_000  # 'auto' stamped it with the current time
        os.killpg(pub.pid, signal.SIGINT)
        assert pub.wait(timeout=10) == 0
    log = (tmp_path / "pub.log").read_text()
    assert "publisher: beginning loop" in log and "Traceback" not in log


def test_pub_times_publishes_that_many_at_the_rate(tmp_path):
    from std_msgs.msg import String

    from poulbot.tooling.qos import state_qos

    with ros_node("times_listener") as ros:
        # The publisher's send times, not our receive times: on a loaded machine our callbacks can run bunched
        # (a clean-clone CI run took five messages within 0.11 s).
        received = []
        ros.node.create_subscription(String, "cli/times",
                                     lambda _m, info: received.append(info["source_timestamp"] * 1e-9), state_qos(100))
        with process([POULBOT, "topic", "pub", "-t", "5", "-r", "10", "-p", "0", "cli/times", "std_msgs/String",
                      "{data: x}"], tmp_path / "pub.log") as pub:
            ros.spin_until(lambda: pub.poll() is not None, 60, "pub --times 5 to finish")
            ros.spin_until(lambda: len(received) >= 5, 5, "five messages")
            ros.executor.spin_once(timeout_sec=0.3)
    log = (tmp_path / "pub.log").read_text()
    assert pub.returncode == 0 and len(received) == 5, log
    span = received[-1] - received[0]
    assert 0.3 <= span <= 1.5, span  # four periods of 0.1 s, give or take a loaded publisher
    assert "publishing #" not in log


def test_a_type_other_than_the_topics_is_refused(peers):
    # One after the other: a Twist subscriber (echo) and a Twist publisher (pub) at the same time would match.
    echo = poulbot("topic", "echo", "cli/counter", "geometry_msgs/msg/Twist", "--once", *SPIN)
    pub, unmatched = poulbot_together(
        ("topic", "pub", "--once", "cli/counter", "geometry_msgs/msg/Twist"),
        ("topic", "pub", "--once", "cli/unheard", "std_msgs/msg/Empty", "--max-wait-time-secs", "1"))
    for result in (echo, pub):
        assert result.returncode == 1
        assert "'/cli/counter' carries std_msgs/msg/String, not geometry_msgs/msg/Twist" in result.stderr
    assert unmatched.returncode == 1 and "fewer than 1 matching subscription(s) on '/cli/unheard'" in unmatched.stderr


def test_pub_refuses_bad_values_types_and_names_before_publishing():
    field, value, unknown, name, empty = poulbot_together(
        ("topic", "pub", "--once", "cli/x", "geometry_msgs/msg/Twist", "{linear: {w: 1}}"),
        ("topic", "pub", "--once", "cli/x", "std_msgs/msg/UInt8", "{data: 300}"),
        ("topic", "pub", "--once", "cli/x", "geometry_msgs/msg/Twistt"),
        ("topic", "pub", "--once", "cli/9x", "std_msgs/msg/Empty"),
        ("topic", "pub", "--once", "cli/x", "std_msgs/msg/Empty", "0"))
    assert field.returncode == 1
    assert "no field 'linear.w'" in field.stderr and "x, y, z" in field.stderr
    assert value.returncode == 1 and "'data'" in value.stderr and "300" in value.stderr
    assert unknown.returncode == 1 and "geometry_msgs/msg/Twistt" in unknown.stderr
    assert name.returncode == 1 and "Invalid topic name" in name.stderr and "'/cli/9x'" in name.stderr
    # A message without fields given a value that is not a mapping (an IndexError before, found by fuzzing).
    assert empty.returncode == 1 and "a YAML mapping of field names, e.g. '{}'" in empty.stderr
    assert "Traceback" not in field.stderr + value.stderr + unknown.stderr + name.stderr + empty.stderr


def test_pub_at_a_rate_stops_cleanly_on_ctrl_c():
    output, code, stderr = read_then_interrupt(("topic", "pub", "cli/forever", "std_msgs/msg/String", "{data: hi}",
                                                "-r", "20"), lambda text: "publishing #3:" in text, 60,
                                               "three publications")
    assert code == 0 and "Traceback" not in stderr, stderr
    assert "std_msgs.msg.String(data='hi')" in output
