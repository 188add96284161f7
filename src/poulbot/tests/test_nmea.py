"""The NMEA stream without ROS: sentence formatting and checksums (recomputed here independently), SwisTrack's two
$PARTICLE field orders, the checked parser on SwisTrack's own Particles.txt, and the TCP server core (per-client
queues, slow clients, $SUBSCRIBE, authentication) with real sockets."""
from __future__ import annotations

import functools
import math
import operator
import socket
import time
from pathlib import Path

import pytest

from poulbot.monitor.nmea import (MAX_LINE_BYTES, Particle, SentenceParser, StepReader, parse_particle,
                                  particle_sentence, read_steps, record_sentence, sentence, step_sentences)
from poulbot.monitor.nmea_client import NmeaClient
from poulbot.monitor.nmea_server import NmeaServer
from test.helpers.ros_testing import wait_for

PARTICLES_TXT = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "swistrack-particles" / "Particles.txt"


def independent_checksum_ok(line: bytes) -> bool:
    """The framing rule written out again: `$body*HH\\r\\n`, HH = XOR of body's bytes, upper-case hex."""
    assert line.startswith(b"$") and line.endswith(b"\r\n"), line
    body, hexdigits = line[1:-2].rsplit(b"*", 1)
    return hexdigits == b"%02X" % functools.reduce(operator.xor, body, 0)


def test_checksum_matches_the_textbook_nmea_example():
    # The GPGGA example of the NMEA 0183 literature, whose checksum is 47.
    line = sentence("GPGGA", "123519", "4807.038", "N", "01131.000", "E", "1", "08", "0.9", "545.4", "M", "46.9",
                    "M", "", "")
    assert line == b"$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n"


def test_fields_are_printed_in_the_c_locale_and_text_cannot_break_the_framing():
    line = sentence("X", 1.0, 2, -0.0000004, math.nan, True, "a,b$c*d\r\ne")
    assert independent_checksum_ok(line)
    assert line.startswith(b"$X,1.000000,2,-0.000000,nan,true,a;b c d  e*")
    assert SentenceParser().feed(line)[0].fields == ("1.000000", "2", "-0.000000", "nan", "true", "a;b c d  e")
    with pytest.raises(ValueError, match="missing fields"):
        record_sentence("ROBOTID", particle_id=3)


def test_classic_and_4_2_field_orders():
    p = Particle(7, 512.25, 384.5, 1.25, 1.5, 2.75, area_m2=0.0012, compactness=math.nan)
    classic = particle_sentence(p, "classic")
    new = particle_sentence(p, "4.2")
    assert classic.split(b"*")[0] == b"$PARTICLE,7,512.250000,384.500000,1.250000,1.500000,2.750000"
    assert new.split(b"*")[0] == b"$PARTICLE,7,512.250000,384.500000,1.500000,2.750000,0.001200,1.250000,nan"
    for line, order in ((classic, "classic"), (new, "4.2")):
        assert independent_checksum_ok(line)
        back = parse_particle(SentenceParser().feed(line)[0], order)
        assert (back.id, back.x_px, back.y_px, back.orientation_rad, back.x_m, back.y_m) == (7, 512.25, 384.5, 1.25,
                                                                                             1.5, 2.75)
    with pytest.raises(ValueError, match="field order"):
        particle_sentence(p, "3.0")


def test_a_step_is_framed_and_names_its_robots():
    particles = [Particle(1, 10.0, 20.0, 0.1, 0.5, 0.6), Particle(1_000_000, 30.0, 40.0, -1.0, 1.5, 1.6)]
    items = step_sentences(42, particles, robot_ids={1_000_000: "poulbot1"})
    assert [name for name, _ in items] == ["STEP_START", "FRAMENUMBER", "PARTICLE", "PARTICLE", "ROBOTID",
                                           "STEP_STOP"]
    assert all(independent_checksum_ok(data) for _, data in items)
    [step] = StepReader().feed(SentenceParser().feed(b"".join(data for _, data in items)))
    assert step.frame_number == 42 and step.robot_ids == {1_000_000: "poulbot1"}
    assert [(p.id, p.x_m, p.y_m) for p in step.particles] == [(1, 0.5, 0.6), (1_000_000, 1.5, 1.6)]


