"""
Latest value wins: one slot per (source, destination, topic) for time-sensitive samples.

A sample put where an unsent one of the same key waits replaces it (SUPERSEDED), unless the
waiting one is newer (STALE: the put is dropped); a sample past its lifespan is never handed
out (`expire` removes it). Nothing is ever queued behind anything: at most one sample per key,
and at most `max_slots` keys. Pure: time is passed in.
"""

from __future__ import annotations

import enum
import math
from typing import Iterator


class Sample:
    """One time-sensitive sample and where it stands."""

    __slots__ = ('source', 'destination', 'topic', 'source_epoch', 'number', 'data',
                 'taken_at', 'lifespan_s', 'via')

    def __init__(self, *, source: str, destination: str, topic: str, source_epoch: int,
                 number: int, data: bytes, taken_at: float, lifespan_s: float,
                 via: str = '') -> None:
        self.source = source
        self.destination = destination
        self.topic = topic
        #: The source bridge's epoch and its number for the sample: (epoch, number) orders
        #: the samples of one (source, topic); a restarted source has a newer epoch.
        self.source_epoch = source_epoch
        self.number = number
        self.data = data
        #: When it was taken, on this bridge's clock (arrival minus the age it carried).
        self.taken_at = taken_at
        self.lifespan_s = lifespan_s
        #: The peer it arrived from ('' when taken from a local topic).
        self.via = via

    @property
    def key(self) -> tuple[str, str, str]:
        """Return (source, destination, topic): what one slot holds the newest of."""
        return (self.source, self.destination, self.topic)

    @property
    def order(self) -> tuple[int, int]:
        """Return (source epoch, number): larger is newer."""
        return (self.source_epoch, self.number)

    def age_s(self, now: float) -> float:
        """Return how long ago it was taken."""
        return now - self.taken_at

    def expired(self, now: float) -> bool:
        """Return whether it is older than its lifespan."""
        return now - self.taken_at > self.lifespan_s

    def __repr__(self) -> str:
        return (f'Sample({self.source}->{self.destination} {self.topic} '
                f'#{self.source_epoch}.{self.number}, {len(self.data)} B)')


class Put(enum.Enum):
    """What `LatestSlots.put` did."""

    STORED = 'stored'
    SUPERSEDED = 'superseded'  # replaced an older unsent sample of the same key
    STALE = 'stale'  # the waiting sample is newer: this one was dropped
    FULL = 'full'  # a new key, and max_slots keys already wait


class LatestSlots:
    """At most one waiting sample per key, the newest; none past its lifespan."""

    def __init__(self, max_slots: int = 4096) -> None:
        if max_slots < 1:
            raise ValueError(f'max_slots {max_slots} must be >= 1')
        self.max_slots = max_slots
        self._slots: dict[tuple[str, str, str], Sample] = {}

    def __len__(self) -> int:
        return len(self._slots)

    def __bool__(self) -> bool:
        return bool(self._slots)

    def keys(self) -> list[tuple[str, str, str]]:
        """Return the keys with a waiting sample, the longest-waiting key first."""
        return list(self._slots)

    def __iter__(self) -> Iterator[Sample]:
        return iter(self._slots.values())

    def put(self, sample: Sample) -> Put:
        """Store a sample in its key's slot (latest wins)."""
        key = sample.key
        waiting = self._slots.get(key)
        if waiting is None:
            if len(self._slots) >= self.max_slots:
                return Put.FULL
            self._slots[key] = sample
            return Put.STORED
        if sample.order <= waiting.order:
            return Put.STALE
        self._slots[key] = sample  # keeps the key's place: a busy key cannot jump the line
        return Put.SUPERSEDED

    def pop(self, key: tuple[str, str, str]) -> Sample:
        """Take the waiting sample of a key (KeyError if none)."""
        return self._slots.pop(key)

    def expire(self, now: float) -> int:
        """Remove every sample past its lifespan; return how many."""
        gone = [key for key, sample in self._slots.items() if sample.expired(now)]
        for key in gone:
            del self._slots[key]
        return len(gone)

    def take_all(self, now: float) -> tuple[list[Sample], int]:
        """Return every waiting sample within its lifespan, and how many had expired."""
        expired = self.expire(now)
        samples = list(self._slots.values())
        self._slots.clear()
        return samples, expired

    def next_expiry(self) -> float:
        """Return when the first waiting sample expires (inf if none wait)."""
        return min((s.taken_at + s.lifespan_s for s in self._slots.values()), default=math.inf)
