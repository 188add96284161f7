"""Launch-file parsing and checking, inline parameters and the --ros-args of a node."""
import textwrap
from pathlib import Path

import pytest
import yaml

from poulbot.tooling.launch_file import (
    LaunchFileError,
    NodeSpec,
    load_launch_file,
    write_inline_parameters,
)


def _write(folder: Path, text: str, name: str = "demo.launch.yaml") -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture
def params_file(tmp_path):
    path = tmp_path / "arena_sim.yaml"
    path.write_text("arena_sim:\n  ros__parameters:\n    rate_hz: 10.0\n")
    return path


def test_full_launch_file_is_parsed(tmp_path, params_file):
    path = _write(tmp_path, f"""
        launch:
          name: trial
          duration_s: 12.5
          output_dir: out
          stop_timeout_s: 2
        nodes:
          - name: arena_sim
            package: demo_sim  # not installed: the names of its parameters are not checked here
            executable: arena_sim
            parameters:
              - {params_file}
              - {{rate_hz: 20.0, robots: [poulbot1]}}
            remappings: {{cmd_vel: poulbot1/cmd_vel}}
            arguments: [--verbose, 3]
            env: {{MUJOCO_GL: egl, LEVEL: 2}}
            on_exit: restart
            max_restarts: 5
            restart_delay_s: 0.5
          - name: bridge
            package: poulbot_behavior
            executable: robot_bridge
            namespace: /poulbot1/
            remappings: [[state, robot_state], [leds, leds_out]]
            on_exit: ignore
    """)
    launch = load_launch_file(path)
    assert launch.name == "trial"
    assert launch.duration_s == 12.5 and launch.output_dir == "out" and launch.stop_timeout_s == 2.0
    sim, bridge = launch.nodes
    assert sim.parameters == [str(params_file), {"rate_hz": 20.0, "robots": ["poulbot1"]}]
    assert sim.remappings == [("cmd_vel", "poulbot1/cmd_vel")]
    assert sim.arguments == ["--verbose", "3"]
    assert sim.env == {"MUJOCO_GL": "egl", "LEVEL": "2"}
    assert (sim.on_exit, sim.max_restarts, sim.restart_delay_s) == ("restart", 5, 0.5)
    assert bridge.fully_qualified_name == "/poulbot1/bridge"
    assert bridge.remappings == [("state", "robot_state"), ("leds", "leds_out")]
    assert bridge.on_exit == "ignore"
    assert set(launch.processes()) == {"arena_sim", "poulbot1/bridge"}


def test_defaults_and_name_from_the_file_stem(tmp_path):
    launch = load_launch_file(_write(tmp_path, """
        nodes:
          - {name: talker, package: demo_nodes_py, executable: talker}
    """, name="night_run.launch.yaml"))
    assert launch.name == "night_run"
    assert (launch.duration_s, launch.output_dir, launch.stop_timeout_s) == (0.0, "runs", 4.0)
    (node,) = launch.nodes
    assert (node.namespace, node.on_exit, node.max_restarts) == ("", "shutdown", 3)
    assert node.parameters == [] and node.remappings == [] and node.fully_qualified_name == "/talker"


def test_plugin_nodes_sharing_a_process_are_grouped(tmp_path):
    launch = load_launch_file(_write(tmp_path, """
        nodes:
          - {name: camera, package: poulbot_vision, process: vision, plugin: "poulbot_vision.camera_node:CameraNode"}
          - {name: detector, package: poulbot_vision, process: vision, plugin: "poulbot_vision.det:Detector"}
          - {name: tracker, package: poulbot_tracking, executable: tracker}
    """))
    groups = launch.processes()
    assert [n.name for n in groups["vision"]] == ["camera", "detector"]
    assert [n.name for n in groups["tracker"]] == ["tracker"]


# --- malformed files: each raises LaunchFileError naming the problem -------------------------------------