@pytest.mark.skipif(not PARTICLES_TXT.exists(), reason=f"SwisTrack fixture missing: {PARTICLES_TXT} "
                    "(../shared/data/swistrack-particles, see its README)")
def test_the_parser_reads_swistracks_particles_txt():
    data = PARTICLES_TXT.read_bytes()
    # What the file holds, read naively line by line (it mixes LF and CRLF line ends and has no checksums).
    expected = {}
    frame = None
    for line in data.decode().splitlines():
        fields = line.strip().lstrip("$").split(",")
        if fields[0] == "FRAMENUMBER":
            frame = int(fields[1])
            expected[frame] = []
        elif fields[0] == "PARTICLE":
            expected[frame].append((int(fields[1]), float(fields[4]), float(fields[5]), float(fields[6])))
    parser = SentenceParser()
    chunks = [data[i:i + 1000] for i in range(0, len(data), 1000)]  # lines cut anywhere
    steps = list(read_steps(chunks, "classic", parser))
    assert len(steps) == 1032 and [s.frame_number for s in steps] == list(range(1, 1033))
    assert {len(s.particles) for s in steps} == {10}
    assert {s.frame_number: [(p.id, p.orientation_rad, p.x_m, p.y_m) for p in s.particles] for s in steps} == expected
    assert parser.counts.dropped == 0 and parser.counts.without_checksum == parser.counts.sentences == 3 * 1032 + 10320
    # Byte by byte gives the same sentences.
    head = data[:3000]
    one_by_one = SentenceParser()
    assert [s for i in range(len(head)) for s in one_by_one.feed(head[i:i + 1])] == SentenceParser().feed(head)


def test_bad_lines_are_dropped_and_counted_without_unbounded_buffering():
    good = sentence("PARTICLE", 1, 0.0, 0.0, 0.5, 1.0, 2.0)
    corrupt = bytearray(good)
    corrupt[12] ^= 0x01  # one flipped bit in a field: the checksum no longer matches
    parser = SentenceParser()
    out = parser.feed(b"noise without dollar\r\n" + bytes(corrupt) + b"$A,1*ZZ\r\n$\xff\xfe*01\r\n" + good
                      + b"$NOCHECK,1\n")
    assert [s.name for s in out] == ["PARTICLE", "NOCHECK"] and not out[1].checksummed
    assert (parser.counts.bad_checksum, parser.counts.malformed) == (1, 3)
    # A megabyte without a line end is dropped as it comes, and the line after it is read.
    for _ in range(256):
        assert parser.feed(b"x" * 4096) == []
        assert len(parser._buffer) <= MAX_LINE_BYTES
    assert [s.name for s in parser.feed(b"tail of the long line\n" + good)] == ["PARTICLE"]
    assert parser.counts.too_long == 1


# --- the server core -------------------------------------------------------------------------------------------
def frame(n: int, count: int = 30):
    return step_sentences(n, [Particle(i, 10.0 * i, 5.0 * i, 0.01 * n, 0.1 * i, 0.01 * n) for i in range(count)])


def test_a_stuck_client_loses_its_oldest_steps_then_is_disconnected_while_a_reader_gets_everything():
    with NmeaServer(port=0, queue_sentences=200, write_timeout_s=1.0, send_buffer_bytes=16384) as server:
        stuck = socket.socket()
        stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # fills at once; never read
        stuck.connect(("127.0.0.1", server.port))
        reader = NmeaClient(port=server.port, timeout_s=10.0)
        wait_for(lambda: server.stats().connected == 2, 5.0, "two clients")
        received = []
        slowest_broadcast_s = 0.0
        steps = reader.steps()
        for n in range(1, 301):
            start = time.perf_counter()
            server.broadcast(frame(n))
            slowest_broadcast_s = max(slowest_broadcast_s, time.perf_counter() - start)
            received.append(next(steps).frame_number)  # the reader keeps up, step by step
        wait_for(lambda: server.stats().closed_slow == 1, 10.0, "the stuck client's disconnection")
        stats = server.stats()
        reader.close()
    assert received == list(range(1, 301))
    assert stats.dropped_sentences > 0 and stats.connected == 1 and stats.clients[0].dropped_sentences == 0
    assert slowest_broadcast_s < 0.05, slowest_broadcast_s
    # The stuck client's bytes end with whole steps, then the connection is cut (what it got is still valid).
    stuck.settimeout(5.0)
    data = b""
    while chunk := stuck.recv(65536):
        data += chunk
    stuck.close()
    parser = SentenceParser()
    got = list(read_steps([data], parser=parser))
    assert parser.counts.bad_checksum == 0 and got and len(got) < 300
    assert [s.frame_number for s in got] == sorted(s.frame_number for s in got)


