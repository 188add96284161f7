"""Every experiment event kind the behaviour node can emit (its own and its runner's) is an EventKind, every
EventKind is emitted somewhere, and each has an ExperimentEvent type: read from the source of both, so that a
new kind written anywhere without its member (issue 25: "pause" and "resume" were missing) fails here."""
from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest

from poulbot.behavior.types import EventKind

EMITTERS = {"poulbot_behavior.behavior_node": "_publish_event", "poulbot.behavior.runner": "_event"}


def _source(module: str) -> ast.Module:
    return ast.parse(Path(importlib.util.find_spec(module).origin).read_text())


def _kinds_of(argument: ast.expr, where: str) -> set[str]:
    """The kinds an emitter's first argument can take; an event forwarded from the runner (`event.kind`) adds
    none (the runner's own calls are scanned)."""
    if isinstance(argument, ast.IfExp):
        return _kinds_of(argument.body, where) | _kinds_of(argument.orelse, where)
    if isinstance(argument, ast.Constant) and isinstance(argument.value, str):
        return {argument.value}
    if isinstance(argument, ast.Attribute) and isinstance(argument.value, ast.Name):
        if argument.value.id == "EventKind":
            return {EventKind[argument.attr].value}
        if argument.attr == "kind":
            return set()
    raise AssertionError(f"{where}: an event kind this test cannot read ({ast.unparse(argument)}): name it with "
                         f"EventKind.<MEMBER>")


def emitted_kinds() -> dict[str, set[str]]:
    """module -> the kinds its emitter calls can take."""
    found = {}
    for module, emitter in EMITTERS.items():
        kinds = set()
        for node in ast.walk(_source(module)):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == emitter
                    and node.args):
                kinds |= _kinds_of(node.args[0], f"{module}:{node.lineno}")
        found[module] = kinds
    return found


def test_every_kind_the_node_and_its_runner_emit_is_an_event_kind_and_every_member_is_emitted():
    found = emitted_kinds()
    assert found["poulbot_behavior.behavior_node"] >= {"pause", "resume", "safety_stop", "info"}
    emitted = set().union(*found.values())
    members = {kind.value for kind in EventKind}
    assert emitted - members == set(), f"emitted but not an EventKind: {sorted(emitted - members)}"
    assert members - emitted == set(), f"EventKind members nothing emits: {sorted(members - emitted)}"


def test_the_runner_accepts_every_kind_and_refuses_others():
    from poulbot.behavior.runner import EVENT_KINDS

    assert set(EVENT_KINDS) == set(EventKind) and "pause" in EVENT_KINDS and "resume" in EVENT_KINDS
    with pytest.raises(ValueError, match="'pauze' is not a valid EventKind"):
        EventKind("pauze")


@pytest.mark.parametrize("kind", list(EventKind))
def test_each_kind_has_a_message_type_and_goes_on_the_wire_as_its_string(kind):
    from builtin_interfaces.msg import Time

    from poulbot_behavior.conversions import EVENT_TYPES, event_message

    assert kind in EVENT_TYPES
    message = event_message(kind, "what happened", {"trial": "2"}, Time(sec=1), "/poulbot1/behavior", "poulbot1",
                            "session", "experiment", 2)
    assert message.type == EVENT_TYPES[kind]
    entries = {entry.key: entry.value for entry in message.data}
    assert entries["kind"] == kind.value and type(entries["kind"]) is str and entries["trial"] == "2"
    assert f"{kind}" == str(kind) == kind.value  # what the node's log prints
