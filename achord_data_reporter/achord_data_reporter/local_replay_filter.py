"""
Recognise messages a local publisher replays to the restarted reporter.

Key and mission-critical publishers are transient-local: when the reporter restarts after a
crash, its new subscription gets the publisher's history again. Messages that were already
committed before the crash must not be queued twice; the ones taken from DDS but lost before
the commit must be queued now. A message is identified by (source timestamp, publication
sequence number), which DDS gives every sample and which is unique per publisher in practice.
"""

from __future__ import annotations

from collections import deque

Identity = tuple[int, int]


class LocalReplayFilter:
    """The identities of the last `capacity` messages taken from each local topic."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f'capacity = {capacity} must be >= 1')
        self.capacity = capacity
        self._order: dict[str, deque[Identity]] = {}
        self._seen: dict[str, set[Identity]] = {}

    def seen(self, topic: str, ident: Identity) -> bool:
        """Return whether this message was taken before."""
        return ident in self._seen.get(topic, ())

    def remember(self, topic: str, ident: Identity) -> None:
        """Record a taken message, forgetting the oldest beyond capacity."""
        order = self._order.setdefault(topic, deque())
        seen = self._seen.setdefault(topic, set())
        if ident in seen:
            return
        order.append(ident)
        seen.add(ident)
        while len(order) > self.capacity:
            seen.discard(order.popleft())

    def identities(self, topic: str) -> list[Identity]:
        """Return the remembered identities of a topic, oldest first."""
        return list(self._order.get(topic, ()))
