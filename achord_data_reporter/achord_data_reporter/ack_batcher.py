"""
When to send an ACK: batched, so ACK traffic stays a small fraction of the data.

A stream is acknowledged once `every` messages arrived since its last ACK, or `max_delay_s`
after the first unacknowledged one, whichever comes first. Duplicates count too: they mean
the sender missed an ACK and is resending.
"""

from __future__ import annotations

from typing import Hashable


class AckBatcher:
    """Pending ACK work per stream."""

    def __init__(self, *, max_delay_s: float, every: int) -> None:
        self.max_delay_s = max_delay_s
        self.every = every
        self._count: dict[Hashable, int] = {}
        self._since: dict[Hashable, float] = {}

    def received(self, stream: Hashable, now: float, count: int = 1) -> None:
        """Note messages (committed to the store) that the sender has not seen an ACK for."""
        self._count[stream] = self._count.get(stream, 0) + count
        self._since.setdefault(stream, now)

    def due(self, now: float) -> list[Hashable]:
        """Return the streams to acknowledge now, and forget their pending work."""
        out = [s for s, n in self._count.items()
               if n >= self.every or now - self._since[s] >= self.max_delay_s]
        for stream in out:
            del self._count[stream]
            del self._since[stream]
        return out

    def pending(self) -> int:
        """Return the streams waiting for an ACK."""
        return len(self._count)
