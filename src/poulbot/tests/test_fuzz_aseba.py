"""Fuzzing the ASEBA side of the robot in-process (Hypothesis; examples from the root conftest's profile):
random and mutated byte streams (the robot's own traffic with flipped, inserted, deleted bytes and cuts) into the
stream decoder, cut into random chunks; random bytes into the codec and the table; random cmd_vel, LED and call
values into the checks the bridge and the simulators share, into the bridge's encoding of what passes, and into
the robot bridge's and the MuJoCo simulator's own callbacks (the nodes in-process, link down).

What must hold: nothing escapes but the documented errors; every message the decoder delivers has a plausible
header for the direction read and a plausible payload; every byte fed is either delivered in a message or
counted as dropped; an unmutated stream comes out whole; every refused command is counted, every accepted one
encodes for the robot and stays within its limits."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis", reason="hypothesis is in requirements.txt: run `make setup`")
from hypothesis import given, strategies as st  # noqa: E402

from poulbot.robot import aseba_codec as codec  # noqa: E402
from poulbot.robot.aseba_stream import StreamDecoder  # noqa: E402
from poulbot.robot.aseba_table import TableError, load_table  # noqa: E402
from poulbot.robot.commands import (KIND_CALL, KIND_CMD_VEL, KIND_LEDS, CommandError, check_call,  # noqa: E402
                                    check_leds, check_twist)
from test.helpers.ros_testing import ROOT  # noqa: E402
from byte_mutations import edits as byte_edits, mutate  # noqa: E402

pytestmark = pytest.mark.fuzz
TABLE = load_table(ROOT / "poulbot_behavior" / "config" / "aseba_table.yaml")
FROM_ROBOT, TO_ROBOT = TABLE.frame_rules("from_robot"), TABLE.frame_rules("to_robot")
NODE = TABLE.node_id


unit = st.floats(0.0, 1.0)


def robot_traffic(seed: int, count: int) -> list[codec.Message]:
    """`count` frames of what a robot sends the bridge, in plausible values (numpy-drawn: cheaper to generate
    than Hypothesis' own lists, which matters for the smoke run's time)."""
    rng = np.random.default_rng(seed)
    frames = []
    for kind in rng.integers(0, 5, count):
        if kind == 0:
            message = TABLE.encode("battery", voltage=rng.uniform(3.0, 4.3), percentage=rng.uniform(0, 1))
        elif kind == 1:
            ranges = np.where(rng.random(24) < 0.3, np.inf, rng.uniform(0.0, 0.25, 24))
            message = TABLE.encode("proximity", ranges=ranges)
        elif kind == 2:
            message = TABLE.encode("robot_state", behavior=rng.integers(4), motors_enabled=rng.integers(2),
                                   left=rng.uniform(-0.3, 0.3), right=rng.uniform(-0.3, 0.3))
        elif kind == 3:
            message = TABLE.encode("heartbeat", count=rng.integers(-32768, 32768), speed_limit=rng.uniform(0, 0.5),
                                   watchdog_stops=rng.integers(0, 100))
        else:
            message = codec.Message(NODE, codec.MessageType.NODE_PRESENT, codec.pack_words([5]))
        frames.append(codec.Message(NODE, message.type, message.payload))
    return frames


traffic = st.builds(robot_traffic, st.integers(0, 2**32 - 1), st.integers(1, 15))
edits = byte_edits(max_size=4)
streams = st.one_of(
    st.binary(max_size=1000),
    st.tuples(traffic, st.lists(edits, min_size=15, max_size=15)).map(  # each frame mutated on its own
        lambda pair: b"".join(mutate(m.encode(), e) for m, e in zip(*pair))),
    st.tuples(traffic.map(lambda frames: b"".join(f.encode() for f in frames)), edits).map(
        lambda pair: mutate(*pair)),
)
chunkings = st.lists(st.integers(1, 300), min_size=1, max_size=20)


def decode(data: bytes, sizes: list[int], rules=FROM_ROBOT, idle_between: bool = False):
    """Fed in chunks of the given sizes (cycled), with an idle() after each if asked; flushed at the end."""
    decoder, out, position, index = StreamDecoder(rules), [], 0, 0
    while position < len(data):
        size = sizes[index % len(sizes)]
        out += decoder.feed(data[position:position + size])
        if idle_between:
            out += decoder.idle()
        position, index = position + size, index + 1
    out += decoder.idle()
    decoder.flush()
    return decoder, out


@given(streams, chunkings, st.booleans())
def test_decoder_delivers_only_plausible_frames_and_counts_every_byte_it_drops(data, sizes, idle_between):
    # From the robot (the bridge's side), and to the robot (what a firmware, or the tests' fake robot, reads).
    for rules in (FROM_ROBOT, TO_ROBOT):
        decoder, out = decode(data, sizes, rules, idle_between)
        for message in out:
            assert rules.plausible_frame(message.encode()), message
        stats = decoder.stats
        assert stats.dropped_bytes + sum(len(m.encode()) for m in out) == len(data)
        assert stats.frames == len(out) and decoder.pending_bytes == 0
        if stats.dropped_bytes:
            assert stats.rejected > 0


@given(traffic, chunkings)
def test_an_unmutated_stream_comes_out_whole(frames, sizes):
    decoder, out = decode(b"".join(f.encode() for f in frames), sizes)
    assert out == frames and decoder.stats.rejected == 0


@given(st.one_of(st.binary(max_size=600), st.tuples(traffic.map(lambda frames: frames[0].encode()), edits).map(
    lambda pair: mutate(*pair))))
def test_codec_and_table_decode_any_bytes_or_say_what_is_wrong(data):
    try:
        message = codec.decode_frame(data)
    except codec.CodecError as error:
        assert str(error)
        return
    assert message.encode() == data
    try:
        event = TABLE.decode(message)
    except TableError as error:
        assert "carries" in str(error)
    else:
        assert event is None or event.name in TABLE.events
    for parse in (codec.parse_variables, codec.parse_node_present):
        try:
            parse(message)
        except codec.CodecError as error:
            assert "not a" in str(error)


# --- commands --------------------------------------------------------------------------------------------

anything = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-2.0, 2.0),
                     st.sampled_from([0.0, 1.0, -0.0, 1e-300, 32.767, 32.768, 40.0, 1e39]))
in_unit = st.one_of(unit, anything)


def colour(r, g, b):
    return SimpleNamespace(r=r, g=g, b=b, a=1.0)


led_patterns = st.builds(
    lambda base, overrides, count, intensity, blink: SimpleNamespace(
        pattern_name="p", intensity=intensity, blink_period_s=blink,
        colors=[overrides.get(i, base) for i in range(count)]),
    st.builds(colour, in_unit, in_unit, in_unit),
    st.dictionaries(st.integers(0, 71), st.builds(colour, in_unit, in_unit, in_unit), max_size=3),
    st.one_of(st.just(72), st.integers(0, 80)),
    in_unit, st.one_of(st.floats(0.0, 32.767), anything))
calls = st.builds(
    lambda action, sound, f, d, rate, reps, volume: SimpleNamespace(
        action=action, sound_name=sound, frequency_hz=f, duration_s=d, repetition_rate_hz=rate, repetitions=reps,
        volume=volume),
    st.one_of(st.just(0), st.just(1), st.integers(0, 255)), st.sampled_from([*TABLE.sounds, "", "bark"]),
    st.one_of(st.floats(0.0, 20_000.0), anything), st.one_of(st.floats(0.0, 32.767), anything),
    st.one_of(st.floats(0.0, 100.0), anything), st.one_of(st.integers(0, 40_000), st.integers(0, 2**32 - 1)),
    in_unit)


@given(anything, anything, st.floats(0.0, 0.5), st.floats(0.0, 10.0))
def test_twist_is_clamped_when_finite_and_refused_otherwise(linear, angular, max_linear, max_angular):
    from poulbot.robot.wheels import cap_wheels, twist_to_wheels

    try:
        v, w = check_twist(linear, angular, max_linear, max_angular)
    except CommandError as error:
        assert error.kind == KIND_CMD_VEL and not (math.isfinite(linear) and math.isfinite(angular))
        return
    assert abs(v) <= max_linear and abs(w) <= max_angular
    left, right = cap_wheels(*twist_to_wheels(v, w, 0.12), 0.3)
    TABLE.encode("set_speed", left=left, right=right)  # what the bridge sends: always encodable


@given(led_patterns)
def test_led_patterns_are_refused_or_encode_for_every_ring(pattern):
    try:
        rgb, intensity, blink_s = check_leds(pattern)
    except CommandError as error:
        assert error.kind == KIND_LEDS and "message ignored" in str(error)
        return
    assert len(rgb) == 72 and all(0 <= c <= 1 for triple in rgb for c in triple) and 0 <= intensity <= 1
    for ring in range(3):
        values = [c * intensity for triple in rgb[ring * 24:(ring + 1) * 24] for c in triple]
        TABLE.encode("set_leds", ring=ring, blink_period=blink_s, rotation=0.0, rgb=values)


@given(calls)
def test_calls_are_refused_or_encode(call):
    try:
        play = check_call(call)
    except CommandError as error:
        assert error.kind == KIND_CALL and str(error)
        return
    assert play == (call.action == 0)
    if play:
        TABLE.encode("play_call", sound=0, frequency=call.frequency_hz, duration=call.duration_s,
                     repetition_rate=call.repetition_rate_hz, repetitions=call.repetitions, volume=call.volume)


# --- the nodes' own callbacks, in-process --------------------------------------------------------------------

@pytest.fixture(scope="module")
def nodes():
    import socket

    import rclpy
    from rclpy.parameter import Parameter

    from poulbot_behavior.robot_bridge_node import RobotBridgeNode
    from poulbot_sim.mujoco_sim_node import MujocoSimNode

    context = rclpy.Context()
    rclpy.init(context=context)
    unused = socket.socket()
    unused.bind(("127.0.0.1", 0))  # bound, never listening: the link stays down
    bridge = RobotBridgeNode(context=context, parameter_overrides=[
        Parameter("port_url", value=f"socket://127.0.0.1:{unused.getsockname()[1]}")])
    sim = MujocoSimNode(context=context, parameter_overrides=[Parameter("publish_images", value=False),
                                                              Parameter("chick_count", value=0)])
    yield bridge, sim
    bridge.close()
    bridge.destroy_node()
    sim.close()
    sim.destroy_node()
    unused.close()
    context.try_shutdown()


def _messages(pattern, call, linear, angular):
    from geometry_msgs.msg import Twist
    from poulbot_msgs.msg import LedPattern, SoundCall
    from std_msgs.msg import ColorRGBA

    def f32(value):  # what survives a float32 field (the message's own setters accept any float)
        return value if not math.isfinite(value) or abs(value) <= 3.4e38 else math.copysign(math.inf, value)

    made = {}  # one ColorRGBA per distinct colour (most of the 72 are the same)
    colors = [made.setdefault(id(c), ColorRGBA(r=f32(c.r), g=f32(c.g), b=f32(c.b), a=1.0))
              for c in pattern.colors[:72]]
    colors += [ColorRGBA()] * (72 - len(colors))
    led = LedPattern(pattern_name="p", intensity=f32(pattern.intensity), blink_period_s=f32(pattern.blink_period_s),
                     colors=colors)
    sound = SoundCall(action=call.action, sound_name=call.sound_name, frequency_hz=f32(call.frequency_hz),
                      duration_s=f32(call.duration_s), repetition_rate_hz=f32(call.repetition_rate_hz),
                      repetitions=call.repetitions, volume=f32(call.volume))
    twist = Twist()
    twist.linear.x, twist.angular.z = linear, angular
    return led, sound, twist


@given(led_patterns, calls, anything, anything)
def test_the_bridge_and_simulator_callbacks_refuse_and_count_or_obey(nodes, pattern, call, linear, angular):
    from poulbot.tooling.node_health import health_of

    bridge, sim = nodes
    robot_id = next(iter(sim.arena.robots))
    led, sound, twist = _messages(pattern, call, linear, angular)
    for callback, message in ((bridge._on_leds, led), (bridge._on_call, sound), (bridge._on_cmd_vel, twist)):
        refused_before, dropped_before = health_of(bridge).refusals.total, bridge.counts["commands_dropped"]
        callback(message)
        # Link down: a command is either refused (counted) or accepted and then dropped (counted).
        assert (health_of(bridge).refusals.total - refused_before) + \
            (bridge.counts["commands_dropped"] - dropped_before) >= 1
    for callback, message in ((sim._on_leds, led), (sim._on_call, sound), (sim._on_cmd_vel, twist)):
        refused_before = health_of(sim).refusals.total
        callback(robot_id, message)
        refused = health_of(sim).refusals.total - refused_before
        if message is led:
            assert refused or sim.arena.robots[robot_id].led_intensity == pytest.approx(led.intensity)
    sim.arena.step_control()
    assert np.all(np.isfinite(sim.arena.robot_poses()))
