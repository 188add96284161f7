"""Fuzzing the launch-file loader, the params-file check and the bounded YAML reader in-process (Hypothesis;
examples from the root conftest's profile): random bytes and text, random documents built from the schema's
own keys with values of every YAML type, valid files with mutated characters (YAML punctuation, aliases,
anchors, NULs, non-ASCII), and alias bombs. Only the project's own error escapes (LaunchFileError,
ParamsFileError, SafeYamlError); each refusal is one line naming the file, is counted by kind, and nothing is
printed."""
from __future__ import annotations

import contextlib
import io
import math
import os

import pytest

hypothesis = pytest.importorskip("hypothesis", reason="hypothesis is in requirements.txt: run `make setup`")
import yaml  # noqa: E402
from hypothesis import given, strategies as st  # noqa: E402

from poulbot.safe_yaml import SafeYamlError, safe_load  # noqa: E402
from poulbot.tooling.launch_file import (_LAUNCH_KEY_ORDER, _NODE_KEY_ORDER, LaunchFile,  # noqa: E402
                                         LaunchFileError, load_launch_file)
from poulbot.tooling.refusals import RefusalCounter  # noqa: E402
from poulbot.tooling.ros_params import ParamsFileError, check_params_file  # noqa: E402

# The full run (10,000 examples per test) takes minutes on a loaded 2-core machine: more than pytest.ini's 300 s.
_EXAMPLES = int(os.environ.get("POULBOT_FUZZ_EXAMPLES", "200"))
pytestmark = [pytest.mark.fuzz, pytest.mark.timeout(max(300, 0.25 * _EXAMPLES))]

VALID_LAUNCH = """\
launch:
  name: fuzz
  duration_s: 2.5
  stop_timeout_s: 3
nodes:
  - name: sim
    package: p
    executable: e
    namespace: /poulbot1
    parameters:
      - {rate_hz: 20.0, robots: [poulbot1, poulbot2], limits: {max_mps: 0.3}, enabled: true}
    remappings: {cmd_vel: poulbot1/cmd_vel}
    arguments: [--verbose, 3]
    env: {MUJOCO_GL: egl}
    on_exit: restart
    max_restarts: 2
    restart_delay_s: 0.5
  - {name: cam, package: p, process: vision, plugin: "m.cam:Camera", env: &e {A: b}}
  - {name: det, package: p, process: vision, plugin: "m.det:Detector", env: *e}
"""
VALID_PARAMS = """\
/**:
  ros__parameters:
    robot_id: poulbot1
    chick_count: 8
    gains: [1.0, 2.5]
    names: [a, b]
    limits:
      max_mps: 0.3
/poulbot1/bridge:
  ros__parameters: {port: /dev/ttyACM0, enabled: false}
"""
PUNCTUATION = "&*[]{}:,-!|>'\"\n #%@?~\t\\\x00é\u2028$()"

scalars = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
                    st.sampled_from(["", "$(dirname)", "$(env HOME)", "$(find-pkg-share p)", "$(run_dir)/x",
                                     "$(nope)", "m:C", "/**", "../..", "shutdown", "restart", "ros__parameters"]))
values = st.recursive(scalars, lambda children: st.one_of(
    st.lists(children, max_size=4), st.dictionaries(st.text(max_size=12), children, max_size=4)), max_leaves=8)


def keyed(keys) -> st.SearchStrategy:
    return st.dictionaries(st.one_of(st.sampled_from(keys), st.text(max_size=12)), values, max_size=len(keys))


documents = st.one_of(
    values,
    st.fixed_dictionaries({"launch": st.one_of(keyed(_LAUNCH_KEY_ORDER), values),
                           "nodes": st.one_of(st.lists(keyed(_NODE_KEY_ORDER), max_size=3), values)}),
    st.fixed_dictionaries({"nodes": st.lists(st.fixed_dictionaries(
        {"name": st.sampled_from(["a", "b", "a b", "3"]), "package": st.just("p"), "executable": st.just("e")},
        optional={key: values for key in _NODE_KEY_ORDER[3:]}), min_size=1, max_size=3)}),
)
params_documents = st.one_of(
    values,
    st.dictionaries(st.sampled_from(["/**", "/*", "arena_sim", "/a/b", "rig", "x y"]), st.one_of(
        values, st.fixed_dictionaries({"ros__parameters": values}),
        st.dictionaries(st.sampled_from(["ros__parameters", "ros_parameters", "cam"]), values, max_size=2)),
        max_size=3),
)
mutations = st.lists(st.tuples(st.sampled_from(["replace", "insert", "delete", "cut"]), st.integers(0, 10_000),
                               st.sampled_from(PUNCTUATION)), min_size=1, max_size=8)


def mutate(text: str, edits) -> str:
    out = list(text)
    for kind, position, char in edits:
        i = position % (len(out) + 1)
        if kind == "replace" and out:
            out[i % len(out)] = char
        elif kind == "insert":
            out.insert(i, char)
        elif kind == "delete" and out:
            del out[i % len(out)]
        elif kind == "cut":
            out = out[:i]
    return "".join(out)


