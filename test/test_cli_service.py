"""`poulbot service list|type|find|call`, run as the real command against a real behaviour node process and a
std_srvs/Trigger server of this test's, over DDS: the list and types are the graph's; a call prints the request
and the response as ros2 does, and the emergency stop it engages holds the behaviour node's motors; a refusal
(success: false) gives status 1 with the node's reason; unknown types (with a "did you mean"), a missing service
(within --timeout), a service of another type, a bad YAML field and a server that does not answer each give one
clear line and status 1, never a traceback."""
from __future__ import annotations

import os
import threading
import time

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from test.helpers.poulbot_command import SPIN, poulbot, poulbot_together
from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph


class TriggerServers:
    """/cli_service/trigger answers at once; /cli_service/silent takes longer than any --timeout used here."""

    def __init__(self):
        from std_srvs.srv import Trigger

        self.calls = 0
        self._ros = ros_node("cli_service_trigger")
        self.ros = self._ros.__enter__()
        self._release = threading.Event()
        self.ros.node.create_service(Trigger, "/cli_service/trigger", self._answer)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        # The silent one on a node and executor of its own, so that its wait holds no other answer back.
        self._silent = ros_node("cli_service_silent")
        self.silent = self._silent.__enter__()
        self.silent.node.create_service(Trigger, "/cli_service/silent", self._never)
        self._silent_thread = threading.Thread(target=self._spin_silent, daemon=True)
        self._silent_thread.start()

    def _answer(self, request, response):
        self.calls += 1
        response.success, response.message = True, f"triggered {self.calls}"
        return response

    def _never(self, request, response):
        self._release.wait(timeout=30.0)
        response.success, response.message = True, "too late"
        return response

    def _spin(self):
        while not self._stop.is_set():
            self.ros.executor.spin_once(timeout_sec=0.05)

    def _spin_silent(self):
        while not self._stop.is_set():
            self.silent.executor.spin_once(timeout_sec=0.05)

    def close(self):
        self._release.set()
        self._stop.set()
        self._thread.join(timeout=5)
        self._silent_thread.join(timeout=35)
        self._ros.__exit__(None, None, None)
        self._silent.__exit__(None, None, None)


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    """A behaviour node in the root namespace and one in /poulbot2 (a second robot's), and the Trigger servers."""
    logs = tmp_path_factory.mktemp("service_peers")
    servers = TriggerServers()
    behavior = ["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", "-p", "experiment:=leadership_test"]
    try:
        with process(behavior, logs / "behavior.log"), \
             process([*behavior, "-r", "__ns:=/poulbot2", "-p", "robot_id:=poulbot2"], logs / "behavior2.log"):
            from std_srvs.srv import SetBool

            # The nodes are up (their services served) before any listing is taken.
            with ros_node("cli_service_wait") as ros:
                for name in ("/behavior/emergency_stop", "/poulbot2/behavior/emergency_stop"):
                    client = ros.node.create_client(SetBool, name)
                    ros.spin_until(client.service_is_ready, 60.0, f"{name} (logs {logs})")
            yield servers
    finally:
        servers.close()


def _no_traceback(result):
    assert "Traceback" not in result.stderr and "Traceback" not in result.stdout, result.stderr


def test_list_and_type_show_the_graph_services(graph):
    expected = {"/behavior/emergency_stop [std_srvs/srv/SetBool]", "/behavior/pause [std_srvs/srv/SetBool]",
                "/behavior/set_behavior [poulbot_msgs/srv/SetBehavior]",
                "/experiment/start [poulbot_msgs/srv/StartExperiment]", "/cli_service/trigger [std_srvs/srv/Trigger]"}
    deadline = time.monotonic() + 90
    while True:
        # A list is what a new participant discovered before the graph settled; on a loaded machine a peer's
        # endpoints can arrive later than that, so the listings are taken again until they show every one.
        typed, count = poulbot_together(("service", "list", "-t", *SPIN), ("service", "list", "-c", *SPIN))
        assert typed.returncode == count.returncode == 0, typed.stderr + count.stderr
        lines = typed.stdout.splitlines()
        complete = expected <= set(lines) and int(count.stdout) >= len(expected)
        if complete or time.monotonic() > deadline:
            break
    assert complete, f"{typed.stdout}\n{count.stdout}"
    assert lines == sorted(lines) and all(line.count(" [") == 1 for line in lines)
    typed = poulbot("service", "type", "/behavior/set_behavior", *SPIN)
    assert (typed.returncode, typed.stdout) == (0, "poulbot_msgs/srv/SetBehavior\n"), typed.stderr
    wanted = {"/behavior/emergency_stop", "/behavior/pause", "/poulbot2/behavior/emergency_stop"}
    deadline = time.monotonic() + 90
    while True:  # as the listings above
        found = poulbot("service", "find", "std_srvs/srv/SetBool", *SPIN)
        assert found.returncode == 0, found.stderr
        if wanted <= set(found.stdout.split()) or time.monotonic() > deadline:
            break
    assert wanted <= set(found.stdout.split()), found.stdout
    assert "/cli_service/trigger" not in found.stdout and "/behavior/set_behavior" not in found.stdout


