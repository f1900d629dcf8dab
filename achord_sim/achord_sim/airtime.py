"""
One direction of a simulated radio link: datagrams queue for airtime, then may be lost.

A lost frame still used its airtime, as on a real radio; a datagram that would wait longer
than the queue allows is dropped on arrival (tail drop). Time and randomness are injected.
"""

from __future__ import annotations

from dataclasses import dataclass
import random


@dataclass
class AirtimeCounters:
    """What happened to the datagrams offered to one direction of a link."""

    delivered: int = 0
    lost: int = 0
    queue_drops: int = 0
    link_down_drops: int = 0
    delivered_bytes: int = 0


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
        if self.rate_bytes_per_s <= 0.0:
            self.counters.link_down_drops += 1
            return None
        start = max(now_s, self._next_free_s)
        if start - now_s > self._max_queue_s:
            self.counters.queue_drops += 1
            return None
        self._next_free_s = start + size_bytes / self.rate_bytes_per_s
        if self._rng.random() < self.loss:
            self.counters.lost += 1
            return None
        self.counters.delivered += 1
        self.counters.delivered_bytes += size_bytes
        return self._next_free_s + self._latency_s
