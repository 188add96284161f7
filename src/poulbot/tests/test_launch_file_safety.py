"""Issue 21's bad launch and params files, one by one: each is refused with one line naming the file, the line
and the key (a LaunchFileError or ParamsFileError, never another exception), before anything starts."""
import os
import textwrap
from pathlib import Path

import pytest

from poulbot.safe_yaml import SafeYamlError, YamlLimits, load_yaml_text, read_yaml_file, safe_load
from poulbot.tooling.launch_file import LaunchFileError, load_launch_file
from poulbot.tooling.ros_params import (ParamsFileError, check_params_file, check_params_files_in_arguments,
                                        node_name_matches, params_files_in_arguments, static_parameter_names)

NODE = "{name: a, package: p, executable: e"


def one_node(fields: str = "", launch: str = "") -> str:
    """A launch file of one node (NODE and `fields`, in its flow mapping), after a one-line `launch:` header if
    `launch` is given."""
    header = f"launch: {launch}\n" if launch else ""
    return f"{header}nodes:\n  - {NODE}{fields}}}\n"


def billion_laughs() -> str:
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for previous, name in zip("abcdefgh", "bcdefghi"):
        lines.append(f"{name}: &{name} [" + ",".join([f"*{previous}"] * 9) + "]")
    return "\n".join(lines) + "\n"


def _write(folder: Path, text: str | bytes, name: str = "bad.launch.yaml") -> Path:
    path = folder / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(textwrap.dedent(text))
    return path


def _refusal(path: Path) -> str:
    with pytest.raises(LaunchFileError) as caught:
        load_launch_file(path)
    message = str(caught.value)
    assert "\n" not in message, message
    assert message.startswith(str(path.resolve())), message
    return message


def _assert_refused_at_line(path: Path, line: int, words: str) -> None:
    """The launch file at `path` is refused in one line naming the file, `line` and `words`."""
    message = _refusal(path)
    assert message.startswith(f"{path}:{line}: "), message
    assert words in message, message


# --- the 7 kinds that printed a Python traceback ----------------------------------------------------------

TRACEBACKS = {
    # (file text, line named, words the message must hold)
    "duration not a number": ("launch:\n  duration_s: soon\nnodes:\n  - " + NODE + "}\n", 2,
                              "'duration_s' must be a number of seconds, got str 'soon'"),
    "stop timeout a mapping": (one_node(launch="{stop_timeout_s: {}}"), 1,
                               "'stop_timeout_s' must be a number"),
    "restart delay not a number": (one_node(",\n     restart_delay_s: later"), 3,
                                   "'restart_delay_s' must be a number"),
    "env a list": (one_node(", env: [A]"), 2, "env must be a mapping"),
    "arguments a number": (one_node(", arguments: 5"), 2, "arguments must be a list"),
    "launch header a list": ("launch: [demo]\nnodes:\n  - " + NODE + "}\n", 1, "'launch' must be a mapping"),
    "recursive alias": ("nodes: &n\n  - " + NODE + ", arguments: *n}\n", 2, "recursive alias"),
    "recursive alias in parameters": (one_node(",\n     parameters: [&p {a: *p}]"), 3,
                                      "recursive alias"),
}


@pytest.mark.parametrize("text,line,words", TRACEBACKS.values(), ids=TRACEBACKS.keys())
def test_files_that_raised_a_traceback_are_refused_with_file_line_and_key(tmp_path, text, line, words):
    _assert_refused_at_line(_write(tmp_path, text), line, words)


def test_random_bytes_are_refused_as_not_text(tmp_path):
    path = _write(tmp_path, bytes(range(256)) * 4)
    message = _refusal(path)
    assert "not UTF-8 text (byte 128)" in message and "launch file" in message, message


def test_a_lone_surrogate_is_refused(tmp_path):
    message = _refusal(_write(tmp_path, 'nodes:\n  - {name: a, package: p, executable: "\\ud800"}\n'))
    assert ":2: " in message and "lone surrogate" in message, message


# --- the 5 kinds accepted silently -------------------------------------------------------------------------

def test_an_inline_parameter_the_node_does_not_declare_is_refused_with_the_closest_name(tmp_path):
    pytest.importorskip("rclpy")
    if static_parameter_names("poulbot_sim.arena_sim_node") is None:
        pytest.skip("the workspace is not built (poulbot_sim is not importable)")
    path = _write(tmp_path, """
        nodes:
          - name: arena_sim
            package: poulbot_sim
            executable: arena_sim
            parameters:
              - {chick_cout: 3}
    """)
    message = _refusal(path)
    assert message.startswith(f"{path}:7: nodes[0].parameters[0]: unknown parameter 'chick_cout' (did you mean "
                              f"'chick_count'?)"), message