MALFORMED = {
    "no nodes key": ("launch: {name: x}\n", "non-empty 'nodes' list"),
    "empty nodes": ("nodes: []\n", "non-empty 'nodes' list"),
    "nodes not a list": ("nodes: {name: a}\n", "non-empty 'nodes' list"),
    "not a mapping": ("- just\n- a list\n", "non-empty 'nodes' list"),
    "unknown node key": ("nodes:\n  - {name: a, package: p, executable: e, paramters: []}\n", "paramters"),
    "unknown launch key": ("launch: {duration: 3}\nnodes:\n  - {name: a, package: p, executable: e}\n",
                           "duration"),
    "bad on_exit": ("nodes:\n  - {name: a, package: p, executable: e, on_exit: explode}\n", "explode"),
    "missing name": ("nodes:\n  - {package: p, executable: e}\n", "'name' is required"),
    "missing package": ("nodes:\n  - {name: a, executable: e}\n", "'package' is required"),
    "missing executable": ("nodes:\n  - {name: a, package: p}\n", "give 'executable'"),
    "node not a mapping": ("nodes:\n  - talker\n", "each node must be a mapping"),
    "plugin without colon": ("nodes:\n  - {name: a, package: p, plugin: mod.Class}\n", "module:NodeClass"),
    "process without plugin": ("nodes:\n  - {name: a, package: p, executable: e, process: vision}\n",
                               "needs 'plugin"),
    "negative max_restarts": ("nodes:\n  - {name: a, package: p, executable: e, max_restarts: -1}\n",
                              "max_restarts"),
    "parameters not a list": ("nodes:\n  - {name: a, package: p, executable: e, parameters: {x: 1}}\n",
                              "parameters must be a list"),
    "bad remappings": ("nodes:\n  - {name: a, package: p, executable: e, remappings: [x]}\n", "remappings"),
    "restart in shared process": (
        "nodes:\n"
        "  - {name: a, package: p, process: vision, plugin: 'm:A', on_exit: restart}\n"
        "  - {name: b, package: p, process: vision, plugin: 'm:B'}\n",
        "on_exit: restart is not supported"),
    "invalid yaml": ("nodes: [unclosed\n", "not valid YAML"),
}


@pytest.mark.parametrize("text,fragment", MALFORMED.values(), ids=MALFORMED.keys())
def test_malformed_launch_files_are_refused(tmp_path, text, fragment):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(LaunchFileError) as caught:
        load_launch_file(path)
    message = str(caught.value)
    assert fragment in message
    assert str(path) in message  # the message names the file


def test_entry_index_is_named(tmp_path):
    path = _write(tmp_path, """
        nodes:
          - {name: a, package: p, executable: e}
          - {name: b, package: p, executable: e, on_exit: never}
    """)
    with pytest.raises(LaunchFileError, match=r"nodes\[1\].*on_exit 'never' is not one of shutdown, restart, "
                                              r"ignore"):
        load_launch_file(path)


def test_unknown_key_message_lists_the_known_keys(tmp_path):
    path = _write(tmp_path, "nodes:\n  - {name: a, package: p, executable: e, remap: {}}\n", "bad.launch.yaml")
    with pytest.raises(LaunchFileError, match=r"bad\.launch\.yaml:2: nodes\[0\]: unknown key 'remap' \(did you mean "
                                              r"'remappings'\?\); known: name, package, .*remappings"):
        load_launch_file(path)


def test_missing_launch_file(tmp_path):
    with pytest.raises(LaunchFileError, match="no such launch file"):
        load_launch_file(tmp_path / "absent.yaml")


def test_missing_params_file_is_named(tmp_path):
    missing = tmp_path / "config" / "nothing_here.yaml"
    path = _write(tmp_path, f"nodes:\n  - {{name: a, package: p, executable: e, parameters: [{missing}]}}\n")
    with pytest.raises(LaunchFileError, match=f"params file {missing} does not exist"):
        load_launch_file(path)


def test_duplicate_node_names_are_refused_after_namespace_normalisation(tmp_path):
    path = _write(tmp_path, """
        nodes:
          - {name: bridge, package: p, executable: e, namespace: poulbot1}
          - {name: bridge, package: p, executable: e, namespace: /poulbot1/}
    """)
    with pytest.raises(LaunchFileError, match=r"unique, repeated: \['/poulbot1/bridge'\]"):
        load_launch_file(path)


def test_duplicate_names_without_namespace(tmp_path):
    path = _write(tmp_path, """
        nodes:
          - {name: talker, package: p, executable: e}
          - {name: talker, package: q, executable: f}
    """)
    with pytest.raises(LaunchFileError, match=r"repeated: \['/talker'\]"):
        load_launch_file(path)


def test_same_name_in_different_namespaces_is_allowed(tmp_path):
    launch = load_launch_file(_write(tmp_path, """
        nodes:
          - {name: bridge, package: p, executable: e, namespace: poulbot1}
          - {name: bridge, package: p, executable: e, namespace: poulbot2}
    """))
    assert [n.fully_qualified_name for n in launch.nodes] == ["/poulbot1/bridge", "/poulbot2/bridge"]


