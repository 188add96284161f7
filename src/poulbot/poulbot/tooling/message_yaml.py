"""ROS messages to and from YAML, as `ros2 topic echo` prints them and `ros2 topic pub` reads them, and type
names to message classes. rosidl_runtime_py, which does this for the ros2 CLI, is not installable here
(PLATFORM.md), so this walks the generated classes' own introspection (SLOT_TYPES, get_fields_and_field_types).
Needs the generated message packages, not rclpy."""
from __future__ import annotations

import array
import importlib
import math
from typing import Any

import yaml


class MessageYamlError(ValueError):
    """A type name, field path or value that does not fit a message; the text says which and what is accepted."""


INTERFACE_KINDS = ("msg", "srv", "action")


def split_type_name(type_name: str, kinds=INTERFACE_KINDS) -> tuple[str, str | None, str]:
    """'pkg/msg/Name' or 'pkg/Name' -> (pkg, kind or None, Name)."""
    parts = type_name.strip("/").split("/")
    if len(parts) == 3 and parts[1] in kinds and all(parts):
        return parts[0], parts[1], parts[2]
    if len(parts) == 2 and all(parts):
        return parts[0], None, parts[1]
    raise MessageYamlError(f"'{type_name}' is not an interface type name: write it as package/{kinds[0]}/Name "
                           f"(e.g. std_msgs/msg/String)")


def get_interface(type_name: str, kinds=INTERFACE_KINDS):
    """The generated class of a message, service or action type, e.g. 'geometry_msgs/msg/Twist'."""
    package, kind, name = split_type_name(type_name, kinds)
    tried = []
    for candidate in ([kind] if kind else kinds):
        try:
            module = importlib.import_module(f"{package}.{candidate}")
        except ModuleNotFoundError as error:
            if error.name not in (package, f"{package}.{candidate}"):
                raise
            tried.append(candidate)
            continue
        interface = getattr(module, name, None)
        if interface is not None and isinstance(interface, type):
            return interface
        tried.append(candidate)
    if all(_module_missing(package, k) for k in tried):
        raise MessageYamlError(f"unknown type '{type_name}': no interface package '{package}' is installed "
                               f"(see `poulbot interface list`; did you build and source env.sh?)")
    raise MessageYamlError(f"unknown type '{type_name}': package '{package}' has no "
                           f"{' or '.join(tried)} named '{name}' (see `poulbot interface package {package}`)")


def _module_missing(package: str, kind: str) -> bool:
    try:
        importlib.import_module(f"{package}.{kind}")
    except ModuleNotFoundError:
        return True
    return False


def get_message(type_name: str):
    return get_interface(type_name, kinds=("msg",))


def type_name_of(message_class) -> str:
    """'geometry_msgs/msg/Twist' for the Twist class."""
    module = message_class.__module__.split(".")  # e.g. geometry_msgs.msg._twist
    return f"{module[0]}/{module[1]}/{message_class.__name__}"


def is_message(value: Any) -> bool:
    return hasattr(type(value), "get_fields_and_field_types") and hasattr(type(value), "SLOT_TYPES")


def field_names(message_or_class) -> list[str]:
    return list(message_or_class.get_fields_and_field_types().keys())


# ------------------------------------------------------------------------------------------------ message -> YAML

def message_to_dict(message, truncate_length: int | None = None, no_arrays: bool = False,
                    no_strings: bool = False) -> dict:
    """An insertion-ordered dict of plain Python values (ints, floats, strings, lists, dicts), in field order.
    Arrays and strings longer than `truncate_length` keep their first elements and end with '...', as
    `ros2 topic echo` shows them; `no_arrays` / `no_strings` replace them by '<sequence type: T, length: N>' /
    '<string length: N>'."""
    options = (truncate_length, no_arrays, no_strings)
    declared = message.get_fields_and_field_types()
    return {name: _plain(getattr(message, name), options, declared[name]) for name in declared}


def _plain(value, options, declared: str = ""):
    truncate_length, no_arrays, no_strings = options
    if is_message(value):
        return message_to_dict(value, *options)
    if isinstance(value, (bytes, bytearray)):  # a `byte` field (bytes of length 1) or a byte sequence
        value = list(value)
        return value[0] if len(value) == 1 else value
    if isinstance(value, str):
        if no_strings:
            return f"<string length: <{len(value)}>>"
        if truncate_length is not None and len(value) > truncate_length:
            return value[:truncate_length] + "..."
        return value
    if isinstance(value, (list, tuple, array.array)) or hasattr(value, "tolist"):
        items = value.tolist() if hasattr(value, "tolist") else list(value)
        if not isinstance(items, list):  # a numpy scalar
            return items
        if no_arrays:
            return f"<sequence type: {_element_type_name(declared, items)}, length: {len(items)}>"
        if truncate_length is not None and len(items) > truncate_length:
            return [_plain(v, options) for v in items[:truncate_length]] + ["..."]
        return [_plain(v, options) for v in items]
    return value


