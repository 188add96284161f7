"""`poulbot interface show|list|packages|package`: the ros2 CLI's interface verbs, read from the interface
definitions (.msg, .srv, .action) that each package installs and lists in the ament index. No graph needed."""
from __future__ import annotations

import argparse
import re
from pathlib import Path

from poulbot.tooling.cli_ros import add_verb, add_verb_group
from poulbot.tooling.message_yaml import MessageYamlError, split_type_name

PRIMITIVE_TYPES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
    "int64", "uint64", "string", "wstring",
}
KIND_TITLES = {"msg": "Messages", "srv": "Services", "action": "Actions"}


def interface_index() -> dict[str, list[str]]:
    """Every package's interfaces, e.g. {'std_msgs': ['msg/Bool', ...]}, from the ament index."""
    from ament_index_python.resources import get_resource, get_resources

    index = {}
    for package in sorted(get_resources("rosidl_interfaces")):
        content, _ = get_resource("rosidl_interfaces", package)
        names = {Path(line).with_suffix("").as_posix() for line in content.splitlines()
                 if line.strip() and Path(line).suffix in (".msg", ".srv", ".action", ".idl")}
        index[package] = sorted(names)
    return index


def definition_file(type_name: str) -> tuple[str, str, str, Path]:
    """(package, kind, name, path of the .msg/.srv/.action file) of a type name."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    package, kind, name = split_type_name(type_name)
    try:
        share = Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise MessageYamlError(f"unknown type '{type_name}': no package '{package}' is installed (see "
                               f"`poulbot interface packages`)") from None
    for candidate in ([kind] if kind else list(KIND_TITLES)):
        path = share / candidate / f"{name}.{candidate}"
        if path.is_file():
            return package, candidate, name, path
    known = [entry for entry in interface_index().get(package, [])]
    close = [f"{package}/{entry}" for entry in known if entry.split("/")[-1].lower() == name.lower()]
    hint = f" (did you mean {', '.join(close)}?)" if close else f" (see `poulbot interface package {package}`)"
    raise MessageYamlError(f"unknown type '{type_name}': package '{package}' has no "
                           f"{kind or 'msg, srv or action'} named '{name}'{hint}")


def _field_type(line: str) -> str | None:
    """The type of a field line ('geometry_msgs/Point[] points' -> 'geometry_msgs/Point'), None for comments,
    blank lines, constants and separators."""
    code = line.split("#", 1)[0].strip()
    if not code or code == "---":
        return None
    parts = code.split(None, 1)
    if len(parts) < 2 or "=" in parts[1].split(None, 1)[0] or re.match(r"^\S+\s*=", parts[1]):
        return None  # a constant: TYPE NAME=VALUE
    return re.sub(r"\[.*?\]$", "", re.sub(r"<=\d+$", "", parts[0]))


def _nested_type_name(field_type: str, package: str) -> str | None:
    base = re.sub(r"<=\d+", "", field_type)
    if base in PRIMITIVE_TYPES:
        return None
    if "/" in base:
        owner, name = base.split("/")[0], base.split("/")[-1]
        return f"{owner}/msg/{name}"
    return f"{package}/msg/{base}"


def interface_lines(type_name: str, all_comments: bool = False, no_comments: bool = False) -> list[str]:
    """The definition's lines; each field of a message type is followed by that type's definition, one tab deeper.
    Comments are kept at the top level only (all_comments: everywhere; no_comments: nowhere)."""
    package, kind, name, path = definition_file(type_name)
    lines: list[str] = []
    _expand(path.read_text().splitlines(), package, 0, lines, all_comments, no_comments, set())
    return lines


def _strip_comment(line: str) -> str:
    return line.split("#", 1)[0].rstrip()


def _expand(source: list[str], package: str, depth: int, out: list[str], all_comments: bool, no_comments: bool,
            parents: set) -> None:
    keep_comments = (all_comments or depth == 0) and not no_comments
    for line in source:
        text = line.rstrip() if keep_comments else _strip_comment(line)
        if not keep_comments and not text.strip():
            continue
        out.append("\t" * depth + text)
        field_type = _field_type(line)
        nested = _nested_type_name(field_type, package) if field_type else None
        if nested is None or nested in parents:
            continue
        nested_package, _, _, nested_path = definition_file(nested)
        _expand(nested_path.read_text().splitlines(), nested_package, depth + 1, out, all_comments, no_comments,
                parents | {nested})


def cmd_show(args: argparse.Namespace) -> int:
    for line in interface_lines(args.type, args.all_comments, args.no_comments):
        print(line)
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    wanted = [kind for kind, flag in (("msg", args.only_msgs), ("srv", args.only_srvs), ("action", args.only_actions))
              if flag] or list(KIND_TITLES)
    index = interface_index()
    for kind in wanted:
        print(f"{KIND_TITLES[kind]}:")
        for package, entries in index.items():
            for entry in entries:
                if entry.startswith(kind + "/"):
                    print(f"    {package}/{entry}")
    return 0


def cmd_packages(args: argparse.Namespace) -> int:
    for package in interface_index():
        print(package)
    return 0


def cmd_package(args: argparse.Namespace) -> int:
    index = interface_index()
    if args.package not in index:
        raise MessageYamlError(f"no interface package '{args.package}' is installed (see `poulbot interface "
                               f"packages`)")
    for entry in index[args.package]:
        print(f"{args.package}/{entry}")
    return 0


def add_verbs(verbs, run) -> None:
    group = add_verb_group(verbs, "interface", "message, service and action definitions (like `ros2 interface`)",
                           "Show the definitions of the installed interface types.")
    show = add_verb(group, run, "interface show", cmd_show, "a type's definition, nested types expanded",
                    description="Print the definition of TYPE (e.g. geometry_msgs/msg/Twist, "
                                "poulbot_msgs/msg/GroupState, std_srvs/srv/Trigger); each field of a message type is "
                                "followed by that type's fields, indented by a tab.")
    show.add_argument("type", metavar="TYPE", help="package/msg|srv|action/Name (or package/Name)")
    comments = show.add_mutually_exclusive_group()
    comments.add_argument("--all-comments", action="store_true", help="keep the nested types' comments too")
    comments.add_argument("--no-comments", action="store_true", help="drop every comment")

    listing = add_verb(group, run, "interface list", cmd_list, "every installed interface type")
    listing.add_argument("-m", "--only-msgs", action="store_true", help="messages only")
    listing.add_argument("-s", "--only-srvs", action="store_true", help="services only")
    listing.add_argument("-a", "--only-actions", action="store_true", help="actions only")

    add_verb(group, run, "interface packages", cmd_packages, "the packages that define interfaces")
    package = add_verb(group, run, "interface package", cmd_package, "the interfaces of one package")
    package.add_argument("package", metavar="PACKAGE")
