"""
Typed parameter declarations that cores can validate without rclpy.

Each node lists its parameters as `ParamSpec`s; `achord_common.params` declares them
on the node with a full descriptor, and `check` gives the error a user sees when a value is
wrong: it names the parameter, what was found and what is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Iterable, Mapping, Sequence


class ParameterError(ValueError):
    """A parameter has a value the node cannot run with."""


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter: default, why it exists, and what values it accepts."""

    name: str
    default: Any
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: Sequence[str] | None = None
    read_only: bool = True

    def check(self, value: Any) -> Any:
        """Return the value if it is allowed, else raise ParameterError naming the parameter."""
        expected = type(self.default)
        if expected is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(self.default, bool) != isinstance(value, bool) or not isinstance(
                value, expected):
            raise ParameterError(
                f"parameter '{self.name}' = {value!r} has type {type(value).__name__}, "
                f'expected {expected.__name__}')
        if isinstance(value, (list, tuple)):
            item_type = type(self.default[0]) if self.default else str
            for item in value:
                if not isinstance(item, item_type) or isinstance(item, bool) != (
                        item_type is bool):
                    raise ParameterError(
                        f"parameter '{self.name}' = {list(value)!r} has an item {item!r} of "
                        f'type {type(item).__name__}, expected a list of {item_type.__name__}')
        if isinstance(value, float) and math.isnan(value):
            raise ParameterError(f"parameter '{self.name}' is NaN, expected a number")
        if isinstance(value, float) and math.isinf(value):
            # As the descriptor: its open bounds are +-1e308 (rclpy refuses inf by them).
            raise ParameterError(f"parameter '{self.name}' = {value!r} is not a finite number")
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            low = -math.inf if self.minimum is None else self.minimum
            high = math.inf if self.maximum is None else self.maximum
            if not low <= value <= high:
                raise ParameterError(
                    f"parameter '{self.name}' = {value!r} is out of range "
                    f'{_fmt(low)}..{_fmt(high)}')
        if self.choices is not None:
            items = value if isinstance(value, (list, tuple)) else [value]
            for item in items:
                if item not in self.choices:
                    raise ParameterError(
                        f"parameter '{self.name}' = {item!r} is not one of: "
                        f"{', '.join(self.choices)}")
        return value


def _fmt(bound: float) -> str:
    if math.isinf(bound):
        return '-inf' if bound < 0 else 'inf'
    return str(int(bound)) if float(bound).is_integer() else str(bound)


def check_all(specs: Iterable[ParamSpec], values: Mapping[str, Any]) -> dict[str, Any]:
    """Validate a full set of values (missing ones take their default)."""
    return {spec.name: spec.check(values.get(spec.name, spec.default)) for spec in specs}