def _element_type_name(declared: str, items: list) -> str:
    """'uint8' for a field declared 'sequence<uint8>', 'double' for 'double[3]'."""
    if declared.startswith("sequence<"):
        return declared[len("sequence<"):].split(",")[0].rstrip(">")
    if declared.endswith("]"):
        return declared[:declared.index("[")]
    return type(items[0]).__name__ if items else "unknown"


class _EchoDumper(yaml.SafeDumper):
    """Block style, keys in field order, floats the way Python prints them (1.0, .nan, .inf)."""


def _represent_float(dumper, value: float):
    if math.isnan(value):
        text = ".nan"
    elif math.isinf(value):
        text = ".inf" if value > 0 else "-.inf"
    else:
        text = repr(value)
        if "e" in text and "." not in text:  # YAML 1.1 needs a dot for 1e-05 to read back as a float
            mantissa, exponent = text.split("e")
            text = f"{mantissa}.0e{exponent}"
    return dumper.represent_scalar("tag:yaml.org,2002:float", text)


_EchoDumper.add_representer(float, _represent_float)


def to_yaml(value, flow_style: bool = False) -> str:
    """YAML text of a plain value (see message_to_dict), ending with a newline."""
    if not isinstance(value, (dict, list)):
        # A single field printed by itself: its YAML scalar without the document end marker '...'.
        text = yaml.dump(value, Dumper=_EchoDumper, allow_unicode=True, width=2**31)
        return text.removesuffix("...\n") if text.endswith("\n...\n") else text
    return yaml.dump(value, Dumper=_EchoDumper, sort_keys=False, allow_unicode=True, width=2**31,
                     default_flow_style=flow_style)


def value_to_yaml(value, truncate_length: int | None = None, no_arrays: bool = False, no_strings: bool = False,
                  flow_style: bool = False) -> str:
    """YAML text of a message, or of any field's value (a nested message, an array, a number)."""
    return to_yaml(_plain(value, (truncate_length, no_arrays, no_strings)), flow_style=flow_style)


message_to_yaml = value_to_yaml


def message_to_csv(message) -> str:
    """All leaf values in field order, comma separated (`ros2 topic echo --csv`)."""
    values: list[str] = []

    def walk(value):
        if isinstance(value, dict):
            for item in value.values():
                walk(item)
        elif isinstance(value, list):
            for item in value:
                walk(item)
        else:
            values.append(str(value))

    walk(message_to_dict(message))
    return ",".join(values)


def get_field(message, path: str):
    """The value at a dotted path such as 'pose.pose.position.x' or 'chicks.0.id' (a number indexes a sequence)."""
    value = message
    walked: list[str] = []
    for token in path.split("."):
        if is_message(value):
            if token not in field_names(value):
                where = ".".join(walked) or type_name_of(type(value))
                raise MessageYamlError(f"field '{path}': '{where}' has no field '{token}'; its fields: "
                                       f"{', '.join(field_names(value))}")
            value = getattr(value, token)
        elif token.lstrip("-").isdigit() and hasattr(value, "__getitem__") and not isinstance(value, str):
            try:
                value = value[int(token)]
            except IndexError:
                return None  # this message's sequence is shorter: nothing to print
        else:
            raise MessageYamlError(f"field '{path}': '{'.'.join(walked)}' is a value, not a message, so it has "
                                   f"no field '{token}'")
        walked.append(token)
    return value


# ------------------------------------------------------------------------------------------------ YAML -> message

def message_from_yaml(message_class, text: str, now=None):
    """A message of `message_class` with the fields given in YAML (e.g. "{linear: {x: 0.1}}"); fields not given
    keep their defaults. A Header given as 'auto' and a Time given as 'now' get the current time from `now()`
    (a builtin_interfaces/Time), as with `ros2 topic pub`."""
    try:
        values = yaml.safe_load(text) if text.strip() else {}
    except yaml.YAMLError as error:
        raise MessageYamlError(f"the values are not valid YAML: {error}") from None
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise MessageYamlError(f"the values must be a YAML mapping of field names, e.g. "
                               f"'{_example(message_class)}'; got {text!r}")
    message = _checked_instance(message_class)
    set_message_fields(message, values, now=now)
    return message


