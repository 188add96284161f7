"""The README's shell examples run as written. Every line of each ```bash block of README.md that starts a node
or runs `poulbot` is run, in the block's order, in a scratch folder that sees the repository's folders (so the
README's relative paths work) with HOME there too:
- a node (`poulbot run PKG EXECUTABLE`) must join the graph and stop cleanly on Ctrl-C (status 0, no traceback);
- a command that runs until Ctrl-C (topic echo/hz, topic pub -r, bag record) must print what it is for, then stop
  cleanly on Ctrl-C;
- any other command must end with status 0.
The lines not run are in EXCLUDED with the reason; a line that is neither run nor excluded fails the test, so a
new example is run from the day it is added. The graph commands (`poulbot topic|node|param|service ...`) run
against the nodes they name, started first."""
from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from test.helpers.poulbot_command import POULBOT
from test.helpers.ros_testing import ROOT

pytestmark = pytest.mark.graph

# POULBOT_README: another copy of the README to check (e.g. with a fix proposed for it).
README = Path(os.environ.get("POULBOT_README", ROOT / "README.md"))
# (pattern matched at the start of a command line, why it is not run here)
EXCLUDED = [
    (r"make ", "long: `make demo` and `make test` are the whole demo and test suite"),
    (r"source ", "the test runs inside env.sh's environment already"),
    (r"export ", "a multi-computer DDS set-up (ROS_DOMAIN_ID 42, SUBNET) that a test must not join"),
    (r"python test/bench/", "benchmarks: `make test` runs them with --smoke (tools/run_bench.sh)"),
    (r"pip install |colcon build |ros2 run ", "a lab PC with ROS 2 from apt, not this platform"),
    (r"poulbot launch experiments/demo\.launch\.yaml", "long: the demo experiment (`make demo` runs it); one line is a "
                                                       "synopsis ([--duration S])"),
    (r"poulbot (track|bag \w+) (-a -o )?runs/trial_03", "needs the user's recording runs/trial_03 (test_bag_* record "
                                                       "and replay bags)"),
    (r"poulbot track (video\.mp4|frames/)", "needs the user's footage"),
    (r"poulbot calibrate --images boards/", "needs the user's board photos and surveyed points"),
    (r"poulbot analyze (recordings/|series2|new_series)", "needs the user's recordings"),
    (r"poulbot run poulbot_behavior robot_bridge .*rfcomm", "needs the robot's Bluetooth serial port"),
    (r"poulbot run \S+ \S+ .*:=/path/to/", "a placeholder path"),
    (r"poulbot calibrate --simulate ", "long: renders and calibrates a simulated session (test_calibration runs it)"),
    (r"poulbot run poulbot_vision detector .*calibration_file:=calibration\.yaml", "needs the calibration.yaml of "
     "the line before (not run: long)"),
    (r"poulbot analyze --simulate-series ", "long: simulates three series of 20 chicks (test_analyze_cli runs it)"),
]
# Commands that run until Ctrl-C, and what they print once working.
RUNS_UNTIL_INTERRUPTED = [
    (r"poulbot topic echo ", r"^\s*[xyz]: "),
    (r"poulbot topic hz ", r"average rate: "),
    (r"poulbot topic pub (?!.*(--once|-1\b|--times|-t\b))", r"publishing #1"),
]
START_TIMEOUT_S = 120.0  # a node's start on a loaded machine (imports, MuJoCo, discovery)


@dataclass
class Command:
    line_number: int
    text: str  # as in the README, trailing comment included (bash reads it as one)

    @property
    def words(self) -> list[str]:
        return shlex.split(self.text, comments=True)


def bash_blocks() -> list[list[Command]]:
    """Each ```bash block's command lines (continuation lines joined), with their README line numbers."""
    blocks: list[list[Command]] = []
    current: list[Command] | None = None
    pending, first = "", 0
    for number, line in enumerate(README.read_text().splitlines(), start=1):
        if current is None:
            current = [] if line.strip() == "```bash" else None
            continue
        if line.strip() == "```":
            blocks.append(current)
            current = None
            continue
        first = first if pending else number
        continued = line.rstrip().endswith("\\")
        pending += line.rstrip().removesuffix("\\") + (" " if continued else "")
        if not continued:
            if pending.strip() and not pending.lstrip().startswith("#"):
                current.append(Command(first, " ".join(pending.split(" ")).strip()))
            pending = ""
    return blocks


def exclusion(command: Command) -> str | None:
    for pattern, reason in EXCLUDED:
        if re.match(pattern, command.text):
            return reason
    return None


def is_run(command: Command) -> bool:
    """What the README promises works: nodes and `poulbot` commands, and the shell set-up they need."""
    return command.words[0] in ("poulbot", "openssl") and exclusion(command) is None


# ---------------------------------------------------------------------------------------------------- running

@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """A scratch folder with the repository's folders linked in (relative paths work, outputs stay here), HOME
    in it, and the graph daemon stopped at the end."""
    work = tmp_path_factory.mktemp("readme")
    for entry in ROOT.iterdir():
        if entry.is_dir() and not entry.name.startswith(".") and entry.name not in ("build", "install", "log"):
            (work / entry.name).symlink_to(entry)
    (work / "home").mkdir()
    env = dict(os.environ, HOME=str(work / "home"), PYTHONUNBUFFERED="1")
    yield work, env
    subprocess.run([POULBOT, "daemon", "stop"], capture_output=True, timeout=60, env=env)