def test_same_name_in_different_namespaces_runs_as_separate_processes(tmp_path):
    launch = load_launch_file(_write(tmp_path, """
        nodes:
          - {name: bridge, package: p, executable: e, namespace: poulbot1}
          - {name: bridge, package: p, executable: e, namespace: poulbot2}
    """))
    groups = launch.processes()
    assert len(groups) == 2
    assert all(len(members) == 1 for members in groups.values())


def test_restart_is_allowed_for_same_name_nodes_in_different_namespaces(tmp_path):
    launch = load_launch_file(_write(tmp_path, """
        nodes:
          - {name: bridge, package: p, executable: e, namespace: poulbot1, on_exit: restart}
          - {name: bridge, package: p, executable: e, namespace: poulbot2, on_exit: restart}
    """))
    assert [n.on_exit for n in launch.nodes] == ["restart", "restart"]


# --- substitutions ---------------------------------------------------------------------------------------

def test_unknown_substitution_is_named(tmp_path):
    path = _write(tmp_path, "nodes:\n  - {name: a, package: p, executable: $(exe talker)}\n")
    with pytest.raises(LaunchFileError, match=r"nodes\[0\]: unknown substitution '\$\(exe talker\)'; known:"):
        load_launch_file(path)


@pytest.mark.parametrize("text", ["$(dirname extra)", "$(env)", "$(env A B C)", "$(find-pkg-share)"])
def test_substitutions_with_wrong_arguments_are_unknown(tmp_path, text):
    path = _write(tmp_path, f"nodes:\n  - {{name: a, package: p, executable: '{text}'}}\n")
    with pytest.raises(LaunchFileError, match="unknown substitution"):
        load_launch_file(path)


def test_env_substitution_with_default(tmp_path, monkeypatch):
    path = _write(tmp_path, """
        nodes:
          - name: $(env POULBOT_TEST_NODE talker)
            package: p
            executable: e
            env: {ROBOT: "$(env POULBOT_TEST_ROBOT poulbot1)-x"}
    """)
    monkeypatch.delenv("POULBOT_TEST_NODE", raising=False)
    monkeypatch.delenv("POULBOT_TEST_ROBOT", raising=False)
    (node,) = load_launch_file(path).nodes
    assert node.name == "talker" and node.env == {"ROBOT": "poulbot1-x"}

    monkeypatch.setenv("POULBOT_TEST_NODE", "listener")
    monkeypatch.setenv("POULBOT_TEST_ROBOT", "poulbot7")
    (node,) = load_launch_file(path).nodes
    assert node.name == "listener" and node.env == {"ROBOT": "poulbot7-x"}


def test_env_substitution_without_default_needs_the_variable(tmp_path, monkeypatch):
    path = _write(tmp_path, "nodes:\n  - {name: a, package: p, executable: $(env POULBOT_TEST_UNSET_VAR)}\n")
    monkeypatch.delenv("POULBOT_TEST_UNSET_VAR", raising=False)
    with pytest.raises(LaunchFileError, match=r"POULBOT_TEST_UNSET_VAR is not set.*DEFAULT"):
        load_launch_file(path)
    monkeypatch.setenv("POULBOT_TEST_UNSET_VAR", "talker")
    assert load_launch_file(path).nodes[0].executable == "talker"


def test_dirname_and_run_dir_substitutions(tmp_path, params_file):
    config = tmp_path / "launch"
    config.mkdir()
    (config / "p.yaml").write_text("a:\n  ros__parameters: {}\n")
    path = _write(config, """
        nodes:
          - name: a
            package: p
            executable: e
            parameters: [$(dirname)/p.yaml, {log: $(run_dir)/a.log}]
    """)
    (node,) = load_launch_file(path, run_dir=tmp_path / "runs" / "r1").nodes
    assert node.parameters == [str(config / "p.yaml"), {"log": str(tmp_path / "runs" / "r1" / "a.log")}]


