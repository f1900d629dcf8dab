"""Declare `ParamSpec`s on an rclpy node with full descriptors and validate them at start-up."""

from __future__ import annotations

from typing import Any, Iterable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from achord_data_reporter.param_spec import ParameterError, ParamSpec

_INT64_MIN, _INT64_MAX = -2**63, 2**63 - 1


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Build the ROS descriptor a user sees with `ros2 param describe`."""
    text = spec.description
    if spec.choices is not None:
        text += f" (one of: {', '.join(spec.choices)})"
    desc = ParameterDescriptor(description=text, read_only=spec.read_only)
    has_range = spec.minimum is not None or spec.maximum is not None
    if has_range and isinstance(spec.default, bool):
        has_range = False
    if has_range and isinstance(spec.default, int):
        desc.integer_range = [IntegerRange(
            from_value=int(spec.minimum) if spec.minimum is not None else _INT64_MIN,
            to_value=int(spec.maximum) if spec.maximum is not None else _INT64_MAX, step=0)]
    elif has_range and isinstance(spec.default, float):
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(spec.minimum) if spec.minimum is not None else -1e308,
            to_value=float(spec.maximum) if spec.maximum is not None else 1e308, step=0.0)]
    return desc


def declare(node: Node, spec: ParamSpec) -> Any:
    """Declare one parameter and return its validated value."""
    initial: Any = spec.default
    if isinstance(spec.default, (list, tuple)) and not spec.default:
        # rclpy would type an empty list as BYTE_ARRAY and then refuse every string list.
        initial = Parameter.Type.STRING_ARRAY
    try:
        param = node.declare_parameter(spec.name, initial, descriptor(spec))
    except (InvalidParameterValueException, InvalidParameterTypeException) as error:
        # rclpy's message lists the descriptor; re-check to give the user's one-line reason.
        override = node._parameter_overrides.get(spec.name)  # noqa: SLF001 - rclpy has no API
        value = override.value if override is not None else spec.default
        spec.check(value)
        hint = ''
        if isinstance(spec.default, float) and isinstance(value, int):
            hint = f' (write it as {float(value)!r})'
        raise ParameterError(
            f"parameter '{spec.name}' = {value!r} has type {type(value).__name__}, expected "
            f'{type(spec.default).__name__}{hint}') from error
    value = param.value
    if param.type_ == Parameter.Type.NOT_SET:
        value = spec.default
    return spec.check(value)


def declare_all(node: Node, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare every parameter of a node; raise ParameterError on the first bad one."""
    return {spec.name: declare(node, spec) for spec in specs}
