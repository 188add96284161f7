"""Fuzzing the web monitor's request handling (Hypothesis, `-m fuzz`): random text and bytes, JSON requests
with random fields and values (surrogates, huge and non-finite numbers, wrong types, deep nesting), and
byte-level mutations of valid requests go through the gate (parse + token) and, when admitted, the parameter
panel's check and the reply encoding, as the node dispatches them. Whatever the input: no exception but
RequestError escapes, every refusal is counted once by kind, and every answer encodes as strict JSON."""
from __future__ import annotations

import contextlib
import io
import json

import pytest

hypothesis = pytest.importorskip("hypothesis", reason="hypothesis is pinned in requirements.txt: make build")
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from poulbot.monitor.web_control import (OPS, ControlToken, ParameterInfo, ParameterPanel, RequestError,  # noqa: E402
                                         RequestGate, TokenBackoff, reply)
from poulbot.monitor.web_server import host_name, served_names  # noqa: E402

pytestmark = pytest.mark.fuzz
SECRET = "correct-horse-battery"
PANEL = ParameterPanel.of("/behavior", [
    ParameterInfo("speed_mps", "double", 0.1, range=(0.0, 0.3)),
    ParameterInfo("trials", "integer", 3, range=(0, 100), step=1),
    ParameterInfo("autostart", "bool", True),
    ParameterInfo("experiment", "string", "individual_test"),
    ParameterInfo("robot_id", "string", "poulbot1", read_only=True),
    ParameterInfo("weights", "double_array", [1.0]),
])

# Every character, lone surrogates included (Hypothesis leaves category Cs out by default).
any_text = st.text(st.characters(codec=None, categories=None, exclude_categories=()), max_size=40)
scalars = (st.none() | st.booleans() | st.integers(min_value=-10**40, max_value=10**40)
           | st.floats(allow_nan=True, allow_infinity=True) | any_text)
json_values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(any_text, inner, max_size=4), max_leaves=12)
fields = st.fixed_dictionaries({}, optional={
    "op": st.sampled_from(OPS) | any_text | json_values,
    "request_id": json_values, "token": st.sampled_from([SECRET, "", "guess-guess"]) | json_values,
    "name": st.sampled_from(sorted(PANEL.parameters)) | json_values, "value": json_values,
    "text": json_values, "engaged": json_values})


def _dumps(message) -> str:
    # NaN and Infinity as Python writes them (the page never does): the gate must refuse them.
    return json.dumps(message, allow_nan=True)


def _deep(depth: int, opener: str, wrapped: bool) -> str:
    inner = "[" * depth + "]" * depth if opener == "[" else '{"a":' * depth + "1" + "}" * depth
    return '{"op": "set_parameter", "name": "speed_mps", "value": ' + inner + "}" if wrapped else inner


@st.composite
def requests(draw):
    kind = draw(st.sampled_from(["fields", "text", "bytes", "mutated", "deep", "number"]))
    if kind == "fields":
        return _dumps(draw(fields))
    if kind == "text":
        return draw(any_text)
    if kind == "bytes":
        return draw(st.binary(max_size=200))
    if kind == "deep":
        return _deep(draw(st.integers(1, 3000)), draw(st.sampled_from("[{")), draw(st.booleans()))
    if kind == "number":
        digits = draw(st.text("0123456789", min_size=1, max_size=6000))
        tail = draw(st.sampled_from(["", ".5", "e999", "e-999", "E+400"]))
        return '{"op": "set_parameter", "name": "speed_mps", "value": ' + digits + tail + "}"
    base = bytearray(_dumps(draw(fields)).encode("utf-8", "surrogatepass"))
    for _ in range(draw(st.integers(1, 8))):
        position = draw(st.integers(0, len(base)))
        action = draw(st.sampled_from(["flip", "insert", "delete"]))
        byte = draw(st.integers(0, 255))
        if action == "insert" or not base:
            base[position:position] = bytes([byte])
        elif action == "delete":
            del base[min(position, len(base) - 1)]
        else:
            base[min(position, len(base) - 1)] ^= byte
    return bytes(base) if draw(st.booleans()) else bytes(base).decode("utf-8", "replace")


@given(texts=st.lists(requests(), min_size=1, max_size=3), token_on=st.booleans())
def test_any_request_is_admitted_or_refused_and_counted(texts, token_on):
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(printed):
        _handle_all(texts, token_on)
    assert "Traceback" not in printed.getvalue()


def _handle_all(texts, token_on) -> None:
    gate = RequestGate(ControlToken(SECRET if token_on else None, "fuzz"), TokenBackoff())
    for index, text in enumerate(texts):
        before = gate.refusals.total
        try:
            request = gate.admit(text, "127.0.0.1", float(index))
        except RequestError as error:
            assert gate.refusals.total == before + 1 and error.kind and str(error)
            json.loads(reply(None, False, str(error)))  # the answer to the page encodes
            continue
        assert gate.refusals.total == before and request.op in OPS
        answer = reply(request.request_id, True, "ok")
        assert json.loads(answer)["request_id"] == request.request_id
        if request.op == "set_parameter":  # the node's dispatch: the panel's check before relaying
            try:
                PANEL.check(request.name, request.value)
            except RequestError as error:
                assert error.kind == "bad value"


@given(header=any_text | st.binary(max_size=60).map(lambda b: b.decode("latin-1")))
def test_any_host_header_is_parsed_or_refused(header):
    name = host_name(header)
    assert name is None or isinstance(name, str)
    names = served_names("127.0.0.1", [header])
    assert "localhost" in names
