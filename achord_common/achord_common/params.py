"""Declare `ParamSpec`s on an rclpy node with full descriptors and validate them at start-up."""

from __future__ import annotations

import difflib
from typing import Any, Callable, Iterable, Sequence, TypeVar

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterUninitializedException)
from rclpy.node import Node
from rclpy.parameter import Parameter
import yaml

from achord_common.param_spec import ParameterError, ParamSpec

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


Config = TypeVar('Config')


def current_values(node: Node, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Return the declared parameters' values now (an unset empty list as its default)."""
    values = {}
    for spec in specs:
        try:
            param = node.get_parameter(spec.name)
        except ParameterUninitializedException:
            values[spec.name] = spec.default
            continue
        values[spec.name] = spec.default if param.type_ == Parameter.Type.NOT_SET \
            else param.value
    return values


def accept_tunable(node: Node, specs: Sequence[ParamSpec],
                   rebuild: Callable[[dict[str, Any]], Config],
                   apply: Callable[[Config], None]) -> None:
    """
    Let the tunable parameters (read_only=False) change at run time, checked as at start-up.

    They change through the standard parameter services (`ros2 param set`). `rebuild` gets
    every value with the requested changes, checks ranges and cross-checks (raising
    ParameterError) and returns the new config; `apply` puts it in force. A change
    that fails the check is refused with the same message as at start-up, and nothing
    changes. rclpy refuses read-only parameters and values out of a descriptor's range
    itself. A request that changes none of these parameters (`use_sim_time`, a value set
    to what it already is, a parameter declared later) rebuilds and applies nothing.
    """
    names = {spec.name for spec in specs}

    def on_set(params: list[Parameter]) -> SetParametersResult:
        values = current_values(node, specs)
        changes = {param.name: param.value for param in params
                   if param.name in names and param.value != values[param.name]}
        if not changes:
            return SetParametersResult(successful=True)
        values.update(changes)
        try:
            config = rebuild(values)
        except ParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        apply(config)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)


# Parameters that rclpy itself reads, and prefixes that endpoints declare on their own.
_BUILTIN_NAMES = frozenset({'use_sim_time', 'start_type_description_service'})
_BUILTIN_PREFIXES = ('qos_overrides.',)


def reject_unknown(node: Node, *, warn_only: bool = False) -> None:
    """
    Refuse parameter-file entries that the node never declared.

    ROS ignores them silently, so a typo (`topics.artifact.type` for `topics.artifacts.type`)
    would otherwise leave a default in force without anyone noticing. With warn_only (the
    file has wildcard blocks such as `/**`, meant for several nodes) it only warns.
    """
    overrides = node._parameter_overrides  # noqa: SLF001 - rclpy has no public API for this
    unknown = sorted(
        name for name in overrides
        if not node.has_parameter(name) and name not in _BUILTIN_NAMES
        and not name.startswith(_BUILTIN_PREFIXES))
    if not unknown:
        return
    declared = [name for name in node._parameters]  # noqa: SLF001
    close = difflib.get_close_matches(unknown[0], declared, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ''
    others = f"; also unknown: {', '.join(unknown[1:])}" if len(unknown) > 1 else ''
    message = (f"parameter '{unknown[0]}' is not a parameter of "
               f'{node.get_fully_qualified_name()}{hint}{others}')
    if warn_only:
        node.get_logger().warning(message)
        return
    raise ParameterError(message)


def files_have_wildcards(args: Sequence[str] | None) -> bool:
    """Return whether any `--params-file` in args has a wildcard block (`/**`, `/*/node`)."""
    items = list(args or [])
    paths = [items[i + 1] for i, a in enumerate(items[:-1]) if a == '--params-file']
    for path in paths:
        try:
            with open(path, encoding='utf-8') as stream:
                doc = yaml.safe_load(stream)
        except (OSError, yaml.YAMLError):
            continue  # rcl reports unreadable files itself
        if isinstance(doc, dict) and any('*' in str(key) for key in doc):
            return True
    return False
