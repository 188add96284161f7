"""`poulbot topic bw|delay|find` against real publishers in other processes (the project's test peer and
`poulbot topic pub`), and what every verb owes a shell: a closed pipe (`| head -1`) ends it quietly, and Tab
completion (`poulbot completion bash`) knows the verbs and options."""
from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from test.helpers.poulbot_command import POULBOT, poulbot
from test.helpers.ros_testing import ROOT, process
from test.test_cli_topic import Streaming

pytestmark = pytest.mark.graph

IMAGE_TOPIC = "/cli_statistics/image"
STAMPED_TOPIC = "/cli_statistics/pose"
SPIN = ("--spin-time", "60")


@pytest.fixture(scope="module")
def publishers(tmp_path_factory):
    """The test peer's 600-byte images at 20 Hz, and `poulbot topic pub` stamping PoseStamped headers 'auto'."""
    logs = tmp_path_factory.mktemp("publishers")
    with process([sys.executable, "-m", "test.helpers.cli_peer", "--topic", IMAGE_TOPIC, "--type", "image",
                  "--rate", "20", "--node-name", "statistics_images"], logs / "images.log", cwd=ROOT), \
            process([POULBOT, "topic", "pub", STAMPED_TOPIC, "geometry_msgs/msg/PoseStamped", "{header: auto}",
                     "-r", "20", "-p", "0"], logs / "pose.log"):
        yield logs


def image_sizes_bytes() -> tuple[int, int]:
    """The serialised size of the peer's images: the frame_id 'frame N' grows with N's digits."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Image

    def size(frame_id: str) -> int:
        image = Image(height=2, width=300, encoding="mono8", step=300, data=bytes(range(256)) * 2 + bytes(88))
        image.header.frame_id = frame_id
        return len(serialize_message(image))

    return size("frame 1"), size("frame 999999")


def kilobytes(text: str) -> float:
    value, unit = text.split()
    return float(value) * {"B": 1e-3, "KB": 1.0, "MB": 1e3}[unit]


def test_bw_prints_the_bytes_per_second_and_the_serialised_sizes(publishers):
    bw = Streaming("topic", "bw", IMAGE_TOPIC, *SPIN)
    output = bw.read_until(lambda text: "Message size mean" in text, 120, "bandwidth report")
    code, stderr = bw.interrupt()
    assert code == 0, stderr
    assert output.startswith(f"Subscribed to [{IMAGE_TOPIC}]\n")
    report = re.search(r"^(\S+ \S?B)/s from (\d+) messages\n\tMessage size mean: (\S+ \S?B) min: (\S+ \S?B) "
                       r"max: (\S+ \S?B)$", output, re.MULTILINE)
    assert report, output
    smallest, largest = (size / 1000 for size in image_sizes_bytes())
    for size in report.groups()[2:]:
        assert smallest - 0.01 <= kilobytes(size) <= largest + 0.01, output  # ros2's rounding: 10 bytes
    messages = int(report.group(2))
    # Bytes per second: so many messages of that size over the time since the first one (at most a report's
    # second of waiting per message received, at least one message's worth).
    assert messages >= 1 and kilobytes(report.group(1)) >= smallest * 0.5, output


def test_delay_is_the_arrival_time_minus_the_header_stamp(publishers):
    delay = Streaming("topic", "delay", STAMPED_TOPIC, *SPIN)
    output = delay.read_until(lambda text: "average delay" in text, 120, "delay report")
    code, stderr = delay.interrupt()
    assert code == 0, stderr
    report = re.search(r"^average delay: (-?[\d.]+)\n\tmin: (-?[\d.]+)s max: (-?[\d.]+)s std dev: [\d.]+s "
                       r"window: (\d+)$", output, re.MULTILINE)
    assert report, output
    mean, smallest, largest = (float(v) for v in report.groups()[:3])
    # Stamps of this machine's clock, read in seconds: a delay of ns, or of another clock, is off by 1e9.
    assert -0.05 <= smallest <= mean <= largest < 30, output


def test_delay_of_a_type_without_header_says_so(publishers, tmp_path):
    with process([sys.executable, "-m", "test.helpers.cli_peer", "--topic", "/cli_statistics/text", "--rate", "20",
                  "--node-name", "statistics_text"], tmp_path / "text.log", cwd=ROOT):
        ran = poulbot("topic", "delay", "/cli_statistics/text", *SPIN, timeout=120)
    assert ran.returncode == 1 and "String messages have no header" in ran.stderr, ran.stderr


def test_find_lists_the_topics_of_a_type(publishers):
    found = poulbot("topic", "find", "sensor_msgs/msg/Image")
    assert found.returncode == 0 and IMAGE_TOPIC in found.stdout.split(), found.stdout + found.stderr
    short = poulbot("topic", "find", "geometry_msgs/PoseStamped")  # package/Name, as ros2 accepts
    assert STAMPED_TOPIC in short.stdout.split()
    count = poulbot("topic", "find", "sensor_msgs/msg/Image", "-c")
    assert int(count.stdout) == len(found.stdout.split())
    none = poulbot("topic", "find", "std_msgs/msg/Float64MultiArray")
    assert none.returncode == 0 and none.stdout == ""


@pytest.mark.parametrize("verb", [("topic", "list"), ("node", "list"), ("interface", "list"), ("--help",)])
def test_a_closed_pipe_ends_any_verb_quietly(publishers, verb):
    """The reader is gone before the command writes (`| head -1` that already exited): status 0, nothing on
    stderr (no 'Broken pipe', no traceback)."""
    read, write = os.pipe()
    os.close(read)
    try:
        ran = subprocess.run([POULBOT, *verb], stdout=write, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write)
    assert ran.returncode == 0 and ran.stderr == "", ran.stderr


def complete(line: str, tmp_path) -> list[str]:
    """What Tab offers after `line`, through argcomplete's protocol as the shell code of `poulbot completion
    bash` drives it."""
    answer = tmp_path / "completion.txt"
    env = dict(os.environ, _ARGCOMPLETE="1", COMP_LINE=line, COMP_POINT=str(len(line)), _ARGCOMPLETE_IFS="\n",
               _ARGCOMPLETE_STDOUT_FILENAME=str(answer))
    ran = subprocess.run([POULBOT], env=env, capture_output=True, text=True, timeout=60)
    assert ran.returncode == 0, ran.stderr
    return answer.read_text().split()


def test_shell_completion(tmp_path):
    script = poulbot("completion", "bash")
    assert script.returncode == 0 and "complete " in script.stdout and "poulbot" in script.stdout
    assert complete("poulbot no", tmp_path) == ["node"]
    assert complete("poulbot node l", tmp_path) == ["list"]
    assert complete("poulbot node list --no-d", tmp_path) == ["--no-daemon"]
    verbs = [word for word in complete("poulbot topic ", tmp_path) if not word.startswith("-")]  # and -h, --help
    assert sorted(verbs) == ["bw", "delay", "echo", "find", "hz", "info", "list", "pub"]
    assert "--simulate-series" in complete("poulbot analyze --sim", tmp_path)  # a verb built only when chosen
