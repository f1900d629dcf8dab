"""
One radio transmitter: datagrams queue for airtime, then may be lost.

A lost frame still used its airtime, as on a real radio; a datagram that would wait longer
than the queue allows is dropped on arrival (tail drop). Time and randomness are injected.
`admit` uses the link quality set by `set_quality` (one direction of a point-to-point link);
`transmit` takes the rate and loss per datagram, so one mesh radio can send to whichever
neighbour each datagram's next hop is while all of them share its airtime.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import random
from typing import NamedTuple


@dataclass
class AirtimeCounters:
    """What happened to the datagrams offered to one direction of a link."""

    delivered: int = 0
    lost: int = 0
    queue_drops: int = 0
    link_down_drops: int = 0
    delivered_bytes: int = 0
    # Datagrams that used airtime (delivered or lost) and the airtime they used, in s.
    sent: int = 0
    busy_s: float = 0.0


class Outcome(enum.Enum):
    """What became of one datagram offered to a transmitter."""

    DELIVERED = 'delivered'
    LOST = 'lost'
    QUEUE_DROP = 'queue_drop'
    LINK_DOWN = 'link_down'


class Transmission(NamedTuple):
    """The outcome of one datagram and, when delivered, when it reaches the far end."""

    outcome: Outcome
    arrive_s: float | None = None


class Airtime:
    """Admits datagrams at the link's rate and decides which ones the channel loses."""

    def __init__(self, rng: random.Random, *, max_queue_s: float = 0.25,
                 latency_s: float = 0.002) -> None:
        self._rng = rng
        self._max_queue_s = max_queue_s
        self._latency_s = latency_s
        self._next_free_s = 0.0
        self.loss = 0.0
        self.rate_bytes_per_s = 0.0
        self.counters = AirtimeCounters()

    def set_quality(self, *, loss: float, rate_bytes_per_s: float) -> None:
        """Change the link's loss probability (0..1) and rate (0: the link is down)."""
        if not 0.0 <= loss <= 1.0:
            raise ValueError(f'loss = {loss} must be in 0..1')
        if rate_bytes_per_s < 0:
            raise ValueError(f'rate_bytes_per_s = {rate_bytes_per_s} must be >= 0')
        self.loss = loss
        self.rate_bytes_per_s = rate_bytes_per_s

    def admit(self, now_s: float, size_bytes: int) -> float | None:
        """Return when the datagram arrives at the far end, or None when it does not."""
        return self.transmit(now_s, size_bytes, loss=self.loss,
                             rate_bytes_per_s=self.rate_bytes_per_s).arrive_s

    def transmit(self, now_s: float, size_bytes: int, *, loss: float,
                 rate_bytes_per_s: float) -> Transmission:
        """Queue one datagram at this rate and loss (0 rate: link down) and say what happened."""
        if rate_bytes_per_s <= 0.0:
            self.counters.link_down_drops += 1
            return Transmission(Outcome.LINK_DOWN)
        start = max(now_s, self._next_free_s)
        if start - now_s > self._max_queue_s:
            self.counters.queue_drops += 1
            return Transmission(Outcome.QUEUE_DROP)
        airtime_s = size_bytes / rate_bytes_per_s
        self._next_free_s = start + airtime_s
        self.counters.sent += 1
        self.counters.busy_s += airtime_s
        if self._rng.random() < loss:
            self.counters.lost += 1
            return Transmission(Outcome.LOST)
        self.counters.delivered += 1
        self.counters.delivered_bytes += size_bytes
        return Transmission(Outcome.DELIVERED, self._next_free_s + self._latency_s)
