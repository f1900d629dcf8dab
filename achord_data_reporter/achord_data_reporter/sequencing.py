"""
Sequence numbers per (source, topic): start at 1, strictly increasing, never reused.

The counter is restored from the store after a restart; a number is only handed to the
network once the store has committed it, so a crash can never make a number mean two messages.
"""

from __future__ import annotations


class SequenceCounter:
    """Next sequence number of each topic this robot is the source of."""

    def __init__(self, next_seq: dict[str, int] | None = None) -> None:
        self._next: dict[str, int] = dict(next_seq or {})

    def take(self, topic: str) -> int:
        """Return the next number of `topic` and advance."""
        seq = self._next.get(topic, 1)
        self._next[topic] = seq + 1
        return seq

    def peek(self, topic: str) -> int:
        """Return the number the next message of `topic` will get."""
        return self._next.get(topic, 1)
