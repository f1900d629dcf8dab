"""
Names of the enumeration constants of the achord_msgs messages, for logs and reports.

An enumeration field (a uint8 with named constants in its .msg) travels as a number; these
functions turn the number back into the constant's name without repeating the table: they
read the constants the generated message class carries.

    >>> behavior_state_name(BehaviorState.STATE_WAITING)
    'WAITING'
"""

from __future__ import annotations

from achord_msgs.msg import BehaviorState, NcdsStatus

__all__ = ['behavior_state_name', 'constant_name', 'constants', 'ncds_phase_name']


def constants(msg_type: type, prefix: str) -> dict[int, str]:
    """
    Return {value: name} of the constants of `msg_type` whose name starts with `prefix`.

    The names come without the prefix: constants(BehaviorState, 'STATE_')[1] == 'EXPLORING'.
    ValueError when the message has no such constant, or two of them share a value.
    """
    table: dict[int, str] = {}
    for name, value in vars(msg_type).items():
        if name.startswith(prefix) and name.isupper() and isinstance(value, int):
            if value in table:
                raise ValueError(f'{msg_type.__name__}: {prefix}{table[value]} and {name} '
                                 f'share the value {value}')
            table[value] = name[len(prefix):]
    if not table:
        raise ValueError(f'{msg_type.__name__} has no constant named {prefix}*')
    return table


def constant_name(msg_type: type, prefix: str, value: int) -> str | None:
    """Return the name (without `prefix`) of the constant of `msg_type` equal to `value`."""
    return constants(msg_type, prefix).get(int(value))


def behavior_state_name(state: int) -> str | None:
    """Return 'EXPLORING', 'RETURNING' or 'WAITING' for BehaviorState.state (None: unknown)."""
    return _BEHAVIOR_STATES.get(int(state))


def ncds_phase_name(phase: int) -> str | None:
    """Return 'IDLE', 'BACKTRACKING', ... for NcdsStatus.phase (None: unknown)."""
    return _NCDS_PHASES.get(int(phase))


_BEHAVIOR_STATES = constants(BehaviorState, 'STATE_')
_NCDS_PHASES = constants(NcdsStatus, 'PHASE_')
