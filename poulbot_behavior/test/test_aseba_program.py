"""The robot's own program (poulbot_behavior/aseba/poulbot_thymio2.aesl) compiled by Debian's Aseba tools and run
in Aseba Playground (Enki) on a simulated Thymio II, with the bridge driving it over TCP: the program answers
the bridge's events and streams its own (state, proximity, heartbeat), the wheels follow cmd_vel and the
measured speeds come back, and when the bridge is killed (SIGKILL: it sends no stop) the program's watchdog
stops the wheels.

Why a Thymio and not asebadummynode: Debian's asebadummynode (1.6.99) crashes (SIGSEGV in strlen) on the
description request that every compiler front end sends first (asebahttp, asebamassloader, Studio), so no
program can be compiled for it; Playground's robots are the Thymio II and the e-puck (no marXbot). The program's
core (poulbot.aseba) is target-independent; only its glue file (thymio2.aseba) is the Thymio's. Playground
runs headless with QT_QPA_PLATFORM=offscreen; its robot is reached through asebaswitch, which asebahttp and
the bridge share.

asebahttp compiles with std::locale("en_US.UTF-8"): without that locale every compilation fails with
"locale::facet::_S_create_c_locale name not valid", so the test builds it into a private LOCPATH with
localedef (the `locales` package's sources)."""
from __future__ import annotations

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import time
import urllib.error
import urllib.request
from contextlib import contextmanager
from pathlib import Path

import pytest

from poulbot.robot.aseba_stream import StreamDecoder
from poulbot.robot.aseba_table import load_table
from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph

PACKAGE = Path(__file__).resolve().parents[1]
TABLE = load_table(PACKAGE / "config" / "aseba_table.yaml")
PROGRAM = PACKAGE / "aseba" / "poulbot_thymio2.aesl"
NODE = "thymio-II"
TOOLS = ("asebaplayground", "asebaswitch", "asebahttp", "localedef")
LOCALE_SOURCE = Path("/usr/share/i18n/locales/en_US")


def _missing() -> str | None:
    missing = [tool for tool in TOOLS if shutil.which(tool) is None]
    if missing:
        return f"needs {', '.join(missing)} (Debian: apt-get install aseba locales)"
    if not LOCALE_SOURCE.exists():
        return f"needs {LOCALE_SOURCE} for asebahttp's en_US.UTF-8 compiler locale (Debian: apt-get install locales)"
    return None


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _wait(predicate, timeout_s: float, what: str, log: Path | None = None):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        result = predicate()
        if result:
            return result
        time.sleep(0.05)
    tail = log.read_text(errors="replace")[-2000:] if log and log.exists() else ""
    raise TimeoutError(f"timed out after {timeout_s:g} s waiting for {what}\n{tail}")


@contextmanager
def _tool(args: list[str], log: Path, env: dict):
    with open(log, "wb") as out:
        # SIGPIPE ignored (the shell's trap is kept across exec): Playground writes the program's events to a
        # client that has just gone and, with SIGPIPE at its default, dies of it.
        popen = subprocess.Popen(["sh", "-c", "trap '' PIPE; exec \"$@\"", "sh", *args], stdout=out,
                                 stderr=subprocess.STDOUT, env=env, start_new_session=True)
        try:
            yield popen
        finally:
            if popen.poll() is None:
                os.killpg(popen.pid, signal.SIGTERM)
                try:
                    popen.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    os.killpg(popen.pid, signal.SIGKILL)
                    popen.wait()


def _listening(port: int) -> bool:
    """Whether something listens on TCP `port`, read from /proc/net/tcp: a probe connection would take
    Playground's one client place."""
    rows = Path("/proc/net/tcp").read_text().splitlines()[1:]
    return any(int(r.split()[1].split(":")[1], 16) == port and r.split()[3] == "0A" for r in rows)


