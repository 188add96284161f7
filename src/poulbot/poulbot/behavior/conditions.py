"""Named conditions of the experiments' state machines, written in YAML as short text:

    at_goal                                   a named flag
    robot_group_distance_m > $wait_distance_m a measure compared with a number or a parameter ($name)
    elapsed_s >= 20 and not group_near        combined with `and`, `or`, `not` (usual precedence, no brackets)

A comparison with an unknown measure (NaN, e.g. no group tracked) is false. Conditions are parsed once, when the
experiment is loaded, so a misspelt name is reported then, with the names that exist."""
from __future__ import annotations

import math
import operator
import re
from dataclasses import dataclass
from typing import Callable, Collection, Mapping

_OPERATORS = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge, "==": operator.eq,
              "!=": operator.ne}
_COMPARISON = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=|==|!=|<|>)\s*(\$?[A-Za-z0-9_.+-]+)$")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class ConditionError(ValueError):
    """A condition that cannot be parsed, or names something that does not exist."""


@dataclass(frozen=True)
class Condition:
    text: str
    _evaluate: Callable[[Mapping[str, float], Mapping[str, bool], Mapping[str, object]], bool]

    def __call__(self, measures: Mapping[str, float], flags: Mapping[str, bool], values: Mapping[str, object]) -> bool:
        return bool(self._evaluate(measures, flags, values))


def _compare(measure: str, op, value: str):
    if value.startswith("$"):
        name = value[1:]
        return lambda m, f, v: _safe(op, m[measure], float(v[name]))
    number = float(value)
    return lambda m, f, v: _safe(op, m[measure], number)


def _safe(op, left: float, right: float) -> bool:
    return not (math.isnan(left) or math.isnan(right)) and op(left, right)


def compile_condition(text, measures: Collection[str], flags: Collection[str],
                      parameters: Collection[str]) -> Condition:
    """Parse `text`; `measures`, `flags` and `parameters` are the names it may use."""
    if isinstance(text, bool):
        text = "always" if text else "never"
    if not isinstance(text, str) or not text.strip():
        raise ConditionError(f"a condition must be a non-empty text, got {text!r}")

    def parse_atom(atom: str):
        atom = atom.strip()
        if atom.startswith("not "):
            inner = parse_atom(atom[4:])
            return lambda m, f, v: not inner(m, f, v)
        match = _COMPARISON.match(atom)
        if match:
            measure, op, value = match.groups()
            if measure not in measures:
                raise ConditionError(f"condition {text!r}: unknown measure '{measure}' (measures: "
                                     f"{', '.join(sorted(measures))})")
            if value.startswith("$"):
                if value[1:] not in parameters:
                    raise ConditionError(f"condition {text!r}: unknown parameter '{value}' (declare it under "
                                         f"parameters:; known: {', '.join(sorted(parameters))})")
            else:
                try:
                    float(value)
                except ValueError:
                    raise ConditionError(f"condition {text!r}: '{value}' is neither a number nor a $parameter") \
                        from None
            return _compare(measure, _OPERATORS[op], value)
        if _NAME.match(atom):
            if atom == "always":
                return lambda m, f, v: True
            if atom == "never":
                return lambda m, f, v: False
            if atom not in flags:
                raise ConditionError(f"condition {text!r}: unknown name '{atom}' (flags: "
                                     f"{', '.join(sorted(flags))}; or compare a measure, e.g. 'elapsed_s > 10')")
            return lambda m, f, v: f[atom]
        raise ConditionError(f"condition {text!r}: cannot read '{atom}' (write a flag name, or "
                             f"'measure OP value' with OP one of {' '.join(_OPERATORS)})")

    def parse_and(part: str):
        atoms = [parse_atom(a) for a in re.split(r"\s+and\s+", part.strip())]
        return lambda m, f, v: all(a(m, f, v) for a in atoms)

    alternatives = [parse_and(p) for p in re.split(r"\s+or\s+", text.strip())]
    return Condition(text.strip(), lambda m, f, v: any(a(m, f, v) for a in alternatives))