def test_subscribe_filters_and_control_needs_the_token():
    calls = []
    with NmeaServer(port=0, token="s3cret", on_control=lambda c, a, reply: (calls.append((c, a)),
                                                                            reply(True, f"{c} done"))) as server:
        with NmeaClient(port=server.port) as client:
            client.subscribe("FRAMENUMBER", "event")
            assert client.next_reply("SUBSCRIBE").fields == ("SUBSCRIBE", "EVENT;FRAMENUMBER")
            client.send("RUN", "false")
            error = client.next_reply("RUN")
            assert error.name == "ERROR" and error.fields[0] == "unauthenticated" and not calls
            client.authenticate("wrong")
            assert client.next_reply("AUTH").fields[0] == "bad_token"
            client.authenticate("s3cret")
            assert client.next_reply("AUTH").name == "OK"
            client.send("RUN", "maybe")
            assert client.next_reply("RUN").fields[0] == "bad_argument" and not calls
            client.send("RUN", "false")
            assert client.next_reply("RUN").fields == ("RUN", "RUN done") and calls == [("RUN", ("false",))]
            client.send("STEP")
            assert client.next_reply("STEP").fields[0] == "unsupported"
            client.send("FLY")
            assert client.next_reply("FLY").fields[0] == "unknown_command"
            server.broadcast(frame(9, count=2))
            server.broadcast([("EVENT", sentence("EVENT", "x"))])
            names = [next(client.sentences()).name for _ in range(2)]
            assert names == ["FRAMENUMBER", "EVENT"]


def test_three_wrong_tokens_close_the_connection_and_no_token_file_disables_control():
    with NmeaServer(port=0, token="abc", on_control=lambda *a: None) as server:
        with NmeaClient(port=server.port, timeout_s=5.0) as client:
            for _ in range(3):
                client.authenticate("guess")
            names = [s.fields[0] for s in client.sentences()]  # ends when the server closes
            assert names == ["bad_token"] * 3
    with NmeaServer(port=0, token=None, on_control=lambda *a: None) as server:
        with NmeaClient(port=server.port) as client:
            client.authenticate("")
            assert client.next_reply("AUTH").fields[0] == "control_disabled"
            client.send("STOP")
            assert client.next_reply("STOP").fields[0] == "control_disabled"


def test_a_port_in_use_is_a_clear_error():
    with NmeaServer(port=0) as server:
        with pytest.raises(OSError, match="another server"):
            NmeaServer(port=server.port).start()


# --- issue 21: guessing, idle slots, garbage floods, the emergency stop ------------------------------------------
def read_until_closed(sock: socket.socket, timeout_s: float = 10.0) -> list:
    """Every sentence the server sends until it closes the connection (TimeoutError if it never does)."""
    sock.settimeout(timeout_s)
    parser, out = SentenceParser(), []
    while True:
        try:
            chunk = sock.recv(65536)
        except socket.timeout:
            raise TimeoutError(f"the server did not close the connection within {timeout_s} s") from None
        except ConnectionResetError:
            return out
        if not chunk:
            return out
        out += parser.feed(chunk)