class Http:
    """asebahttp's REST interface: a node's description, its variables, program loading."""

    def __init__(self, port: int):
        self.base = f"http://127.0.0.1:{port}/nodes"

    def request(self, path: str = "", data: bytes | None = None, method: str = "GET") -> tuple[int, bytes]:
        request = urllib.request.Request(self.base + path, data=data, method=method)
        try:
            with urllib.request.urlopen(request, timeout=5) as answer:
                return answer.status, answer.read()
        except urllib.error.HTTPError as error:
            return error.code, error.read()
        except OSError:
            return 0, b""

    def described(self) -> bool:
        status, body = self.request(f"/{NODE}")
        return status == 200 and b"namedVariables" in body

    def variable(self, name: str) -> list[int]:
        """Its value; asebahttp answers 404 for a program variable until its first reading after the load."""
        deadline = time.monotonic() + 10.0
        while True:
            status, body = self.request(f"/{NODE}/{name}")
            if status == 200 or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        assert status == 200, (name, status, body)
        return json.loads(body)


def _robot_events(port: int, duration_s: float, timeout_s: float = 30.0) -> list:
    """The events the program streams to a plain ASEBA client over `duration_s`, decoded with the table (retried
    until the switch has the robot)."""
    deadline, problem = time.monotonic() + timeout_s, ""
    while time.monotonic() < deadline:
        events, decoder = [], StreamDecoder(TABLE.frame_rules())
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=5) as sock:
                sock.settimeout(0.1)
                end = time.monotonic() + duration_s
                while time.monotonic() < end:
                    try:
                        data = sock.recv(4096)
                    except socket.timeout:
                        data = None
                    if data == b"":
                        raise ConnectionResetError("closed by Playground")
                    messages = decoder.feed(data) if data else decoder.idle()
                    events += [e for e in (TABLE.decode(m) for m in messages if m.is_user_event) if e is not None]
            if events:
                return events
            problem = "connected, but no event came"
        except OSError as error:
            problem = str(error)
            time.sleep(0.2)
    raise TimeoutError(f"no {duration_s:g} s of the robot's events within {timeout_s:g} s (last: {problem})")


def _last(events: list, name: str):
    matching = [e for e in events if e.name == name]
    assert matching, f"no {name} event among {sorted({e.name for e in events})}"
    return matching[-1].values


@pytest.fixture()
def playground(tmp_path):
    """A Playground world with one Thymio II behind asebaswitch (Playground's robot serves one client well: a
    second is closed, and one that leaves while the program streams can hang it), asebahttp on the switch with
    the program compiled and loaded; yields the switch's port (the robot, for the bridge) and asebahttp."""
    missing = _missing()
    if missing:
        pytest.skip(f"Aseba program test skipped: {missing}")
    locale_dir, runtime = tmp_path / "locale", tmp_path / "runtime"
    runtime.mkdir(mode=0o700)
    locale_dir.mkdir()
    subprocess.run(["localedef", "-i", "en_US", "-f", "UTF-8", str(locale_dir / "en_US.UTF-8")], check=True,
                   capture_output=True, timeout=120)
    robot_port, switch_port, http_port = _free_port(), _free_port(), _free_port()
    world = tmp_path / "arena.playground"
    world.write_text('<!DOCTYPE aseba-playground>\n<aseba-playground>\n<color name="wall" r="0.9" g="0.9" b="0.9"/>\n'
                     '<world w="300" h="300" color="wall"/>\n'
                     f'<robot type="thymio2" x="150" y="150" port="{robot_port}" angle="0" name="T1" '
                     f'nodeId="{TABLE.node_id}"/>\n</aseba-playground>\n')
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", XDG_RUNTIME_DIR=str(runtime), HOME=str(tmp_path),
               LOCPATH=str(locale_dir))
    with _tool(["asebaplayground", str(world)], tmp_path / "playground.log", env):
        _wait(lambda: _listening(robot_port), 60.0, "Playground's robot port", tmp_path / "playground.log")
        with _tool(["asebaswitch", "-p", str(switch_port), f"tcp:127.0.0.1;{robot_port}"],
                   tmp_path / "asebaswitch.log", env), \
                _tool(["asebahttp", "-v", "-p", str(http_port), "-s", str(_free_port()),
                       f"tcp:127.0.0.1;{switch_port}"], tmp_path / "asebahttp.log", env):
            http = Http(http_port)
            _wait(http.described, 60.0, "the Thymio's description in asebahttp", tmp_path / "asebahttp.log")
            _load_program(http, tmp_path / "asebahttp.log")
            assert http.variable("speed_limit") == [TABLE.constants["SPEED_LIMIT_MMPS"]]
            yield switch_port, http