def test_find_pkg_share_uses_the_ament_index(tmp_path, monkeypatch):
    prefix = tmp_path / "install"
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / "fake_pkg").write_text("")
    (prefix / "share" / "fake_pkg" / "config").mkdir(parents=True)
    (prefix / "share" / "fake_pkg" / "config" / "sim.yaml").write_text("sim:\n  ros__parameters: {}\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    path = _write(tmp_path, """
        nodes:
          - name: sim
            package: fake_pkg
            executable: sim
            parameters: [$(find-pkg-share fake_pkg)/config/sim.yaml]
    """)
    (node,) = load_launch_file(path).nodes
    assert node.parameters == [str(prefix / "share" / "fake_pkg" / "config" / "sim.yaml")]

    path = _write(tmp_path, """
        nodes:
          - {name: sim, package: p, executable: e, parameters: [$(find-pkg-share no_such_pkg)/x.yaml]}
    """, name="missing_pkg.yaml")
    with pytest.raises(LaunchFileError, match=r"nodes\[0\].*'no_such_pkg' not found"):
        load_launch_file(path)


# --- inline parameters and --ros-args --------------------------------------------------------------------

def test_inline_parameters_become_ros_params_files(tmp_path, params_file):
    node = NodeSpec(name="bridge", package="p", executable="e", namespace="poulbot1",
                    parameters=[str(params_file), {"rate_hz": 20.0, "port": "/dev/ttyACM0"}, {"gain": [1, 2]}])
    params_dir = tmp_path / "run" / "params"
    files = write_inline_parameters(node, params_dir)
    assert len(files) == 3
    assert files[0] == str(params_file)  # files are passed through, in order
    assert all(Path(f).parent == params_dir for f in files[1:])
    assert len(set(files)) == 3
    assert yaml.safe_load(Path(files[1]).read_text()) == {
        "/poulbot1/bridge": {"ros__parameters": {"rate_hz": 20.0, "port": "/dev/ttyACM0"}}}
    assert yaml.safe_load(Path(files[2]).read_text()) == {"/poulbot1/bridge": {"ros__parameters": {"gain": [1, 2]}}}


def test_inline_parameters_without_namespace_and_without_inline_entries(tmp_path):
    node = NodeSpec(name="tracker", package="p", executable="e", parameters=[{"n": 3}])
    (written,) = write_inline_parameters(node, tmp_path / "params")
    assert yaml.safe_load(Path(written).read_text()) == {"/tracker": {"ros__parameters": {"n": 3}}}

    only_files = NodeSpec(name="t", package="p", executable="e", parameters=["/a.yaml", "/b.yaml"])
    assert write_inline_parameters(only_files, tmp_path / "unused") == ["/a.yaml", "/b.yaml"]
    assert not (tmp_path / "unused").exists()


def test_inline_parameters_from_a_loaded_file(tmp_path):
    launch = load_launch_file(_write(tmp_path, """
        nodes:
          - {name: cam, package: p, executable: e, namespace: rig, parameters: [{fps: 30, name: top}]}
    """))
    (written,) = write_inline_parameters(launch.nodes[0], tmp_path / "params")
    assert yaml.safe_load(Path(written).read_text()) == {"/rig/cam": {"ros__parameters": {"fps": 30, "name": "top"}}}


def test_ros_arguments_name_namespace_params_and_remappings():
    node = NodeSpec(name="bridge", package="p", executable="e", namespace="/poulbot1/",
                    remappings=[("cmd_vel", "/poulbot1/cmd_vel"), ("state", "robot_state")])
    assert node.ros_arguments(["/tmp/a.yaml", "/tmp/b.yaml"]) == [
        "--ros-args",
        "-r", "__node:=bridge",
        "-r", "__ns:=/poulbot1",
        "--params-file", "/tmp/a.yaml",
        "--params-file", "/tmp/b.yaml",
        "-r", "cmd_vel:=/poulbot1/cmd_vel",
        "-r", "state:=robot_state",
    ]


def test_ros_arguments_without_namespace_or_params():
    node = NodeSpec(name="talker", package="p", executable="e", namespace="/")
    assert node.ros_arguments([]) == ["--ros-args", "-r", "__node:=talker"]


def test_nested_namespace_in_names_and_files(tmp_path):
    node = NodeSpec(name="cam", package="p", executable="e", namespace="lab/rig", parameters=[{"fps": 5}])
    assert node.fully_qualified_name == "/lab/rig/cam"
    assert "__ns:=/lab/rig" in node.ros_arguments([])
    (written,) = write_inline_parameters(node, tmp_path)
    assert yaml.safe_load(Path(written).read_text()) == {"/lab/rig/cam": {"ros__parameters": {"fps": 5}}}
