"""The robot program as Aseba Studio's AESL file, kept in step with the event table (poulbot.robot.aseba_table).

An AESL file is XML: the network's `<event name size>` list (Aseba numbers user events by their position in it),
its `<constant name value>`s, and one `<node name>` element holding the program's source. The table is the one
source of truth for event names, ids and sizes: `render_aesl` writes the list and the constants from it, and
`check_aesl` refuses a program whose list differs (a renamed, moved or resized event), naming the first
difference. The program itself is target-independent code (poulbot_behavior/aseba/poulbot.aseba) joined to a
short glue file per robot kind that moves the wheels, lights the LEDs and reads the sensors.

    python -m poulbot.robot.aesl TABLE CORE GLUE NODE_NAME -o OUT.aesl   # (re)write a program
"""
from __future__ import annotations

import argparse
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

from poulbot.robot.aseba_table import AsebaTable, TableError, load_table

# Where the core program leaves room for the glue: its declarations and start-up code, then its subroutines
# (which the core's handlers call), then its event handlers (which call the core's `tick`).
GLUE_SECTIONS = ("declarations", "subroutines", "handlers")
_SECTION_MARK = "# === glue: {} ==="


def table_events(table: AsebaTable) -> list[tuple[str, int]]:
    """(name, size in words) of every event, in id order: the AESL's `<event>` list."""
    return [(e.name, e.word_count) for e in sorted(table.events.values(), key=lambda e: e.id)]


def glue_sections(glue: str, source: str = "<glue>") -> dict[str, str]:
    """The glue file cut at its `# === glue: NAME ===` lines; each of GLUE_SECTIONS present once."""
    sections: dict[str, list[str]] = {}
    current = None
    for line in glue.splitlines():
        names = [n for n in GLUE_SECTIONS if line.strip() == _SECTION_MARK.format(n)]
        if names:
            if names[0] in sections:
                raise TableError(f"{source}: section '{names[0]}' appears twice")
            current = sections.setdefault(names[0], [])
        elif current is not None:
            current.append(line)
        elif line.strip() and not line.lstrip().startswith("#"):
            raise TableError(f"{source}: code before the first '# === glue: NAME ===' line: {line.strip()!r}")
    missing = [n for n in GLUE_SECTIONS if n not in sections]
    if missing:
        raise TableError(f"{source}: missing sections {missing} (each starts with a line "
                         f"'{_SECTION_MARK.format('NAME')}')")
    return {name: "\n".join(lines).strip("\n") for name, lines in sections.items()}


def program_source(core: str, glue: str, glue_source: str = "<glue>") -> str:
    """The core with the glue's sections in place of its three `# === glue: NAME ===` lines."""
    sections = glue_sections(glue, glue_source)
    out = core
    for name in GLUE_SECTIONS:
        mark = _SECTION_MARK.format(name)
        if out.count(mark) != 1:
            raise TableError(f"the core program must hold the line '{mark}' once")
        out = out.replace(mark, f"{mark}\n{sections[name]}")
    return out


def render_aesl(table: AsebaTable, program: str, node_name: str) -> str:
    lines = ["<!DOCTYPE aesl-source>", "<network>", "", "<!--list of global events-->"]
    lines += [f"<event size=\"{size}\" name={quoteattr(name)}/>" for name, size in table_events(table)]
    lines += ["", "<!--list of constants-->"]
    lines += [f"<constant value=\"{value}\" name={quoteattr(name)}/>" for name, value in table.constants.items()]
    lines += ["", "<!--show keywords state-->", "<keywords flag=\"true\"/>", "",
              f"<!--node {escape(node_name)}-->", f"<node nodeId=\"{table.node_id}\" name={quoteattr(node_name)}>"
              f"{escape(program.strip())}", "</node>", "", "</network>", ""]
    return "\n".join(lines)


def read_aesl(path: str | Path) -> tuple[list[tuple[str, int]], dict[str, int]]:
    """(events as (name, size), constants) of an AESL file."""
    try:
        root = ElementTree.parse(path).getroot()
    except (OSError, ElementTree.ParseError) as error:
        raise TableError(f"{path}: not a readable AESL file: {error}") from None
    try:
        events = [(e.attrib["name"], int(e.attrib["size"])) for e in root.iter("event")]
        constants = {c.attrib["name"]: int(c.attrib["value"]) for c in root.iter("constant")}
    except (KeyError, ValueError) as error:
        raise TableError(f"{path}: an <event> or <constant> without a name or an integer size/value: {error}") \
            from None
    return events, constants


def check_aesl(table: AsebaTable, path: str | Path) -> None:
    """TableError naming the first event (or constant) where the program and the table differ."""
    events, constants = read_aesl(path)
    expected = table_events(table)
    for index, (want, got) in enumerate(zip(expected, events)):
        if want != got:
            raise TableError(f"{path}: event {index} is {got[0]!r} of {got[1]} words, {table.source} says "
                             f"{want[0]!r} of {want[1]} (rewrite the program: python -m poulbot.robot.aesl)")
    if len(events) != len(expected):
        raise TableError(f"{path}: {len(events)} events, {table.source} has {len(expected)}")
    differing = sorted(n for n in set(constants) | set(table.constants) if constants.get(n) != table.constants.get(n))
    if differing:
        raise TableError(f"{path}: constants {differing} differ from {table.source}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m poulbot.robot.aesl", description=__doc__.split("\n\n")[0])
    parser.add_argument("table", type=Path)
    parser.add_argument("core", type=Path)
    parser.add_argument("glue", type=Path)
    parser.add_argument("node_name")
    parser.add_argument("-o", "--output", type=Path, required=True)
    args = parser.parse_args(argv)
    try:
        program = program_source(args.core.read_text(), args.glue.read_text(), str(args.glue))
        args.output.write_text(render_aesl(load_table(args.table), program, args.node_name))
    except (OSError, TableError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
