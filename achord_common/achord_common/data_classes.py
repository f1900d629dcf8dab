"""
The three data classes of shared topics and the local QoS each one needs.

This is the one place that says what a data class means. It is pure Python so cores can use
it without rclpy; `achord_common.qos` turns a `QosSpec` into an rclpy profile.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import enum
import math
from typing import Mapping


class DataClass(enum.IntEnum):
    """How a shared topic must travel; values equal achord_msgs/Envelope.DATA_CLASS_*."""

    KEY = 1
    MISSION_CRITICAL = 2
    TIME_SENSITIVE = 3
    STATUS = 4

    @classmethod
    def parse(cls, text: str) -> 'DataClass':
        """Read a data class from YAML text such as 'key' or 'mission-critical'."""
        name = text.strip().lower().replace('-', '_')
        for member in cls:
            if member.name.lower() == name:
                return member
        allowed = ', '.join(m.label for m in cls)
        raise ValueError(f"unknown data class '{text}' (expected one of: {allowed})")

    @property
    def label(self) -> str:
        """Return the spelling used in parameter files."""
        return self.name.lower().replace('_', '-')

    @property
    def reliable_across_robots(self) -> bool:
        """Return whether the class goes through the Data Reporter and MM bridge."""
        return self in (DataClass.KEY, DataClass.MISSION_CRITICAL)

    @property
    def ordered(self) -> bool:
        """Return whether the receiver must deliver in sequence order."""
        return self is DataClass.KEY

    @property
    def release_priority(self) -> int:
        """Return the backlog release order after an outage (lower goes first)."""
        return {DataClass.MISSION_CRITICAL: 0, DataClass.KEY: 1}.get(self, 2)


class Reliability(enum.Enum):
    """DDS reliability kind."""

    RELIABLE = 'reliable'
    BEST_EFFORT = 'best_effort'


class Durability(enum.Enum):
    """DDS durability kind."""

    TRANSIENT_LOCAL = 'transient_local'
    VOLATILE = 'volatile'


class History(enum.Enum):
    """DDS history kind."""

    KEEP_LAST = 'keep_last'
    KEEP_ALL = 'keep_all'


@dataclass(frozen=True)
class QosSpec:
    """A local DDS QoS, as plain data so it can be validated and overridden from YAML."""

    reliability: Reliability
    durability: Durability
    history: History
    depth: int = 1
    lifespan_s: float = math.inf

    def __post_init__(self) -> None:
        if self.history is History.KEEP_LAST and self.depth < 1:
            raise ValueError(f'qos depth = {self.depth} must be >= 1 for keep_last history')
        if not self.lifespan_s > 0:
            raise ValueError(f'qos lifespan_s = {self.lifespan_s} must be > 0 (inf for none)')

    def with_overrides(self, overrides: Mapping[str, object]) -> 'QosSpec':
        """Return a copy with fields replaced from a YAML mapping; unknown keys are errors."""
        converters = {
            'reliability': Reliability,
            'durability': Durability,
            'history': History,
            'depth': int,
            'lifespan_s': float,
        }
        changes = {}
        for key, value in overrides.items():
            if key not in converters:
                raise ValueError(
                    f"unknown qos field '{key}' (expected one of: {', '.join(converters)})")
            try:
                changes[key] = converters[key](value)
            except ValueError as error:
                raise ValueError(f"qos field '{key}' = {value!r} is invalid: {error}") from None
        return replace(self, **changes)


KEY_HISTORY_DEPTH = 100
TIME_SENSITIVE_LIFESPAN_S = 0.5

_DEFAULTS = {
    DataClass.KEY: QosSpec(Reliability.RELIABLE, Durability.TRANSIENT_LOCAL, History.KEEP_LAST,
                           depth=KEY_HISTORY_DEPTH),
    DataClass.MISSION_CRITICAL: QosSpec(Reliability.RELIABLE, Durability.TRANSIENT_LOCAL,
                                        History.KEEP_ALL),
    DataClass.TIME_SENSITIVE: QosSpec(Reliability.BEST_EFFORT, Durability.VOLATILE,
                                      History.KEEP_LAST, depth=1,
                                      lifespan_s=TIME_SENSITIVE_LIFESPAN_S),
    DataClass.STATUS: QosSpec(Reliability.RELIABLE, Durability.VOLATILE, History.KEEP_LAST,
                              depth=1),
}

# Between a robot's own Data Reporter and MM bridge: lossless on the host, nothing replayed
# to late joiners (end-to-end reliability belongs to the reporter, not to DDS).
TRANSPORT_QOS = QosSpec(Reliability.RELIABLE, Durability.VOLATILE, History.KEEP_LAST,
                        depth=1000)


def qos_spec(data_class: DataClass, overrides: Mapping[str, object] | None = None) -> QosSpec:
    """Return the local QoS of a data class, with optional per-topic overrides applied."""
    spec = _DEFAULTS[data_class]
    return spec.with_overrides(overrides) if overrides else spec


def republisher_spec(data_class: DataClass, overrides: Mapping[str, object] | None,
                     depth: int) -> QosSpec:
    """
    Return the QoS of a Data Reporter's republisher: the class's, with a bounded history.

    The republisher releases at most `depth` unacknowledged deliveries (local_release.py),
    so its keep-last history of at least `depth` never drops a sample a subscriber has not
    acknowledged, and memory does not grow with everything ever delivered (a keep-all
    transient-local writer keeps every sample for late joiners). An explicit `history`
    override of the topic is kept as written.
    """
    spec = qos_spec(data_class, overrides)
    if spec.history is History.KEEP_ALL and 'history' not in (overrides or {}):
        return replace(spec, history=History.KEEP_LAST, depth=depth)
    if spec.history is History.KEEP_LAST and spec.depth < depth:
        return replace(spec, depth=depth)
    return spec
