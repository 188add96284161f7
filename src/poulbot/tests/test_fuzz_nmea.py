"""Fuzzing the NMEA parser and the server's command handler in-process (Hypothesis; examples from the profile of
the root conftest): random bytes cut anywhere, mutated sentences (flipped, inserted, deleted bytes, cut lines,
wrong checksums, non-ASCII), and random sentences of every client command. Nothing escapes, the parser never
buffers more than a line, every refused line is counted (by kind) and answered with an $ERROR of a known code,
and no refusal is an internal error."""
from __future__ import annotations

import re

import pytest

hypothesis = pytest.importorskip("hypothesis", reason="hypothesis is in requirements.txt: run `make setup`")
from hypothesis import given, strategies as st  # noqa: E402

from poulbot.monitor.nmea import (CLIENT_COMMANDS, ERROR_CODES, MAX_LINE_BYTES, Rejected, Sentence,  # noqa: E402
                                  SentenceParser, parse_line, sentence)
from poulbot.monitor.nmea_server import AuthLimiter, CommandHandler, Session  # noqa: E402
from byte_mutations import edits as byte_edits, mutate  # noqa: E402

pytestmark = pytest.mark.fuzz
TOKEN = "right-token-21"
VALID = [sentence("SUBSCRIBE", "PARTICLE", "EVENT"), sentence("AUTH", TOKEN), sentence("AUTH", "wrong"),
         sentence("ESTOP"), sentence("ESTOP", "true"), sentence("ESTOP", "false"), sentence("RUN", "false"),
         sentence("START", "leadership_test"), sentence("STOP", "done"), sentence("STEP"),
         sentence("PARTICLE", 1, 10.0, 20.0, 0.5, 1.0, 2.0), b"$FRAMENUMBER,12\r\n", b"$STEP_START\n"]


edits = byte_edits(max_size=6)
streams = st.one_of(
    st.binary(max_size=1200),
    st.lists(st.tuples(st.sampled_from(VALID), edits), max_size=8).map(
        lambda pairs: b"".join(mutate(data, e) for data, e in pairs)),
    st.lists(st.text(max_size=60), max_size=6).map(lambda lines: "\r\n".join("$" + t for t in lines).encode(
        "utf-8", "surrogatepass")),
    st.integers(MAX_LINE_BYTES - 2, MAX_LINE_BYTES * 3).map(lambda n: b"$" + b"A" * n + b"\r\n" + VALID[3]),
)


def control(command, fields, reply):
    reply(True, f"{command} done")


def handle_everything(handler: CommandHandler, session: Session, items) -> tuple[int, list]:
    """Every item through the handler; returns the refusals counted and the later replies."""
    posted: list[bytes] = []
    refused = 0
    for item in items:
        outcome = handler.handle(session, item, posted.append)
        if outcome.refused:
            refused += 1
            error = SentenceParser().feed(outcome.replies[0])[0]
            assert error.name == "ERROR" and error.fields[0] in ERROR_CODES, error
            assert error.fields[0] == outcome.refused or outcome.refused.startswith("too_many")
        else:
            assert outcome.replies or posted, item  # every accepted command is answered
        if outcome.close:
            break
    return refused, posted


@given(streams, st.lists(st.integers(1, 700), min_size=1, max_size=6))
def test_the_parser_survives_any_bytes_cut_anywhere_and_counts_every_refused_line(data, cuts):
    parser = SentenceParser()
    items = []
    position = 0
    for size in cuts * (len(data) // max(1, sum(cuts)) + 1):
        items += parser.feed_items(data[position:position + size])
        assert len(parser._buffer) <= MAX_LINE_BYTES
        position += size
        if position >= len(data):
            break
    rejected = [i for i in items if isinstance(i, Rejected)]
    assert parser.counts.dropped == len(rejected) and parser.counts.sentences == len(items) - len(rejected)
    assert all(i.code in ERROR_CODES and i.detail for i in rejected)
    for s in items:
        if isinstance(s, Sentence):
            assert re.fullmatch(r"[A-Za-z0-9_]+", s.name), s.name  # SwisTrack's names: ASCII letters, digits, _
            assert not any(ord(c) < 0x20 and c != "\t" for f in s.fields for c in f)


@given(streams)
def test_the_command_handler_survives_any_stream_and_counts_every_refusal(data):
    handler = CommandHandler(TOKEN, control, AuthLimiter())
    session = Session("127.0.0.1")
    refused, _ = handle_everything(handler, session, SentenceParser().feed_items(data))
    assert handler.refusals.total == refused + ("too_many_errors" in handler.refusals.counts)
    assert not [kind for kind in handler.refusals.counts if kind.startswith("internal error")]


field_text = st.text(st.characters(blacklist_categories=("Cs",)), max_size=20)


@given(st.lists(st.tuples(st.one_of(st.sampled_from(CLIENT_COMMANDS), st.text(max_size=12)),
                          st.lists(field_text, max_size=3)), max_size=10),
       st.sampled_from([None, TOKEN]), st.booleans())
def test_random_commands_are_answered_and_counted_and_control_needs_the_token(commands, token, with_control):
    calls = []

    def recording(command, fields, reply):
        calls.append((command, fields, session.authenticated))
        reply(True, "done")

    handler = CommandHandler(token, recording if with_control else None, AuthLimiter())
    session = Session("10.0.0.7")
    # Through the framing and back, as a client would send them.
    wire = b"".join(b"$" + ",".join([name, *fields]).encode() + b"\r\n" for name, fields in commands)
    refused, posted = handle_everything(handler, session, SentenceParser().feed_items(wire))
    assert handler.refusals.total == refused + ("too_many_errors" in handler.refusals.counts)
    assert not [kind for kind in handler.refusals.counts if kind.startswith("internal error")]
    assert len(posted) == len(calls)
    for command, fields, authenticated in calls:
        # Only the engaging e-stop goes through without the token.
        assert authenticated or (command == "ESTOP" and fields == ("true",)), (command, fields)
        assert token is not None or command == "ESTOP" and fields == ("true",)


@given(st.binary(max_size=200))
def test_parse_line_returns_a_sentence_or_a_reason(line):
    result = parse_line(line)
    assert isinstance(result, (Sentence, Rejected))
    if isinstance(result, Rejected):
        assert result.code in ERROR_CODES and result.detail
