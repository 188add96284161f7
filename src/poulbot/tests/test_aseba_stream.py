"""The stream decoder: frames cut into arbitrary chunks, garbage and truncated frames dropped and counted, and
every valid frame after them decoded (the resync heuristic of poulbot.robot.aseba_stream)."""
from __future__ import annotations

import numpy as np
import pytest

from poulbot.robot import aseba_codec as codec
from poulbot.robot.aseba_stream import FrameRules, StreamDecoder

BATTERY, PROXIMITY, STATE = 16, 17, 18
RULES = FrameRules({BATTERY: 4, PROXIMITY: 48, STATE: 8})


def _valid_frames(rng, count):
    frames = []
    for _ in range(count):
        kind = rng.integers(4)
        if kind == 0:
            message = codec.user_event(BATTERY, rng.integers(-32768, 32768, 2), source=1)
        elif kind == 1:
            message = codec.user_event(PROXIMITY, rng.integers(-1, 250, 24), source=1)
        elif kind == 2:
            message = codec.user_event(STATE, rng.integers(-400, 400, 4), source=1)
        else:
            message = codec.Message(1, codec.MessageType.VARIABLES,
                                    codec.pack_words(rng.integers(-32768, 32768, rng.integers(1, 20))))
        frames.append(message)
    return frames


def _feed_in_chunks(decoder, data, rng, max_chunk=40):
    out, position = [], 0
    while position < len(data):
        size = int(rng.integers(1, max_chunk + 1))
        out += decoder.feed(data[position:position + size])
        position += size
    return out + decoder.idle()


def test_frames_split_at_every_byte_are_decoded_whole():
    frames = _valid_frames(np.random.default_rng(1), 30)
    data = b"".join(f.encode() for f in frames)
    decoder = StreamDecoder(RULES)
    out = [m for byte in range(len(data)) for m in decoder.feed(data[byte:byte + 1])]
    assert out == frames[:-1] and decoder.idle() == frames[-1:]
    assert decoder.stats.rejected == 0 and decoder.pending_bytes == 0


def test_a_frame_is_delivered_when_the_next_one_starts_or_the_line_goes_idle():
    decoder = StreamDecoder(RULES)
    frame, second = codec.user_event(BATTERY, [3900, 500], source=1), codec.user_event(STATE, [1, 2, 3, 4])
    assert decoder.feed(frame.encode()) == []
    assert decoder.feed(second.encode()[:5]) == []  # a header's first bytes are not enough
    assert decoder.feed(second.encode()[5:]) == [frame]
    assert decoder.idle() == [second] and decoder.pending_bytes == 0


@pytest.mark.parametrize("seed", range(8))
def test_random_garbage_between_frames_is_counted_and_every_frame_after_it_decoded(seed):
    """A frame followed by garbage cannot be told from a truncated one: it is dropped (unconfirmed) with the
    garbage, unless the garbage can be a header cut short (fewer than 6 bytes that can start one); every frame
    after the garbage is decoded, and every byte dropped is counted."""
    rng = np.random.default_rng(seed)
    frames = _valid_frames(rng, 200)
    data, expected, garbage_runs, dropped_bytes, unconfirmed = b"", [], 0, 0, 0
    for index, frame in enumerate(frames):
        if index > 0 and rng.random() < 0.3:
            garbage = rng.integers(0, 256, int(rng.integers(1, 120)), dtype=np.uint8).tobytes()
            data += garbage
            garbage_runs += 1
            dropped_bytes += len(garbage)
            if not RULES.plausible_prefix(garbage):  # (a few bytes that can start a header: a header cut)
                dropped_bytes += len(expected.pop().encode())
                unconfirmed += 1
        data += frame.encode()
        expected.append(frame)
    decoder = StreamDecoder(RULES)
    out = _feed_in_chunks(decoder, data, rng)
    assert out == expected
    stats = decoder.stats
    assert stats.unconfirmed_frames + stats.truncated_frames == unconfirmed and stats.garbage_runs <= garbage_runs
    assert stats.dropped_bytes == dropped_bytes and stats.frames == len(expected)


def _truncated_stream(rng, count):
    """(pieces, data): valid frames with about one in five cut short (header kept), never two in a row (see
    the decoder's limits); the last ten are whole."""
    pieces, data = [], b""
    for index, frame in enumerate(_valid_frames(rng, count)):
        encoded = frame.encode()
        cut = len(encoded)
        if 0 < index < count - 10 and not pieces[-1][2] and rng.random() < 0.2:
            cut = int(rng.integers(codec.HEADER_SIZE, len(encoded)))
        pieces.append((len(data), frame, cut < len(encoded)))
        data += encoded[:cut]
    return pieces, data


def _expected_decoding(pieces, data):
    """What the decoder's documented rules give: a truncated frame is dropped and counted, except when its
    announced end falls exactly on the start of a later frame (or the end of the stream), which makes it look
    whole: it is then taken as a frame and the frames it covers are lost (no checksum can tell)."""
    boundaries = {start for start, _, _ in pieces} | {len(data)}
    expected, rejected, resume = [], 0, 0
    for start, frame, truncated in pieces:
        if start < resume:
            continue
        if not truncated:
            expected.append(frame)
            continue
        announced_end = start + codec.HEADER_SIZE + len(frame.payload)
        if announced_end in boundaries:
            expected.append(codec.decode_frame(data[start:announced_end]))
            resume = announced_end
        else:
            rejected += 1
    return expected, rejected


@pytest.mark.parametrize("seed", range(8))
def test_truncated_frames_are_counted_and_the_frames_after_them_decoded(seed):
    rng = np.random.default_rng(100 + seed)
    pieces, data = _truncated_stream(rng, 200)
    expected, rejected = _expected_decoding(pieces, data)
    truncated = sum(t for _, _, t in pieces)
    assert rejected >= 0.8 * truncated  # the look-alike case stays the exception
    decoder = StreamDecoder(RULES)
    assert _feed_in_chunks(decoder, data, rng) == expected
    assert decoder.stats.rejected == rejected