def alias_bomb(width: int, depth: int, recursive: bool) -> str:
    lines = ["a0: &a0 [x]"]
    for level in range(1, depth + 1):
        lines.append(f"a{level}: &a{level} [" + ", ".join([f"*a{level - 1}"] * width) + "]")
    if recursive:
        lines.append("r: &r [*r]")
    return "\n".join(lines) + f"\nnodes:\n  - {{name: a, package: p, executable: e, arguments: *a{depth}}}\n"


launch_inputs = st.one_of(
    st.binary(max_size=600),
    st.text(max_size=300),
    documents.map(lambda d: yaml.safe_dump(d, allow_unicode=True)),
    mutations.map(lambda edits: mutate(VALID_LAUNCH, edits)),
    st.tuples(st.integers(1, 12), st.integers(1, 12), st.booleans()).map(lambda a: alias_bomb(*a)),
)
params_inputs = st.one_of(
    st.binary(max_size=600),
    st.text(max_size=300),
    params_documents.map(lambda d: yaml.safe_dump(d, allow_unicode=True)),
    mutations.map(lambda edits: mutate(VALID_PARAMS, edits)),
)


def _write(path, data) -> None:
    path.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8", "surrogatepass"))


def _kind(message: str) -> str:
    """The refusal's kind, for the counter: its text after 'file:line: ' up to the first quote or colon."""
    body = message.split(": ", 1)[-1]
    return body.split("'")[0].split(":")[0].strip()[:40] or "?"


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@pytest.fixture(scope="module")
def tally():
    return {"launch": RefusalCounter(), "params": RefusalCounter(), "accepted": {"launch": 0, "params": 0}}


def test_the_valid_seeds_are_accepted(folder):
    _write(folder / "seed.launch.yaml", VALID_LAUNCH)
    launch = load_launch_file(folder / "seed.launch.yaml")
    assert [n.name for n in launch.nodes] == ["sim", "cam", "det"]
    _write(folder / "seed.params.yaml", VALID_PARAMS)
    assert check_params_file(folder / "seed.params.yaml", "/poulbot1/bridge") == {
        "robot_id": "poulbot1", "chick_count": 8, "gains": [1.0, 2.5], "names": ["a", "b"], "limits.max_mps": 0.3,
        "port": "/dev/ttyACM0", "enabled": False}


@given(data=launch_inputs)
def test_launch_loader_refuses_any_bad_file_in_one_line(folder, tally, data):
    path = folder / "fuzz.launch.yaml"
    _write(path, data)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(printed):
        try:
            launch = load_launch_file(path)
        except LaunchFileError as error:
            message = str(error)
            assert message.startswith(str(path)) and "\n" not in message and len(message) < 4000, message
            before = tally["launch"].total
            tally["launch"].count(_kind(message))
            assert tally["launch"].total == before + 1
        else:
            assert isinstance(launch, LaunchFile) and launch.nodes
            assert all(math.isfinite(v) and v >= 0 for v in (launch.duration_s, launch.stop_timeout_s))
            tally["accepted"]["launch"] += 1
    assert printed.getvalue() == ""


@given(data=params_inputs, node=st.sampled_from([None, "/arena_sim", "/rig/cam", "/poulbot1/bridge"]),
       known=st.sampled_from([None, {"robot_id", "chick_count", "gains", "names", "limits.max_mps"}]))
def test_params_check_refuses_any_bad_file_in_one_line(folder, tally, data, node, known):
    path = folder / "fuzz.params.yaml"
    _write(path, data)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(printed):
        try:
            parameters = check_params_file(path, node, known)
        except ParamsFileError as error:
            message = str(error)
            assert message.startswith(str(path)) and "\n" not in message, message
            before = tally["params"].total
            tally["params"].count(_kind(message))
            assert tally["params"].total == before + 1
        else:
            assert isinstance(parameters, dict)
            # What passes holds only values rcl reads: plain values or non-empty lists of one type.
            for value in parameters.values():
                assert value is not None and (not isinstance(value, list) or len({type(v) for v in value}) == 1)
            tally["accepted"]["params"] += 1
    assert printed.getvalue() == ""


@given(text=st.one_of(st.text(max_size=300), mutations.map(lambda e: mutate(VALID_LAUNCH, e)),
                      st.tuples(st.integers(1, 20), st.integers(1, 20), st.booleans()).map(lambda a: alias_bomb(*a))))
def test_bounded_yaml_reader_raises_only_its_own_error(text):
    try:
        safe_load(text)
    except SafeYamlError as error:
        assert "\n" not in str(error)


def test_refusals_were_counted(tally):
    """Runs after the fuzz tests of this module: both loaders refused inputs, each counted by kind."""
    for loader in ("launch", "params"):
        if tally[loader].total == 0 and tally["accepted"][loader] == 0:
            pytest.skip("the fuzz tests did not run first (run the whole module)")
        assert tally[loader].total > 0 and tally[loader].counts, tally[loader].summary()
