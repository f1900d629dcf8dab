"""
rclpy QoS profiles for the data classes, so every node builds endpoints the same way.

Endpoints also get `QoSOverridingOptions`, so a deployment can tune any topic's QoS in YAML
(`qos_overrides./spot1/map.publisher.depth: 50`) without code changes.
"""

from __future__ import annotations

import math
from typing import Mapping

from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rclpy.qos_overriding_options import QoSOverridingOptions

from achord_common.data_classes import (DataClass, Durability, History, QosSpec,
                                        qos_spec, Reliability, republisher_spec,
                                        TRANSPORT_QOS)

_RELIABILITY = {Reliability.RELIABLE: ReliabilityPolicy.RELIABLE,
                Reliability.BEST_EFFORT: ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {Durability.TRANSIENT_LOCAL: DurabilityPolicy.TRANSIENT_LOCAL,
               Durability.VOLATILE: DurabilityPolicy.VOLATILE}
_HISTORY = {History.KEEP_LAST: HistoryPolicy.KEEP_LAST, History.KEEP_ALL: HistoryPolicy.KEEP_ALL}


def to_profile(spec: QosSpec) -> QoSProfile:
    """Turn a plain QoS spec into an rclpy profile."""
    profile = QoSProfile(
        reliability=_RELIABILITY[spec.reliability],
        durability=_DURABILITY[spec.durability],
        history=_HISTORY[spec.history],
        depth=spec.depth,
    )
    if math.isfinite(spec.lifespan_s):
        profile.lifespan = Duration(nanoseconds=int(spec.lifespan_s * 1e9))
    return profile


def profile_for(data_class: DataClass,
                overrides: Mapping[str, object] | None = None) -> QoSProfile:
    """Return the rclpy profile of a data class, with optional per-topic overrides."""
    return to_profile(qos_spec(data_class, overrides))


def republisher_profile(data_class: DataClass, overrides: Mapping[str, object] | None,
                        depth: int) -> QoSProfile:
    """Return the rclpy profile of a Data Reporter republisher (bounded history)."""
    return to_profile(republisher_spec(data_class, overrides, depth))


KEY = profile_for(DataClass.KEY)
MISSION_CRITICAL = profile_for(DataClass.MISSION_CRITICAL)
TIME_SENSITIVE = profile_for(DataClass.TIME_SENSITIVE)
STATUS = profile_for(DataClass.STATUS)
TRANSPORT = to_profile(TRANSPORT_QOS)
GOAL_PROPOSALS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE,
                            history=HistoryPolicy.KEEP_LAST, depth=10)
"""goals/proposals: every proposal counts (a withdrawal must not be lost), none is replayed."""


def overriding_options() -> QoSOverridingOptions:
    """Let YAML override the usual policies of an endpoint (qos_overrides.<topic>...)."""
    return QoSOverridingOptions.with_default_policies()
