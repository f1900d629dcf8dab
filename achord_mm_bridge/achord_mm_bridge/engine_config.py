"""
What the bridge protocol runs with: one frozen config, built and validated by config.py.

Its own module so that engine.py and peer_link.py, which both read it, do not import each
other.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

from achord_mm_bridge.framing import HEADER_BYTES
from achord_mm_bridge.path_rate import PathRateConfig
from achord_mm_bridge.token_bucket import Allocation


@dataclass(frozen=True)
class TimeSensitiveTopic:
    """A time-sensitive topic's share of every link and the type both ends must agree on."""

    rate_bytes_per_s: float
    burst_bytes: float
    #: 16-bit CRC of the type name, carried in each frame's topic_id and checked on arrival.
    type_id: int


@dataclass(frozen=True)
class EngineConfig:
    """Everything the protocol needs; built and validated by config.py from parameters."""

    robot_id: str
    epoch: int
    datagram_bytes: int = 1200
    #: Largest datagram path MTU discovery may raise a link to (pmtu.py); at most
    #: datagram_bytes (the default 0 too) means no discovery.
    max_datagram_bytes: int = 0
    window: int = 2048
    ack_every: int = 32
    ack_delay_s: float = 0.025
    rto_initial_s: float = 1.0
    rto_min_s: float = 0.2
    rto_max_s: float = 10.0
    dead_after_s: float = 2.0
    keepalive_s: float = 0.5
    unreachable_probe_s: float = 0.1
    reassembly_timeout_s: float = 30.0
    max_partial_bytes: int = 64 * 1024 * 1024
    max_message_bytes: int = 32 * 1024 * 1024
    max_queued_bytes: int = 64 * 1024 * 1024
    link_burst_s: float = 0.05
    min_burst_bytes: int = 16384
    work_conserving: bool = True
    allocations: Mapping[str, Allocation] = field(default_factory=dict)
    priorities: Mapping[str, int] = field(default_factory=dict)
    #: Time-sensitive topics by name: sent latest-wins under their own bucket, never queued.
    time_sensitive: Mapping[str, TimeSensitiveTopic] = field(default_factory=dict)
    max_batch: int = 256
    path_rate_control: bool = True
    path_rate: PathRateConfig = PathRateConfig()

    @property
    def largest_datagram_bytes(self) -> int:
        """Return the largest datagram a link may send (path MTU discovery's ceiling)."""
        return max(self.datagram_bytes, self.max_datagram_bytes)

    @property
    def chunk_bytes(self) -> int:
        """Return the message bytes one DATA datagram carries (tag assumed present)."""
        return self.datagram_bytes - HEADER_BYTES - 16
