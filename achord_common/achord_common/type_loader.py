"""
Find a ROS message class from its full type name ('std_msgs/msg/String') with importlib.

The reporter never needs a type at build time; it only needs the class to create an endpoint.
An unknown type is an error with a reason, not a crash.
"""

from __future__ import annotations

import importlib
import re
from typing import Any

from achord_common.param_spec import ParameterError

_NAME = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(msg)/([A-Z][A-Za-z0-9]*)$')


class UnknownTypeError(LookupError):
    """The type name is malformed or its package is not installed."""


def load_message_type(type_name: str) -> Any:
    """Return the message class of a full type name such as 'std_msgs/msg/String'."""
    match = _NAME.match(type_name)
    if match is None:
        raise UnknownTypeError(f'type name {type_name!r} is not of the form pkg/msg/Type')
    package, kind, name = match.groups()
    try:
        module = importlib.import_module(f'{package}.{kind}')
    except ImportError as error:
        raise UnknownTypeError(f'type {type_name!r}: package {package!r} is not installed '
                               f'({error})') from None
    cls = getattr(module, name, None)
    if cls is None or not hasattr(cls, '_TYPE_SUPPORT') and not hasattr(
            cls, '__import_type_support__'):
        raise UnknownTypeError(f'type {type_name!r}: {package}.{kind} has no message {name!r}')
    return cls


def load_topic_type(topic: str, type_name: str) -> Any:
    """Return the class of `topics.<topic>.type`, or raise ParameterError naming it."""
    try:
        return load_message_type(type_name)
    except UnknownTypeError as error:
        raise ParameterError(f"parameter 'topics.{topic}.type' = {type_name!r}: "
                             f'{error}') from None
