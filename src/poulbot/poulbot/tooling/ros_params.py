"""One parameter table per node: every parameter declared with a ParameterDescriptor (description, range,
read-only), choices and cross-parameter rules checked in an on-set callback, the current values kept in a
plain dict for the node to read.

The model is ros2/demos' set_parameters_callback.py; ranges are rclpy's own (FloatingPointRange /
IntegerRange), so a value out of range is refused by rclpy with a reason that names the range, whether it
comes from a params file at start-up or from a live `param set`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence


class ParameterError(ValueError):
    """A parameter value the node cannot start with; the message says which, why, and the accepted values."""


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    range: tuple[float, float] | None = None  # inclusive bounds, for int and float parameters
    step: float = 0
    read_only: bool = False  # fixed at start-up (e.g. topic layout, robot id)
    choices: Sequence[str] | None = None  # accepted values of a string parameter
    constraints: str = ""  # human-readable rule shown by `param describe`

    def __post_init__(self) -> None:
        if self.range is not None:
            low, high = self.range
            if not low <= high:
                raise ValueError(f"{self.name}: range {self.range} is empty")
            if isinstance(self.default, (int, float)) and not isinstance(self.default, bool):
                if not low <= self.default <= high:
                    raise ValueError(f"{self.name}: default {self.default} outside {self.range}")
        if self.choices is not None and self.default not in self.choices:
            raise ValueError(f"{self.name}: default {self.default!r} not among {list(self.choices)}")

    def descriptor(self):
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

        constraints = self.constraints
        if self.choices is not None:
            constraints = "; ".join(filter(None, [constraints, f"one of {', '.join(self.choices)}"]))
        descriptor = ParameterDescriptor(
            name=self.name,
            description=self.description,
            read_only=self.read_only,
            additional_constraints=constraints,
        )
        if self.range is not None:
            if isinstance(self.default, bool):
                raise ValueError(f"{self.name}: a bool parameter has no range")
            if isinstance(self.default, int):
                descriptor.integer_range = [
                    IntegerRange(from_value=int(self.range[0]), to_value=int(self.range[1]), step=int(self.step))
                ]
            else:
                descriptor.floating_point_range = [
                    FloatingPointRange(
                        from_value=float(self.range[0]), to_value=float(self.range[1]), step=float(self.step)
                    )
                ]
        return descriptor


Validator = Callable[[Mapping[str, Any]], "str | None"]


@dataclass
class ParameterTable:
    """The parameters of one node. `declare(node)` declares them all; `values` then follows every accepted
    change. `validate` receives the would-be values (current ones updated with the proposed ones) and returns
    an error message, or None to accept."""

    specs: Sequence[ParamSpec]
    validate: Validator | None = None
    values: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = [spec.name for spec in self.specs]
        if len(names) != len(set(names)):
            raise ValueError(f"duplicate parameter names in table: {names}")
        self._by_name = {spec.name: spec for spec in self.specs}

    def declare(self, node) -> dict[str, Any]:
        from rclpy.exceptions import (
            InvalidParameterTypeException,
            InvalidParameterValueException,
        )

        # Registered first so that the start-up values (params file, overrides) are checked too.
        node.add_on_set_parameters_callback(self._on_set)
        for spec in self.specs:
            try:
                parameter = node.declare_parameter(spec.name, spec.default, spec.descriptor())
            except InvalidParameterValueException as error:
                raise ParameterError(f"{node.get_fully_qualified_name()}: {error}") from None
            except InvalidParameterTypeException as error:
                raise ParameterError(
                    f"{node.get_fully_qualified_name()}: parameter '{spec.name}' must be of type "
                    f"{type(spec.default).__name__} (e.g. {spec.default!r}): {error}"
                ) from None
            self.values[spec.name] = parameter.value
        node.add_post_set_parameters_callback(self._after_set)
        if self.validate is not None:
            problem = self.validate(dict(self.values))
            if problem:
                raise ParameterError(f"{node.get_fully_qualified_name()}: {problem}")
        return self.values

    def _check(self, proposed: Mapping[str, Any]) -> str | None:
        for name, value in proposed.items():
            spec = self._by_name.get(name)
            if spec is not None and spec.choices is not None and value not in spec.choices:
                return f"parameter '{name}' = {value!r} is not one of {', '.join(spec.choices)}"
        if self.validate is not None and len(self.values) == len(self.specs):
            return self.validate({**self.values, **proposed})
        return None

    def _on_set(self, parameters):
        from rcl_interfaces.msg import SetParametersResult

        proposed = {p.name: p.value for p in parameters}
        problem = self._check(proposed)
        if problem is None and len(self.values) == len(self.specs):
            # Accepted: `values` follows now, because rclpy runs post-set callbacks newest first, so a node's
            # own post-set callback (registered after `declare`) runs before `_after_set` and would read the
            # old values. (The table is the node's one validator: cross-parameter rules go in `validate`.)
            self.values.update({name: value for name, value in proposed.items() if name in self._by_name})
        return SetParametersResult(successful=problem is None, reason=problem or "")

    def _after_set(self, parameters) -> None:
        for parameter in parameters:
            if parameter.name in self._by_name:
                self.values[parameter.name] = parameter.value