def test_call_engages_and_releases_the_emergency_stop(graph):
    from poulbot_msgs.msg import BehaviorStatus, ExperimentEvent

    from poulbot.tooling.qos import event_qos, state_qos

    with ros_node("cli_service_watcher") as ros:
        statuses, events = [], []
        ros.node.create_subscription(BehaviorStatus, "behavior/status", statuses.append, state_qos(depth=100))
        ros.node.create_subscription(ExperimentEvent, "experiment/events", events.append, event_qos())
        result = poulbot("service", "call", "/behavior/emergency_stop", "std_srvs/srv/SetBool", "{data: true}",
                         "--timeout", "30")
        assert result.returncode == 0, result.stderr
        assert ("requester: making request: std_srvs.srv.SetBool_Request(data=True)\n\nresponse:\n"
                "std_srvs.srv.SetBool_Response(success=True, message='emergency stop engaged: motors held')\n"
                in result.stdout), result.stdout
        ros.spin_until(lambda: statuses and statuses[-1].safety_stop and statuses[-1].safety_reason ==
                       "emergency stop", 10.0, "the status's emergency stop")
        ros.spin_until(lambda: any(e.type == e.TYPE_SAFETY_STOP and "engaged" in e.description for e in events),
                       10.0, "the safety_stop event")
        # The short type name, as ros2 also takes it.
        result = poulbot("service", "call", "behavior/emergency_stop", "std_srvs/SetBool", "{data: false}",
                         "--timeout", "30")
        assert result.returncode == 0 and "message='emergency stop released'" in result.stdout, result.stderr
        ros.spin_until(lambda: statuses and statuses[-1].safety_reason != "emergency stop", 10.0, "the release")


def test_a_refused_request_gives_status_1_with_the_node_reason(graph):
    result = poulbot("service", "call", "/behavior/set_behavior", "poulbot_msgs/srv/SetBehavior",
                     "{behavior: dance}", "--timeout", "30")
    assert result.returncode == 1, result.stdout + result.stderr
    assert "success=False" in result.stdout and "unknown behaviour 'dance'" in result.stdout
    _no_traceback(result)


def test_a_std_srvs_trigger_is_called_with_no_values(graph):
    before = graph.calls
    result = poulbot("service", "call", "/cli_service/trigger", "std_srvs/srv/Trigger", "--timeout", "30")
    assert result.returncode == 0, result.stderr
    assert "requester: making request: std_srvs.srv.Trigger_Request()" in result.stdout
    assert f"std_srvs.srv.Trigger_Response(success=True, message='triggered {before + 1}')" in result.stdout
    assert graph.calls == before + 1  # one request, one answer


@pytest.mark.parametrize("args, expected", [
    (("/behavior/emergency_stop", "std_srvs/srv/SetBol", "{data: true}"),
     "unknown type 'std_srvs/srv/SetBol': package 'std_srvs' has no srv named 'SetBol' (see `poulbot interface "
     "package std_srvs`); did you mean std_srvs/srv/SetBool?"),
    (("/behavior/set_behavior", "poulbot_msgs/srv/SetBehaviour"), "did you mean poulbot_msgs/srv/SetBehavior?"),
    (("/behavior/emergency_stop", "std_msgs/msg/Bool"), "'std_msgs/msg/Bool' is a msg type name, not a service"),
    (("/behavior/emergency_stop", "std_srvs/srv/SetBool", "{dat: true}"),
     "std_srvs/srv/SetBool_Request has no field 'dat'; its fields: data"),
    (("/behavior/emergency_stop", "std_srvs/srv/SetBool", "{data: 1}"),
     "field 'data' is a bool (true or false): got 1"),
    (("/behavior/emergency_stop", "std_srvs/srv/SetBool", "[data"), "the values are not valid YAML"),
    (("/tracking/correct", "poulbot_msgs/srv/CorrectTrack", "{action: 300}"), "field 'action' (uint8) cannot take 300"),
    (("/behavior/emergency stop", "std_srvs/srv/SetBool"), "Invalid service name"),
], ids=["type-typo", "type-british", "message-type", "field", "field-type", "yaml", "range", "name"])
def test_bad_arguments_give_one_clear_line(args, expected):
    result = poulbot("service", "call", *args, "--timeout", "30")
    assert result.returncode == 1, result.stdout
    assert expected in result.stderr and result.stderr.startswith("poulbot service call: "), result.stderr
    assert result.stderr.count("\n") <= 6  # one message (a YAML error quotes the text), no traceback
    _no_traceback(result)