SILENT = {
    "negative duration": (one_node(launch="{duration_s: -5}"), 1, "'duration_s' must be >= 0"),
    "negative stop timeout": (one_node(launch="{stop_timeout_s: 0}"), 1,
                              "'stop_timeout_s' must be above 0"),
    "negative restart delay": (one_node(", restart_delay_s: -2"), 2,
                               "'restart_delay_s' must be >= 0"),
    "boolean max_restarts": (one_node(", max_restarts: yes"), 2,
                             "max_restarts must be an integer >= 0, got bool True"),
    "namespace a mapping": (one_node(", namespace: {a: 1}"), 2, "'namespace' must be a string"),
    "run name a path": (one_node(launch="{name: ../../elsewhere}"), 1,
                        "'name' '../../elsewhere' is not valid"),
    "node name with a space": ("nodes:\n  - {name: my node, package: p, executable: e}\n", 2,
                               "'name' 'my node' is not valid"),
    "nan duration": (one_node(launch="{duration_s: .nan}"), 1, "must be a number"),
    "unknown top-level key": ("launch: {}\nnode:\n  - x\nnodes:\n  - " + NODE + "}\n", 2,
                              "unknown key 'node' (did you mean 'nodes'?)"),
    "typo in a launch key": (one_node(launch="{duraton_s: 5}"), 1,
                             "unknown key 'duraton_s' (did you mean 'duration_s'?)"),
    "typo in on_exit": (one_node(", on_exit: restrat"), 2, "(did you mean 'restart'?)"),
    "a key given twice": ("nodes:\n  - " + NODE + "}\nnodes:\n  - " + NODE + "}\n", 3, "key 'nodes' given twice"),
    "env value a list": (one_node(", env: {A: [1]}"), 2, "env: A must be a string or a number"),
    "bad remapping": (one_node(", remappings: {cmd vel: x}"), 2, "'cmd vel' is not a topic"),
}


@pytest.mark.parametrize("text,line,words", SILENT.values(), ids=SILENT.keys())
def test_files_that_were_accepted_silently_are_refused(tmp_path, text, line, words):
    _assert_refused_at_line(_write(tmp_path, text), line, words)


def test_zero_duration_still_means_until_stopped(tmp_path):
    launch = load_launch_file(_write(tmp_path, one_node(launch="{duration_s: 0}")))
    assert launch.duration_s == 0.0


# --- aliases and size --------------------------------------------------------------------------------------

def test_billion_laughs_is_refused_with_what_it_is(tmp_path):
    text = billion_laughs()
    assert len(text) < 700
    path = _write(tmp_path, text + one_node(", arguments: *i"))
    message = _refusal(path)
    assert "expands to more than 200000 values through its aliases" in message, message


def test_a_few_ordinary_aliases_are_accepted(tmp_path):
    launch = load_launch_file(_write(tmp_path, """
        nodes:
          - {name: a, package: p, executable: e, env: &common {ROBOT: poulbot1}}
          - {name: b, package: p, executable: e, env: *common}
    """))
    assert [n.env for n in launch.nodes] == [{"ROBOT": "poulbot1"}] * 2


def test_a_file_over_the_size_bound_is_refused_without_reading_it_all(tmp_path):
    path = _write(tmp_path, "# " + "x" * (2 << 20) + "\n")
    assert "more than 1048576 bytes: too large for a launch file" in _refusal(path)


def test_nesting_is_bounded():
    with pytest.raises(SafeYamlError, match=r"<string>:1: nested deeper than 64 levels"):
        safe_load("[" * 1000 + "]" * 1000)


def test_safe_yaml_names_lines_and_refuses_past_each_bound(tmp_path):
    document, lines = load_yaml_text("a:\n  b: 1\n  c:\n    - x\n    - y\n")
    assert (lines.line(document, "a"), lines.line(document["a"], "c"), lines.line(document["a"]["c"], 1)) == (1, 3, 5)
    limits = YamlLimits(max_aliases=2)
    assert safe_load("a: &a 1\nb: [*a, *a]\n", limits=limits) == {"a": 1, "b": [1, 1]}
    with pytest.raises(SafeYamlError, match="more than 2 aliases"):
        safe_load("a: &a 1\nb: [*a, *a, *a]\n", limits=limits)
    with pytest.raises(SafeYamlError, match=r":2: alias \*a: aliases are not accepted"):
        safe_load("a: &a 1\nb: *a\n", limits=YamlLimits(allow_aliases=False))
    with pytest.raises(SafeYamlError, match="a value cannot be read"):
        safe_load("when: 2024-13-45\n")
    with pytest.raises(SafeYamlError, match="no such experiment file"):
        read_yaml_file(tmp_path / "absent.yaml", "experiment")


# --- params files ------------------------------------------------------------------------------------------