def test_a_frame_cut_at_the_end_of_the_stream_is_counted_on_flush():
    decoder = StreamDecoder(RULES)
    assert decoder.feed(codec.user_event(PROXIMITY, [1] * 24).encode()[:20]) == []
    decoder.flush()
    assert decoder.stats.truncated_frames == 1 and decoder.stats.truncated_bytes == 20
    frame = codec.user_event(BATTERY, [1, 2])
    assert decoder.feed(frame.encode()) + decoder.idle() == [frame]


def test_unknown_events_are_garbage_by_default_and_when_allowed_pass_in_sync_but_never_start_a_resync():
    unknown = codec.user_event(200, [1, 2, 3])
    battery = codec.user_event(BATTERY, [1, 2])
    decoder = StreamDecoder(RULES)
    assert decoder.feed(unknown.encode() + battery.encode()) + decoder.idle() == [battery]
    assert decoder.stats.garbage_runs == 1 and decoder.stats.garbage_bytes == len(unknown.encode())
    rules = FrameRules(RULES.event_lengths, accept_unknown_events=True)
    decoder = StreamDecoder(rules)
    assert decoder.feed(unknown.encode() + battery.encode()) + decoder.idle() == [unknown, battery]
    # After garbage (hunting), the same unknown event is skipped as garbage; the known one resyncs.
    decoder = StreamDecoder(rules)
    out = decoder.feed(b"\xff" * 9 + unknown.encode() + battery.encode()) + decoder.idle()
    assert out == [battery] and decoder.stats.garbage_runs == 1


# --- the robot's own traffic under the bridge's table (issue 21: 50 truncated frames gave 14 phantoms) ------

def _robot_traffic(rng, count):
    """What a robot sends the bridge, under the reference table: battery, proximity, state, the heartbeat,
    node presence; in plausible values."""
    from poulbot.robot.aseba_table import load_table
    from test.helpers.ros_testing import ROOT

    table = load_table(ROOT / "poulbot_behavior" / "config" / "aseba_table.yaml")
    frames = []
    for _ in range(count):
        kind = rng.integers(5)
        if kind == 0:
            message = table.encode("battery", voltage=rng.uniform(3.3, 4.2), percentage=rng.uniform(0, 1))
        elif kind == 1:
            ranges = [np.inf if rng.random() < 0.3 else rng.uniform(0.0, 0.25) for _ in range(24)]
            message = table.encode("proximity", ranges=ranges)
        elif kind == 2:
            message = table.encode("robot_state", behavior=rng.integers(4), motors_enabled=rng.integers(2),
                                   left=rng.uniform(-0.3, 0.3), right=rng.uniform(-0.3, 0.3))
        elif kind == 3:
            message = table.encode("heartbeat", count=rng.integers(-32768, 32768), speed_limit=rng.uniform(0, 0.5),
                                   watchdog_stops=rng.integers(0, 100))
        else:
            message = codec.Message(0, codec.MessageType.NODE_PRESENT, codec.pack_words([5]))
        frames.append(codec.Message(table.node_id, message.type, message.payload))
    return table.frame_rules(), frames


def _decode_all(rules, data, rng):
    decoder = StreamDecoder(rules)
    out = _feed_in_chunks(decoder, data, rng)
    decoder.flush()
    return decoder, out


@pytest.mark.parametrize("seed", range(6))
def test_truncated_robot_frames_give_no_phantom_message_and_every_drop_is_counted(seed):
    """50 truncated frames among the robot's traffic (cut anywhere, header included): before issue 21 about 10
    of them came out as messages with the next frames' bytes in their payload; now none does, each is counted,
    and the whole frames around them are decoded."""
    rng = np.random.default_rng(300 + seed)
    rules, frames = _robot_traffic(rng, 100)
    data, whole = b"", []
    for index, frame in enumerate(frames):
        encoded = frame.encode()
        if index % 2 == 0:
            data += encoded[:int(rng.integers(1, len(encoded)))]
        else:
            data += encoded
            whole.append(frame)
    decoder, out = _decode_all(rules, data, rng)
    assert [m for m in out if m not in whole] == []  # no phantom
    assert len(out) >= 0.9 * len(whole)  # (a whole frame whose successor is cut inside its header goes too)
    stats = decoder.stats
    assert stats.dropped_bytes + sum(len(m.encode()) for m in out) == len(data)
    assert stats.rejected >= 50


def test_a_run_of_truncated_robot_frames_gives_almost_no_phantom():
    """The worst case: 50 frames in a row, each cut anywhere. A truncated frame whose announced end falls on a
    header (or on the start of one cut short, then a header), and whose swallowed bytes read as plausible
    values, cannot be told from a whole one: measured 221 in 10,000 frames (2.2 %; 23.5 % before issue 21).
    Interleaved with whole frames as in the test above: 0 in 10,000 (21 % before), 9,967 of the 10,000 whole
    frames decoded."""
    phantoms = 0
    for seed in range(20):
        rng = np.random.default_rng(400 + seed)
        rules, frames = _robot_traffic(rng, 50)
        data = b"".join(f.encode()[:int(rng.integers(1, len(f.encode())))] for f in frames)
        decoder, out = _decode_all(rules, data, rng)
        assert all(rules.plausible_frame(m.encode()) for m in out)
        assert decoder.stats.dropped_bytes + sum(len(m.encode()) for m in out) == len(data)
        phantoms += len(out)
    assert phantoms <= 0.04 * 20 * 50, phantoms
