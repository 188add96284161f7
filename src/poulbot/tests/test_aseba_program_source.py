"""One source of truth for the robot's events: the shipped AESL program is what poulbot.robot.aesl writes from the
event table and the program's sources, its `<event>` list agrees with the table (ids = positions), and a
program whose list differs (an event renamed, moved or resized) is refused naming the event."""
from __future__ import annotations

from pathlib import Path

import pytest

from poulbot.robot.aesl import check_aesl, glue_sections, main, program_source, render_aesl, table_events
from poulbot.robot.aseba_table import TableError, check_bridge_events, load_table

ROOT = Path(__file__).resolve().parents[3]
ASEBA = ROOT / "poulbot_behavior" / "aseba"
TABLE_PATH = ROOT / "poulbot_behavior" / "config" / "aseba_table.yaml"
PROGRAMS = {"poulbot_thymio2.aesl": ("thymio2.aseba", "thymio-II")}


@pytest.fixture(scope="module")
def table():
    table = load_table(TABLE_PATH)
    check_bridge_events(table)
    return table


@pytest.mark.parametrize("program", sorted(PROGRAMS))
def test_the_shipped_program_is_written_from_the_table(program, table):
    glue, node = PROGRAMS[program]
    source = program_source((ASEBA / "poulbot.aseba").read_text(), (ASEBA / glue).read_text(), glue)
    assert (ASEBA / program).read_text() == render_aesl(table, source, node), \
        f"{program} is stale: python -m poulbot.robot.aesl {TABLE_PATH} poulbot.aseba {glue} {node} -o {program}"
    check_aesl(table, ASEBA / program)


def test_the_event_list_is_the_tables_in_id_order(table):
    events = table_events(table)
    assert [name for name, _ in events][:2] == ["set_speed", "set_leds"]
    assert dict(events)["set_leds"] == 3 + 24  # ring, blink, rotation, 24 packed colours: within 32 words
    assert [table.event(name).id for name, _ in events] == list(range(len(events)))


def _edited(tmp_path: Path, old: str, new: str) -> Path:
    path = tmp_path / "p.aesl"
    text = (ASEBA / "poulbot_thymio2.aesl").read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize("old, new, problem", [
    ('<event size="2" name="set_speed"/>', '<event size="2" name="set_wheels"/>',
     r"event 0 is 'set_wheels' of 2 words, .* says 'set_speed' of 2"),
    ('<event size="27" name="set_leds"/>', '<event size="75" name="set_leds"/>', "event 1 is 'set_leds' of 75"),
    ('<event size="3" name="heartbeat"/>\n', '', "8 events, .* has 9"),
    ('<constant value="1000" name="WATCHDOG_MS"/>', '<constant value="5000" name="WATCHDOG_MS"/>',
     r"constants \['WATCHDOG_MS'\] differ"),
])
def test_a_program_that_disagrees_with_the_table_is_refused_naming_the_event(old, new, problem, table, tmp_path):
    with pytest.raises(TableError, match=problem):
        check_aesl(table, _edited(tmp_path, old, new))


def test_glue_without_its_sections_is_refused_naming_them():
    with pytest.raises(TableError, match=r"missing sections \['handlers'\]"):
        glue_sections("# === glue: declarations ===\n# === glue: subroutines ===\n", "g.aseba")
    with pytest.raises(TableError, match="code before the first"):
        glue_sections("var x\n# === glue: declarations ===\n", "g.aseba")


def test_the_command_line_writes_the_program_and_refuses_a_bad_table(tmp_path, capsys):
    out = tmp_path / "p.aesl"
    args = [str(TABLE_PATH), str(ASEBA / "poulbot.aseba"), str(ASEBA / "thymio2.aseba"), "thymio-II", "-o", str(out)]
    assert main(args) == 0 and out.read_text() == (ASEBA / "poulbot_thymio2.aesl").read_text()
    bad = tmp_path / "t.yaml"
    bad.write_text(TABLE_PATH.read_text().replace("    id: 8", "    id: 12"))
    assert main([str(bad), *args[1:]]) == 2
    assert "event ids must be 0, 1, 2..." in capsys.readouterr().err