def test_a_missing_or_mistyped_or_silent_service_is_named(graph):
    poulbot("service", "type", "/behavior/emergency_stop", *SPIN)  # the graph is discovered by now
    started = time.monotonic()
    missing = poulbot("service", "call", "/behavior/emergncy_stop", "std_srvs/srv/SetBool", "{data: true}",
                      "--timeout", "3")
    assert missing.returncode == 1
    assert ("no service '/behavior/emergncy_stop' within 3 s (did you mean /behavior/emergency_stop or "
            "/poulbot2/behavior/emergency_stop?); see `poulbot service list`" in missing.stderr), missing.stderr
    assert time.monotonic() - started < 30  # it gave up, after its timeout
    mistyped = poulbot("service", "call", "/behavior/pause", "std_srvs/srv/Trigger", "--timeout", "30")
    assert mistyped.returncode == 1
    assert ("service '/behavior/pause' is a std_srvs/srv/SetBool, not a std_srvs/srv/Trigger" in
            mistyped.stderr), mistyped.stderr
    silent = poulbot("service", "call", "/cli_service/silent", "std_srvs/srv/Trigger", "--timeout", "8")
    assert silent.returncode == 1 and "requester: making request" in silent.stdout, silent.stdout + silent.stderr
    assert "service '/cli_service/silent' did not answer within --timeout 8 s" in silent.stderr, silent.stderr
    for result in (missing, mistyped, silent):
        _no_traceback(result)
    unknown = poulbot("service", "type", "/no/such/service", "--spin-time", "2")
    assert unknown.returncode == 1 and "no service '/no/such/service' within 2 s" in unknown.stderr


def test_the_launch_key_engages_every_behaviour_node_of_the_graph(graph):
    """`poulbot launch`'s e key, without the terminal: the stopper finds both behaviour nodes, engages both and
    says which answered."""
    from poulbot.tooling.cli_service import EmergencyStopper

    lines: list[str] = []
    stopper = EmergencyStopper(lines.append).start()
    try:
        names = {"/behavior/emergency_stop", "/poulbot2/behavior/emergency_stop"}
        deadline = time.monotonic() + 60
        while not (names <= set(stopper.clients) and all(stopper.clients[n].service_is_ready() for n in names)):
            assert time.monotonic() < deadline, f"found {sorted(stopper.clients)}"
            time.sleep(0.05)
        stopper.press()
        deadline = time.monotonic() + 30
        while sum("engaged after" in line for line in lines) < 2:
            assert time.monotonic() < deadline, lines
            time.sleep(0.05)
        assert "Releasing is not offered here: it needs the token" in lines[0]
        for name in names:
            assert any(line.startswith(f"emergency stop: {name} engaged after ") and
                       line.endswith("'emergency stop engaged: motors held'") for line in lines), lines
    finally:
        stopper.close()
    assert not stopper._thread.is_alive()
    for name in names:  # released from the terminal, as the local operator would
        result = poulbot("service", "call", name, "std_srvs/srv/SetBool", "{data: false}", "--timeout", "30")
        assert result.returncode == 0 and "released" in result.stdout, result.stderr


# ------------------------------------------------------------------------------------------------- fuzzing

# The full run (POULBOT_FUZZ_EXAMPLES=10000) takes minutes on a loaded machine: the test timeout follows the count.
FUZZ_TIMEOUT_S = max(300.0, 0.1 * int(os.environ.get("POULBOT_FUZZ_EXAMPLES", "200")))
SERVICE_TYPES = ["std_srvs/srv/SetBool", "std_srvs/srv/Trigger", "poulbot_msgs/srv/SetBehavior",
                 "poulbot_msgs/srv/CorrectTrack", "poulbot_msgs/srv/StartExperiment"]
yaml_values = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
                           lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=10), inner,
                                                                                         max_size=4), max_leaves=8)


@pytest.mark.fuzz
@pytest.mark.timeout(FUZZ_TIMEOUT_S)
@given(type_name=st.one_of(st.text(max_size=40), st.sampled_from(SERVICE_TYPES).map(lambda t: t.swapcase()),
                           st.sampled_from(SERVICE_TYPES).map(lambda t: t[:-1])))
def test_fuzz_service_type_names_resolve_or_are_refused_clearly(type_name):
    from poulbot.tooling.cli_service import service_class
    from poulbot.tooling.message_yaml import MessageYamlError

    try:
        srv = service_class(type_name)
    except MessageYamlError as error:
        assert str(error)
        return
    assert hasattr(srv, "Request") and hasattr(srv, "Response")


@pytest.mark.fuzz
@pytest.mark.timeout(FUZZ_TIMEOUT_S)
@given(type_name=st.sampled_from(SERVICE_TYPES),
       values=st.one_of(st.text(max_size=60), yaml_values.map(lambda v: yaml.safe_dump(v)),
                        st.dictionaries(st.sampled_from(["data", "behavior", "robot_id", "action", "track_id",
                                                         "position", "from_time", "parameters", "trials", "x"]),
                                        yaml_values, max_size=4).map(lambda v: yaml.safe_dump(v))))
def test_fuzz_request_values_fill_a_request_or_are_refused_clearly(type_name, values):
    from poulbot.tooling.cli_service import request_from_yaml, service_class
    from poulbot.tooling.message_yaml import MessageYamlError

    srv = service_class(type_name)
    try:
        request = request_from_yaml(srv, values)
    except MessageYamlError as error:
        assert str(error)
        return
    assert isinstance(request, srv.Request)