def test_two_thousand_guesses_on_one_socket_get_three_checked_then_the_connection_is_closed_at_once():
    # Before: the close came 0.2 s after the third failure, and every guess sent meanwhile was checked (2,000).
    with NmeaServer(port=0, token="right-token", on_control=lambda *a: None) as server:
        sock = socket.create_connection(("127.0.0.1", server.port))
        sock.sendall(b"".join(sentence("AUTH", f"guess{i}") for i in range(2000)) + sentence("AUTH", "right-token"))
        replies = read_until_closed(sock)
        sock.close()
        assert [(s.name, s.fields[0]) for s in replies] == [("ERROR", "bad_token")] * 3, replies[:5]
        assert "closing" in replies[-1].fields[2]
        assert server.refusal_counts() == {"bad_token": 3}


def test_reconnecting_keeps_the_address_s_failures_and_the_delay_doubles():
    # Before: each new connection had 3 fresh tries (444 guesses in 10 s by reconnecting).
    with NmeaServer(port=0, token="right-token", on_control=lambda *a: None, auth_base_delay_s=0.5,
                    auth_max_delay_s=4.0) as server:
        def attempt(token: str) -> list:
            sock = socket.create_connection(("127.0.0.1", server.port))
            sock.sendall(sentence("AUTH", token))
            sock.settimeout(10.0)
            parser = SentenceParser()
            while True:  # the first reply
                got = parser.feed(sock.recv(65536))
                if got:
                    break
            closed = False
            sock.settimeout(0.3)
            try:
                closed = sock.recv(65536) == b""
            except socket.timeout:
                pass
            except ConnectionResetError:
                closed = True
            sock.close()
            return [got[0].fields[0], closed, got[0].fields[2]]

        assert attempt("guess1")[:2] == ["bad_token", False]
        assert attempt("guess2")[:2] == ["bad_token", False]
        code, closed, message = attempt("guess3")  # the third, on a third connection: closed at once
        assert (code, closed) == ("bad_token", True) and "next try in 0.5 s" in message
        # Even the right token is not checked before the delay is over.
        code, closed, message = attempt("right-token")
        assert (code, closed) == ("rate_limited", True) and "try again in" in message
        # A loop of reconnections gets one checked guess per delay, the delay doubling up to its cap.
        checked, start = 3, time.monotonic()
        delays = []
        while time.monotonic() - start < 3.0:
            code, closed, message = attempt(f"guess{checked + 1}")
            assert closed
            if code == "bad_token":
                checked += 1
                delays.append(float(message.split("next try in ")[1].split(" ")[0]))
        assert delays[:3] == [1.0, 2.0, 4.0][:len(delays)] and delays, delays
        assert checked <= 3 + 4  # 0.5 + 1 + 2 s of delays fit in 3 s of trying (plus the one that starts each)
        counts = server.refusal_counts()
        assert counts["bad_token"] == checked and counts["rate_limited"] >= 1


def test_idle_sockets_cannot_lock_a_new_client_out_and_subscribed_viewers_keep_their_slots():
    # Before: 32 idle sockets held every slot and a new client got "server full".
    with NmeaServer(port=0, max_clients=32) as server:
        viewer = NmeaClient(port=server.port, timeout_s=10.0)
        viewer.subscribe()
        assert viewer.next_reply("SUBSCRIBE").name == "OK"
        idle = [socket.create_connection(("127.0.0.1", server.port)) for _ in range(40)]
        wait_for(lambda: server.stats().accepted == 41, 10.0, "the 40 idle connections")
        with NmeaClient(port=server.port, timeout_s=10.0) as newcomer:
            newcomer.subscribe("FRAMENUMBER")
            assert newcomer.next_reply("SUBSCRIBE").name == "OK"
            server.broadcast(frame(7, count=2))
            assert next(newcomer.sentences()).fields == ("7",)
            assert next(viewer.steps()).frame_number == 7  # never evicted: it sent a sentence
            stats = server.stats()
        assert stats.evicted >= 40 - 24 and server.refusal_counts()["evicted_idle"] == stats.evicted
        assert stats.connected <= 32
        viewer.close()
        for sock in idle:
            sock.close()