class Background:
    """A command started in its own process group, its output collected in a file."""

    def __init__(self, command: Command, workspace):
        work, env = workspace
        self.command = command
        self.log = work / f"line{command.line_number}.log"
        with open(self.log, "wb") as log:
            self.popen = subprocess.Popen(["bash", "-c", f"exec {command.text}"], cwd=work, env=env, stdout=log,
                                          stderr=subprocess.STDOUT, start_new_session=True)

    def output(self) -> str:
        return self.log.read_text(errors="replace")

    def wait_until(self, predicate, what: str, timeout_s: float = START_TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            assert self.popen.poll() is None, (f"README line {self.command.line_number} exited "
                                               f"({self.popen.returncode}) before {what}:\n{self.output()}")
            assert time.monotonic() < deadline, f"README line {self.command.line_number}: no {what}:\n{self.output()}"
            time.sleep(0.2)

    def interrupt(self) -> None:
        """Ctrl-C: status 0 and no traceback."""
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, signal.SIGINT)
        try:
            code = self.popen.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(self.popen.pid, signal.SIGKILL)
            self.popen.wait()
            raise AssertionError(f"README line {self.command.line_number} did not stop on Ctrl-C:\n{self.output()}")
        assert code == 0 and "Traceback" not in self.output(), \
            f"README line {self.command.line_number} stopped with {code}:\n{self.output()}"


def node_names(workspace) -> list[str]:
    work, env = workspace
    ran = subprocess.run([POULBOT, "node", "list"], cwd=work, env=env, capture_output=True, text=True, timeout=120)
    return ran.stdout.split()


def start(command: Command, workspace) -> Background:
    """A node joined the graph, or a long-running command printing what it is for."""
    started = Background(command, workspace)
    words = command.words
    if words[:2] == ["poulbot", "run"]:
        node = "/" + words[3]
        started.wait_until(lambda: node in node_names(workspace), f"node {node} in `poulbot node list`")
        return started
    for pattern, working in RUNS_UNTIL_INTERRUPTED:
        if re.match(pattern, command.text):
            started.wait_until(lambda: re.search(working, started.output(), re.MULTILINE), f"output /{working}/")
            return started
    raise AssertionError(f"README line {command.line_number}: {command.text!r} is not a long-running command")


def runs_in_background(command: Command) -> bool:
    return command.words[:2] == ["poulbot", "run"] or any(re.match(p, command.text) for p, _ in RUNS_UNTIL_INTERRUPTED)


def run_once(command: Command, workspace) -> None:
    work, env = workspace
    ran = subprocess.run(["bash", "-c", command.text], cwd=work, env=env, capture_output=True, text=True,
                         timeout=300)
    answered = ran.returncode == 0
    if command.text.startswith("poulbot service call "):
        # A service may answer success: false (status 1, as ros2's): it answered, which is what is shown.
        answered = ran.returncode in (0, 1) and "response:" in ran.stdout
    assert answered, (f"README line {command.line_number}: {command.text!r} exited {ran.returncode}:\n"
                      f"{ran.stdout}\n{ran.stderr}")


def run_block(block: list[Command], workspace) -> None:
    """Run the block's lines in order: nodes and long-running commands stay up until the block ends."""
    background = []
    try:
        for command in block:
            if not is_run(command):
                continue
            if runs_in_background(command):
                background.append(start(command, workspace))
            else:
                run_once(command, workspace)
    finally:
        for started in reversed(background):
            started.interrupt()


# -------------------------------------------------------------------------------------------------- the tests

BLOCKS = bash_blocks()
# The graph the README's `poulbot topic|node|param|service` examples talk about, started before them.
GRAPH = [
    "poulbot run poulbot_sim mujoco_sim --ros-args -p scenario:=group_test",
    "poulbot run poulbot_sim ground_truth_perception --ros-args -p publish_chicks:=false -p use_sim_time:=true",
    "poulbot run poulbot_tracking tracker --ros-args -p use_sim_time:=true",
    "poulbot run poulbot_behavior behavior --ros-args -p use_sim_time:=true",
]


def needs_graph(block: list[Command]) -> bool:
    return any(re.match(r"poulbot (topic|node|param|service) ", c.text) for c in block)


def test_every_command_line_is_run_or_excluded_with_a_reason():
    lines = [c for block in BLOCKS for c in block]
    unknown = [c for c in lines if not is_run(c) and exclusion(c) is None]
    assert not unknown, f"README lines neither run nor excluded: {[(c.line_number, c.text) for c in unknown]}"
    stale = [pattern for pattern, _ in EXCLUDED if not any(re.match(pattern, c.text) for c in lines)]
    assert not stale, f"exclusions that match no README line any more: {stale}"
    assert sum(is_run(c) for c in lines) >= 20  # the examples are run, not all excluded


@pytest.mark.parametrize("block", [b for b in BLOCKS if any(is_run(c) for c in b)],
                         ids=lambda block: f"line{block[0].line_number}")
def test_readme_block_runs_as_written(block, workspace):
    graph = [Command(-index, text) for index, text in enumerate(GRAPH, 1)] if needs_graph(block) else []
    run_block(graph + block, workspace)