PARAMS = {
    "syntax error": ("/**:\n  ros__parameters:\n    rate_hz: [10\n", 4, "not valid YAML"),
    "no ros__parameters": ("/**:\n  chick_count: 3\n", 2, "'chick_count' under node '/**' is not 'ros__parameters'"),
    "ros__parameters misspelt": ("/**:\n  ros_parameters:\n    chick_count: 3\n", 2,
                                 "(did you mean 'ros__parameters'?)"),
    "a list at the top": ("- 1\n- 2\n", 1, "a params file maps node names to their parameters"),
    "a mixed list": ("/**:\n  ros__parameters:\n    gains: [1, 2.5]\n", 3,
                     "is a list mixing float, int: a parameter list holds one type (write every number"),
    "a null value": ("/**:\n  ros__parameters:\n    seed: ~\n", 3, "parameter 'seed' has no value"),
    "an empty list": ("/**:\n  ros__parameters:\n    robots: []\n", 3, "is an empty list"),
    "an alias": ("/**:\n  ros__parameters:\n    a: &x 1\n    b: *x\n", 4, "aliases are not accepted"),
    "a huge integer": ("/**:\n  ros__parameters:\n    seed: 99999999999999999999\n", 3, "64-bit integer"),
    "unknown key": ("/**:\n  ros__parameters:\n    chick_cout: 3\n", 3,
                    "unknown parameter 'chick_cout' (did you mean 'chick_count'?)"),
}


@pytest.mark.parametrize("text,line,words", PARAMS.values(), ids=PARAMS.keys())
def test_bad_params_files_are_refused_with_file_line_and_key(tmp_path, text, line, words):
    path = _write(tmp_path, text, "arena_sim.yaml")
    with pytest.raises(ParamsFileError) as caught:
        check_params_file(path, "/arena_sim", {"chick_count", "seed", "gains", "robots", "a", "b", "rate_hz"})
    message = str(caught.value)
    assert message.startswith(f"{path}:{line}: ") and "\n" not in message, message
    assert words in message, message


def test_params_file_for_other_nodes_is_checked_but_its_names_are_not_ours(tmp_path):
    path = _write(tmp_path, """
        /poulbot1/bridge:
          ros__parameters: {port: /dev/ttyACM0}
        rig:
          cam:
            ros__parameters: {fps: 30, gains: [1.0, 2.0], limits: {max_mps: 0.3}}
    """, "shared.yaml")
    assert check_params_file(path, "/rig/cam", {"fps", "gains", "limits.max_mps"}) == {
        "fps": 30, "gains": [1.0, 2.0], "limits.max_mps": 0.3}
    assert check_params_file(path, "/poulbot1/bridge", {"port"}) == {"port": "/dev/ttyACM0"}


def test_a_params_file_in_a_launch_file_is_checked_before_start(tmp_path):
    params = _write(tmp_path, "/**:\n  chick_count: 3\n", "sim.yaml")
    path = _write(tmp_path, f"nodes:\n  - {{name: a, package: p, executable: e,\n     parameters: [{params}]}}\n")
    message = _refusal(path)
    assert message.startswith(f"{path}:3: nodes[0].parameters[0]: params file {params}:2: 'chick_count' under node "
                              f"'/**' is not 'ros__parameters'"), message


def test_command_line_params_files_are_found_and_checked(tmp_path):
    good = _write(tmp_path, "/**:\n  ros__parameters: {seed: 1}\n", "good.yaml")
    bad = _write(tmp_path, "/**:\n  ros__parameters:\n    seed: [1\n", "bad.yaml")
    argv = ["node", "--flag", "--ros-args", "-r", "__node:=x", "--params-file", str(good), "-p", "a:=1",
            "--params-file", str(bad)]
    assert params_files_in_arguments(argv) == [str(good), str(bad)]
    check_params_files_in_arguments(argv[:7])
    with pytest.raises(ParamsFileError, match=rf"^{bad}:4: not valid YAML"):
        check_params_files_in_arguments(argv)


@pytest.mark.parametrize("pattern,name,matches", [
    ("/**", "/a/b", True), ("/*", "/a", True), ("/*", "/a/b", False), ("arena_sim", "/arena_sim", True),
    ("/*/cam", "/rig/cam", True), ("/**/cam", "/cam", True), ("/**/cam", "/x/y/cam", True), ("cam", "/rig/cam", False),
])
def test_params_file_node_names_match_as_in_rcl(pattern, name, matches):
    assert node_name_matches(pattern, name) is matches


def test_shipped_launch_files_pass_the_checks(monkeypatch):
    """The checks refuse nothing the project ships (with the workspace built, params-file names included)."""
    root = Path(__file__).resolve().parents[3]
    monkeypatch.setenv("POULBOT_CALIBRATION", os.environ.get("POULBOT_CALIBRATION", "/tmp/calibration.yaml"))
    for path in [root / "experiments" / "demo.launch.yaml", *root.glob("poulbot_*/config/*.launch.yaml")]:
        try:
            load_launch_file(path)
        except LaunchFileError as error:
            if "not found in AMENT_PREFIX_PATH" not in str(error):  # an unbuilt workspace: nothing to resolve
                raise