def test_a_silent_connection_times_out_while_a_reader_of_the_stream_and_a_subscriber_stay():
    with NmeaServer(port=0, idle_timeout_s=0.5) as server:
        silent = socket.create_connection(("127.0.0.1", server.port))
        subscriber = NmeaClient(port=server.port, timeout_s=10.0)
        subscriber.subscribe("EVENT")
        assert subscriber.next_reply("SUBSCRIBE").name == "OK"
        replies = read_until_closed(silent)
        assert [(s.name, s.fields[0]) for s in replies] == [("ERROR", "idle_timeout")]
        reader = NmeaClient(port=server.port, timeout_s=10.0)  # SwisTrack's way: connects and only reads
        wait_for(lambda: server.stats().connected == 2, 5.0, "the reader's connection")
        steps = reader.steps()
        for n in range(1, 16):  # 1.5 s of stream: three idle timeouts
            server.broadcast(frame(n, count=1))
            assert next(steps).frame_number == n
            time.sleep(0.1)  # the stream's pace
        assert server.stats().connected == 2 and server.refusal_counts() == {"idle_timeout": 1}
        reader.close()
        subscriber.close()


def test_garbage_floods_are_refused_by_kind_and_counted_and_the_server_goes_on():
    import random

    rng = random.Random(21)
    with NmeaServer(port=0, token="right-token", on_control=lambda *a: None) as server:
        sock = socket.create_connection(("127.0.0.1", server.port))
        good = sentence("SUBSCRIBE", "EVENT")
        flood = [b"\xff\xfe\x00garbage\r\n", "$é,ü\r\n".encode("latin-1"), b"$A,\x01\x02\r\n",
                 good[:-4] + b"00\r\n", b"$" + b"x" * 10_000 + b"\n"]
        sock.sendall(b"".join(flood) + good)  # five refused, then a valid sentence
        sock.sendall(bytes(rng.getrandbits(8) for _ in range(300_000)).replace(b"$", b"\n"))
        replies = read_until_closed(sock)  # closed after 100 refused lines in a row
        sock.close()
        codes = [s.fields[0] for s in replies if s.name == "ERROR"]
        assert codes[:5] == ["malformed", "malformed", "malformed", "bad_checksum", "line_too_long"]
        assert replies[5].name == "OK" and codes[-1] == "too_many_errors"
        counts = server.refusal_counts()
        assert counts["too_many_errors"] == 1 and sum(counts.values()) == len(codes)
        with NmeaClient(port=server.port) as client:  # the server goes on
            client.subscribe()
            assert client.next_reply("SUBSCRIBE").name == "OK"


def test_estop_engages_without_a_token_and_releasing_needs_it():
    calls = []

    def on_control(command, fields, reply):
        calls.append((command, fields))
        reply(True, f"{command} {','.join(fields)} done")

    with NmeaServer(port=0, token="right-token", on_control=on_control) as server:
        with NmeaClient(port=server.port) as client:
            client.send("ESTOP")
            assert client.next_reply("ESTOP").name == "OK" and calls == [("ESTOP", ("true",))]
            client.send("ESTOP", "TRUE")
            assert client.next_reply("ESTOP").name == "OK" and calls[-1] == ("ESTOP", ("true",))
            client.send("ESTOP", "maybe")
            assert client.next_reply("ESTOP").fields[0] == "bad_argument"
            client.send("ESTOP", "false")
            assert client.next_reply("ESTOP").fields[0] == "unauthenticated" and len(calls) == 2
            client.authenticate("right-token")
            assert client.next_reply("AUTH").name == "OK"
            client.send("ESTOP", "false")
            assert client.next_reply("ESTOP").name == "OK" and calls[-1] == ("ESTOP", ("false",))
    calls.clear()
    with NmeaServer(port=0, token=None, on_control=on_control) as server:  # control disabled: the stop still works
        with NmeaClient(port=server.port) as client:
            assert client.emergency_stop().name == "OK" and calls == [("ESTOP", ("true",))]
            assert client.emergency_stop(False).fields[0] == "control_disabled" and len(calls) == 1
    with NmeaServer(port=0) as server:  # no behaviour node behind it: the client is told the stop did not happen
        with NmeaClient(port=server.port) as client:
            client.send("ESTOP")
            error = client.next_reply("ESTOP")
            assert error.fields[0] == "failed" and "NOT" in error.fields[2]
