"""ASEBA codec, event table and wheel speeds: bytes on the wire, SI units in and out, bad tables refused."""
from __future__ import annotations

import math
import struct
from pathlib import Path

import pytest
import yaml

from poulbot.robot import aseba_codec as codec
from poulbot.robot.aseba_table import TableError, check_bridge_events, load_table, table_from_dict
from poulbot.robot.wheels import cap_wheels, twist_to_wheels, wheels_to_twist

TABLE_PATH = Path(__file__).resolve().parents[3] / "poulbot_behavior" / "config" / "aseba_table.yaml"


@pytest.fixture(scope="module")
def table():
    return load_table(TABLE_PATH)


def test_user_event_frame_is_little_endian_length_source_type_then_int16_words():
    frame = codec.user_event(3, [100, -200, 0x7FFF], source=7).encode()
    assert frame == struct.pack("<HHHhhh", 6, 7, 3, 100, -200, 0x7FFF)
    message = codec.decode_frame(frame)
    assert (message.source, message.type, message.signed_words) == (7, 3, (100, -200, 0x7FFF))
    assert message.is_user_event


def test_system_messages_carry_their_fields_in_order():
    assert codec.get_variables(1, 2, 5).encode() == struct.pack("<HHHHHH", 6, 0, 0xA00B, 1, 2, 5)
    assert codec.set_variables(1, 2, [11, -22]).encode() == struct.pack("<HHHHHhh", 8, 0, 0xA00C, 1, 2, 11, -22)
    assert codec.list_nodes().encode() == struct.pack("<HHHH", 2, 0, 0xA011, 5)
    variables = codec.parse_variables(codec.decode_frame(struct.pack("<HHHHhh", 6, 1, 0x9005, 2, 11, -22)))
    assert (variables.node_id, variables.start, variables.values) == (1, 2, (11, -22))
    assert codec.parse_node_present(codec.decode_frame(struct.pack("<HHHH", 2, 1, 0x900C, 5))) == (1, 5)


@pytest.mark.parametrize("bad, problem", [
    (lambda: codec.user_event(0x8000, []), "0..32767"),
    (lambda: codec.user_event(1, [70000]), "16-bit word"),
    (lambda: codec.decode_frame(b"\x04\x00\x00"), "shorter than the 6-byte header"),
    (lambda: codec.decode_frame(struct.pack("<HHHh", 4, 0, 1, 5)), "announces 4 payload bytes, frame has 2"),
    (lambda: codec.Message(0, 1, bytes(600)), "exceeds ASEBA's 516"),
    (lambda: codec.parse_variables(codec.user_event(1, [1])), "not a VARIABLES message"),
    (lambda: codec.pack_words([float("nan")]), "not a 16-bit word"),
])
def test_malformed_values_and_frames_are_refused_with_the_reason(bad, problem):
    with pytest.raises(codec.CodecError, match=problem):
        bad()


def test_table_encodes_si_values_as_scaled_words(table):
    check_bridge_events(table)
    message = table.encode("set_speed", left=0.1234, right=-0.05)
    assert message.type == table.event("set_speed").id and message.signed_words == (123, -50)
    colours = [1.0, 0.5, 0.0] * 24  # 5 bits a channel, r g b high to low in one word
    message = table.encode("set_leds", ring=2, blink_period=0.25, rotation=-0.5, rgb=colours)
    assert message.signed_words == (2, 250, -500, *([(31 << 10) | (16 << 5)] * 24))
    decoded = table.decode(codec.Message(1, message.type, message.payload)).values["rgb"]
    assert decoded == pytest.approx(colours, abs=0.5 / 31)


def test_packed_values_outside_their_bits_are_refused(table):
    with pytest.raises(TableError, match=r"set_leds.rgb: packed values must lie in \[0, 1\] \(5 bits"):
        table.encode("set_leds", ring=0, blink_period=0.0, rotation=0.0, rgb=[1.2] + [0.0] * 71)


def test_table_decodes_robot_events_to_si_units_and_no_reading_to_inf(table):
    ranges_mm = [-1] * 24
    ranges_mm[3] = 42
    decoded = table.decode(codec.user_event(table.event("proximity").id, ranges_mm, source=1))
    assert decoded.name == "proximity" and decoded.source == 1
    assert decoded.values["ranges"][3] == pytest.approx(0.042) and math.isinf(decoded.values["ranges"][0])
    battery = table.decode(codec.user_event(table.event("battery").id, [3912, 640]))
    assert battery.values == {"voltage": pytest.approx(3.912), "percentage": pytest.approx(0.64)}
    assert table.decode(codec.user_event(999, [1])) is None
    with pytest.raises(TableError, match="carries 2 words"):
        table.decode(codec.user_event(table.event("battery").id, [1]))


def test_values_that_do_not_fit_the_table_are_refused_with_the_range(table):
    with pytest.raises(TableError, match=r"set_speed.left = 40 .* values must lie in \[-32.768, 32.767\]"):
        table.encode("set_speed", left=40.0, right=0.0)
    with pytest.raises(TableError, match="takes 72 value"):
        table.encode("set_leds", ring=0, blink_period=0.0, rotation=0.0, rgb=[0.0] * 3)
    with pytest.raises(TableError, match="takes 72 values, got the single value 0.5"):
        table.encode("set_leds", ring=0, blink_period=0.0, rotation=0.0, rgb=0.5)
    with pytest.raises(TableError, match=r"takes arguments \['left', 'right'\]"):
        table.encode("set_speed", left=0.0)
    with pytest.raises(TableError, match="no 'none' value"):
        table.encode("set_speed", left=math.nan, right=0.0)


def _doc():
    return yaml.safe_load(TABLE_PATH.read_text())