def _load_program(http: Http, log: Path) -> None:
    """PUT the program and see its clock run. asebahttp loads an empty program into a node it has just described,
    at a moment of its own (seconds later, or not at all): that one would replace ours, so ours goes in after it
    was seen, or again if it took our place."""
    for _ in range(3):
        try:
            _wait(lambda: b"Loaded aesl script in-memory buffer" in log.read_bytes(), 10.0, "")
        except TimeoutError:
            pass
        status, body = http.request(f"/{NODE}", PROGRAM.read_bytes(), "PUT")
        assert status == 204, f"the program did not compile or load ({status} {body!r}):\n" \
                              f"{log.read_text(errors='replace')[-2000:]}"
        try:
            ticks = http.variable("ticks")[0]
            _wait(lambda: http.variable("ticks")[0] > ticks + 5, 20.0, "the program's timer")
            return
        except AssertionError:  # (404: the empty program took its place)
            continue
    raise AssertionError(f"the program did not stay loaded:\n{log.read_text(errors='replace')[-2000:]}")


def test_the_program_runs_on_its_own_and_streams_its_events(playground):
    """The program streams by itself: heartbeats counting up, its state and proximity, in the table's ids."""
    events = _robot_events(playground[0], 1.5)
    beats = [e.values["count"] for e in events if e.name == "heartbeat"]
    assert len(beats) >= 3 and beats == sorted(beats) and len(set(beats)) == len(beats), \
        [e.name for e in events]
    assert _last(events, "heartbeat")["speed_limit"] == pytest.approx(TABLE.constants["SPEED_LIMIT_MMPS"] / 1000)
    assert _last(events, "robot_state") == {"behavior": 0.0, "motors_enabled": 0.0, "left": 0.0, "right": 0.0}
    assert all(math.isinf(r) for r in _last(events, "proximity")["ranges"])  # (the Thymio glue gives no ranges)


