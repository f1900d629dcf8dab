"""Conversions between ROS messages and the behaviour cores (the only place that knows both)."""

from __future__ import annotations

from typing import Mapping

from achord_msgs.msg import BufferStatus
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import String

from achord_behaviors.return_to_comms import BehaviorState


def backlog_bytes(status: BufferStatus) -> int:
    """Return the total reliable backlog a BufferStatus reports, in bytes."""
    return int(status.total_bytes)


def state_message(state: BehaviorState) -> String:
    """Return the behavior/state message: the state name."""
    return String(data=state.value)


def diagnostics(*, stamp: Time, name: str, hardware_id: str, level: bytes, message: str,
                values: Mapping[str, object]) -> DiagnosticArray:
    """Return a one-status DiagnosticArray with every value as text."""
    status = DiagnosticStatus(level=level, name=name, message=message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp
    return array