@pytest.mark.parametrize("edit, problem", [
    (lambda d: d["events"]["battery"].update(id=0), r"event ids must be 0, 1, 2... in the order the events are "
                                                    r"listed .* got \[0, 1, 2, 3, 4, 0, 6, 7, 8\]"),
    (lambda d: d["events"]["battery"].update(id=40000), r"events.battery.id must be an integer in \[0, 32767\]"),
    (lambda d: d["events"]["battery"].update(direction="up"), "direction must be one of to_robot, from_robot"),
    (lambda d: d["events"]["battery"]["args"][0].update(scale=0), "scale must be a positive number"),
    (lambda d: d["events"]["battery"]["args"][0].update(colour=1), "unknown keys"),
    (lambda d: d.update(node_id="one"), r"node_id must be an integer in \[1, 65534\]"),
    (lambda d: d["variables"].update(speed_limit={"address": -1}), r"address must be an integer in \[0, 65535\]"),
    (lambda d: d["events"]["set_leds"]["args"][3].update(count=71), r"multiple of pack \(3\)"),
    (lambda d: d["constants"].update(TICK_MS=1.5), r"constants.TICK_MS must be an integer"),
    (lambda d: d["events"]["battery"]["args"][0].update(range=[5, 1]),
     r"battery.args\[0\].range must be \[low, high\]"),
    (lambda d: d["events"]["battery"]["args"][0].update(range=[0, ".nan"]),
     r"battery.args\[0\].range must be \[low, high\]"),
])
def test_malformed_tables_are_refused_naming_the_entry(edit, problem):
    doc = _doc()
    edit(doc)
    with pytest.raises(TableError, match=problem):
        table_from_dict(doc, "t.yaml")


def test_the_bridge_refuses_a_table_without_its_events_or_arguments(tmp_path):
    doc = _doc()
    del doc["events"]["heartbeat"]  # (the last: the others keep their ids)
    with pytest.raises(TableError, match="no event 'heartbeat'"):
        check_bridge_events(table_from_dict(doc))
    doc = _doc()
    del doc["events"]["proximity"]
    for later in ("robot_state", "heartbeat"):
        doc["events"][later]["id"] -= 1
    with pytest.raises(TableError, match="no event 'proximity'"):
        check_bridge_events(table_from_dict(doc))
    doc = _doc()
    doc["events"]["set_speed"]["args"].reverse()
    with pytest.raises(TableError, match=r"set_speed must have arguments \['left', 'right'\] in this order"):
        check_bridge_events(table_from_dict(doc))
    with pytest.raises(TableError, match="no such ASEBA table file"):
        load_table(tmp_path / "missing.yaml")


def test_twist_to_wheels_round_trips_and_turns_counter_clockwise_for_positive_rate():
    left, right = twist_to_wheels(0.1, 1.0, 0.12)
    assert (left, right) == pytest.approx((0.04, 0.16))
    assert wheels_to_twist(left, right, 0.12) == pytest.approx((0.1, 1.0))


def test_wheel_cap_keeps_the_curvature():
    left, right = cap_wheels(0.2, 0.6, 0.3)
    assert (left, right) == pytest.approx((0.1, 0.3))
    assert cap_wheels(0.1, -0.2, 0.3) == (0.1, -0.2)
    assert cap_wheels(math.nan, 0.1, 0.3) == (0.0, 0.0)


def test_frame_rules_read_one_direction_from_the_speakers_with_the_tables_ranges(table):
    """What the bridge accepts from the robot: its events in their arguments' ranges (and the `none` value),
    node -> host system messages, from the robot's node id or a host's 0; the reverse for the robot's side."""
    rules = table.frame_rules()
    battery, proximity = table.event("battery").id, table.event("proximity").id
    assert rules.plausible(4, battery, strict=True, source=table.node_id)
    assert rules.plausible(4, battery, strict=True, source=codec.HOST_SOURCE)
    assert not rules.plausible(4, battery, strict=True, source=7)
    assert not rules.plausible(4, table.event("set_speed").id, strict=True, source=0)  # to the robot
    assert not rules.plausible(6, codec.MessageType.GET_VARIABLES, strict=True, source=0)  # host -> node
    assert rules.plausible_payload(battery, codec.pack_words([3700, 500]))
    assert not rules.plausible_payload(battery, codec.pack_words([4, 500]))  # 4 mV: a header's length word
    assert not rules.plausible_payload(battery, codec.pack_words([3700, 1001]))
    assert rules.plausible_payload(proximity, codec.pack_words([-1] * 23 + [2000]))
    assert not rules.plausible_payload(proximity, codec.pack_words([-1] * 23 + [2001]))
    heartbeat = table.event("heartbeat").id
    assert rules.plausible_payload(heartbeat, codec.pack_words([-5, 300, 2]))
    assert not rules.plausible_payload(heartbeat, codec.pack_words([1, 1300, 0]))  # a limit above 1 m/s
    assert not rules.plausible_frame(codec.Message(1, codec.MessageType.VARIABLES, codec.pack_words([0, 300]))
                                     .encode())  # the table reads no variables
    assert not rules.plausible_frame(codec.Message(1, codec.MessageType.NODE_PRESENT, codec.pack_words([900]))
                                     .encode())
    to_robot = table.frame_rules("to_robot")
    assert to_robot.plausible(4, table.event("set_speed").id, strict=True, source=0)
    assert not to_robot.plausible(4, table.event("set_speed").id, strict=True, source=table.node_id)
    assert not to_robot.plausible(4, battery, strict=True, source=0)
    with pytest.raises(TableError, match="direction must be one of to_robot, from_robot"):
        table.frame_rules("sideways")