def test_the_bridge_drives_the_program_in_playground_and_its_watchdog_stops_the_robot(playground, tmp_path):
    from geometry_msgs.msg import Twist
    from poulbot_msgs.msg import LedPattern, Proximity, RobotState
    from std_msgs.msg import ColorRGBA

    from poulbot.tooling.qos import command_qos, state_qos

    robot_port, http = playground
    log = tmp_path / "bridge.log"
    with process(["poulbot", "run", "poulbot_behavior", "robot_bridge", "--ros-args",
                  "-p", f"port_url:=socket://127.0.0.1:{robot_port}", "-p", "cmd_timeout_s:=1.0",
                  "-p", "max_wheel_mps:=0.2"], log) as bridge, ros_node("aseba_program_observer") as ros:
        states, proximity = [], []
        ros.node.create_subscription(RobotState, "poulbot1/state", states.append, state_qos(100))
        ros.node.create_subscription(Proximity, "poulbot1/proximity", proximity.append, state_qos(100))
        cmd = ros.node.create_publisher(Twist, "poulbot1/cmd_vel", command_qos())
        leds = ros.node.create_publisher(LedPattern, "poulbot1/leds", state_qos())

        # The program's events reach the bridge (shipped link_timeout_s 2.0: its heartbeat keeps the link), and
        # its heartbeat says back the speed limit the bridge set.
        ros.spin_until(lambda: states and states[-1].link == RobotState.LINK_CONNECTED and states[-1].behavior
                       == "idle", 60.0, "the link up and the program's state")
        ros.spin_until(lambda: proximity, 20.0, "the program's proximity events")
        ros.spin_until(lambda: "robot speed limit = 0.2 m/s, as set" in log.read_text(), 20.0,
                       "the heartbeat's speed limit")
        leds.publish(LedPattern(pattern_name="imprinting", intensity=1.0, blink_period_s=0.5,
                                colors=[ColorRGBA(r=1.0, g=0.0, b=0.5, a=1.0)] * 72))

        # Closed loop: cmd_vel -> set_speed -> the simulated wheels -> robot_state's measured speeds.
        forward = Twist()
        forward.linear.x = 0.1
        def moving() -> bool:
            cmd.publish(forward)  # (at the spin's pace: the bridge's cmd_timeout_s is 1 s)
            return bool(states) and states[-1].behavior == "remote" and \
                abs(states[-1].linear_velocity_mps - 0.1) < 0.01 and abs(states[-1].angular_velocity_radps) < 0.05
        ros.spin_until(moving, 30.0, "the robot's measured speed at the commanded 0.1 m/s")
        cmd.publish(forward)
        packed = (31 << 10) | 16  # r 1, g 0, b 0.5 in 5 bits
        assert http.variable("ring_colour") == [packed] * 72 and http.variable("ring_blink_ms") == [500] * 3
        cmd.publish(forward)

        # Killed while driving (SIGKILL: no stop from it): the program's watchdog stops the wheels by itself.
        os.killpg(bridge.pid, signal.SIGKILL)
        bridge.wait(timeout=10)
    events = _robot_events(robot_port, TABLE.constants["WATCHDOG_MS"] / 1000.0 + 1.0)
    assert _last(events, "robot_state") == {"behavior": float(TABLE.behaviors.index("stopped")), "motors_enabled": 0.0,
                                            "left": 0.0, "right": 0.0}
    assert _last(events, "heartbeat")["watchdog_stops"] == 1
    assert "stop sent, link closed" not in log.read_text()  # (the stop came from the robot, not from the bridge)


def test_the_program_turns_its_rings_each_way_as_led_patterns_does(playground):
    """set_leds with a rotation: the program turns the ring itself, counter-clockwise (LED index up) for a
    positive speed and clockwise for a negative one, as poulbot.robot.led_patterns.colours_at does."""
    from poulbot.robot.led_patterns import pattern_from_dict

    _, http = playground
    red = 31 << 10
    speed_mrps = 100  # 2.4 LEDs/s: the first moves are seen one by one
    for ring, rotation in ((0, speed_mrps), (1, -speed_mrps)):
        words = [red] + [0] * 23
        status, body = http.request(f"/{NODE}/set_leds/{ring}/0/{rotation}/" + "/".join(map(str, words)))
        assert status in (200, 204), (status, body)

    def lit() -> tuple[int, int] | None:
        shown = http.variable("shown")
        indices = [[i for i in range(24) if shown[ring * 24 + i]] for ring in (0, 1)]
        return (indices[0][0], indices[1][0]) if all(len(i) == 1 for i in indices) and indices[0][0] else None

    first, second = _wait(lit, 20.0, "the rings turning")
    assert 1 <= first <= 6 and (first + second) % 24 in (0, 1, 23)  # mirror images, give or take a tick
    pattern = pattern_from_dict("p", {"leds": [{"ring": 0, "led": 0, "colour": [1, 0, 0]},
                                               {"ring": 1, "led": 0, "colour": [1, 0, 0]}],
                                      "rings": {0: {"rotation": {"speed_rps": 0.1}},
                                                1: {"rotation": {"speed_rps": 0.1, "direction": "clockwise"}}}})
    colours = pattern.colours_at(first / (0.1 * 24) + 1e-6)
    assert colours[first, 0] == 1.0 and colours[24 + (-first) % 24, 0] == 1.0  # the same way round