def _example(message_class) -> str:
    """'{first_field: ...}', or '{}' for a message without fields (std_msgs/Empty)."""
    names = field_names(message_class)
    return f"{{{names[0]}: ...}}" if names else "{}"


def _checked_instance(message_class):
    # Generated setters check types and ranges only when asked (ROS_PYTHON_CHECK_FIELDS, or check_fields=True).
    try:
        return message_class(check_fields=True)
    except TypeError:  # classes generated before check_fields existed
        return message_class()


def set_message_fields(message, values: dict, now=None, path: str = "") -> None:
    from rosidl_parser.definition import AbstractNestedType, Array, BoundedSequence, NamespacedType

    names = field_names(message)
    slot_types = dict(zip(names, type(message).SLOT_TYPES))
    for name, value in values.items():
        where = f"{path}{name}"
        if name not in slot_types:
            raise MessageYamlError(f"{type_name_of(type(message))} has no field '{where}'; its fields: "
                                   f"{', '.join(names)}")
        slot = slot_types[name]
        if isinstance(slot, Array) and isinstance(value, list) and len(value) != slot.size:
            raise MessageYamlError(f"field '{where}' is an array of exactly {slot.size} values: got {len(value)}")
        if isinstance(slot, BoundedSequence) and isinstance(value, list) and len(value) > slot.maximum_size:
            raise MessageYamlError(f"field '{where}' holds at most {slot.maximum_size} values: got {len(value)}")
        try:
            if isinstance(slot, NamespacedType):
                setattr(message, name, _nested_message(slot, value, now, where))
            elif isinstance(slot, AbstractNestedType) and isinstance(slot.value_type, NamespacedType):
                if not isinstance(value, list):
                    raise MessageYamlError(f"field '{where}' is a sequence of messages: give a YAML list")
                setattr(message, name, [_nested_message(slot.value_type, item, now, f"{where}[{i}]")
                                        for i, item in enumerate(value)])
            elif isinstance(slot, AbstractNestedType):
                if not isinstance(value, list):
                    raise MessageYamlError(f"field '{where}' is an array: give a YAML list, e.g. [1, 2]")
                setattr(message, name, [_basic_value(slot.value_type, item, f"{where}[{i}]")
                                        for i, item in enumerate(value)])
            else:
                setattr(message, name, _basic_value(slot, value, where))
        except (AssertionError, TypeError, ValueError) as error:
            if isinstance(error, MessageYamlError):
                raise
            declared = message.get_fields_and_field_types()[name]
            reason = error or "wrong type or size"
            raise MessageYamlError(f"field '{where}' ({declared}) cannot take {value!r}: {reason}") from None


def _nested_message(slot, value, now, where: str):
    message_class = get_message("/".join([*slot.namespaces, slot.name]))
    message = _checked_instance(message_class)
    full_name = type_name_of(message_class)
    if value in ("now", "auto") and now is not None:
        if full_name == "builtin_interfaces/msg/Time" and value == "now":
            return now()
        if full_name == "std_msgs/msg/Header" and value == "auto":
            message.stamp = now()
            return message
    if not isinstance(value, dict):
        hint = " (or 'now')" if full_name == "builtin_interfaces/msg/Time" else (
            " (or 'auto')" if full_name == "std_msgs/msg/Header" else "")
        raise MessageYamlError(f"field '{where}' is a {full_name}: give a mapping of its fields{hint}, "
                               f"e.g. {_example(message_class)}; got {value!r}")
    set_message_fields(message, value, now=now, path=f"{where}.")
    return message


def _basic_value(slot, value, where: str):
    from rosidl_parser.definition import AbstractGenericString, BasicType

    if isinstance(slot, AbstractGenericString):
        if not isinstance(value, str):
            value = "" if value is None else str(value) if not isinstance(value, (dict, list)) else value
        return value
    if isinstance(slot, BasicType):
        kind = slot.typename
        if kind in ("float", "double", "long double"):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise MessageYamlError(f"field '{where}' is a {kind}: got {value!r}")
            return float(value)
        if kind == "boolean":
            if not isinstance(value, bool):
                raise MessageYamlError(f"field '{where}' is a bool (true or false): got {value!r}")
            return value
        if kind == "octet":
            if isinstance(value, int):
                return bytes([value])
            return value
        if kind == "char":
            return ord(value) if isinstance(value, str) and len(value) == 1 else value
        # integers
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise MessageYamlError(f"field '{where}' is an integer ({kind}): got {value!r}")
        return value
    return value
