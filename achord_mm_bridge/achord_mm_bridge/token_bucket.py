"""
Token buckets, and the link scheduler that shares one link's budget among topics.

Buckets may run into debt by at most one send: a sender may go when it has any tokens and
pays the full size afterwards, so the long-run rate is exact without splitting datagrams.
A topic sends first from its own allocation, by priority (mission-critical first); when the
link has budget that no allocated topic can use, a work-conserving link lends it, again by
priority, charging only the link, so a topic's guarantee is never eaten by borrowing.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Mapping


class TokenBucket:
    """Bytes per second with a burst; `now` is injected so timing is exact in tests."""

    __slots__ = ('rate', 'burst', 'tokens', 'last', 'charged')

    def __init__(self, rate: float, burst: float, now: float) -> None:
        if not rate > 0:
            raise ValueError(f'token bucket rate {rate} must be > 0')
        if not burst > 0:
            raise ValueError(f'token bucket burst {burst} must be > 0')
        self.rate = rate
        self.burst = burst
        self.tokens = burst
        self.last = now
        #: Every byte ever charged (what the bucket let through).
        self.charged = 0.0

    def refill(self, now: float) -> float:
        """Add the tokens earned since the last call; return the balance."""
        elapsed = now - self.last
        if elapsed > 0:
            self.tokens = min(self.burst, self.tokens + elapsed * self.rate)
            self.last = now
        return self.tokens

    def can_send(self, now: float) -> bool:
        """Return whether the bucket has any tokens."""
        return self.refill(now) > 0

    def charge(self, size: float) -> None:
        """Pay for a send (may leave a debt)."""
        self.tokens -= size
        self.charged += size

    def time_until_positive(self, now: float) -> float:
        """Return the seconds until the bucket has tokens again (0 if it has)."""
        tokens = self.refill(now)
        if tokens > 0:
            return 0.0
        return (-tokens) / self.rate + 1e-9

    def set_rate(self, rate: float, burst: float | None = None) -> None:
        """Change the rate (and burst) without losing the balance."""
        if not rate > 0:
            raise ValueError(f'token bucket rate {rate} must be > 0')
        self.rate = rate
        if burst is not None:
            self.burst = burst
        self.tokens = min(self.tokens, self.burst)


@dataclass(frozen=True)
class Allocation:
    """A topic's share of a link: rate and burst in bytes, priority (lower goes first)."""

    rate_bytes_per_s: float
    burst_bytes: float
    priority: int


@dataclass(frozen=True)
class Grant:
    """Permission for one topic to send up to `max_bytes` now."""

    topic: str
    max_bytes: int
    borrowed: bool


class LinkScheduler:
    """Decide which topic may use one link next, under the link budget and allocations."""

    def __init__(self, link: TokenBucket, allocations: Mapping[str, Allocation], *,
                 work_conserving: bool, default_priority: int = 2,
                 priorities: Mapping[str, int] | None = None,
                 quantum_bytes: int = 16384) -> None:
        self.link = link
        self.priorities = dict(priorities or {})
        self.work_conserving = work_conserving
        self.default_priority = default_priority
        self.quantum_bytes = quantum_bytes
        self.allocations = dict(allocations)
        self.buckets = {name: TokenBucket(a.rate_bytes_per_s, a.burst_bytes, link.last)
                        for name, a in allocations.items()}
        self._turn = 0
        self._factor = 1.0

    def set_allocations(self, allocations: Mapping[str, Allocation], now: float) -> None:
        """
        Take new topic allocations on a running link (a parameter changed in the field).

        What each bucket earned at its old rate up to now is kept (capped by the new burst);
        a topic whose allocation went to 0 becomes unallocated (only the link limits it), a
        new one starts with a full bucket. The path's scale still applies.
        """
        self.allocations = dict(allocations)
        for name in [n for n in self.buckets if n not in self.allocations]:
            del self.buckets[name]
        for name, alloc in self.allocations.items():
            rate = alloc.rate_bytes_per_s * self._factor
            bucket = self.buckets.get(name)
            if bucket is None:
                self.buckets[name] = TokenBucket(rate, alloc.burst_bytes, now)
            else:
                bucket.refill(now)
                bucket.set_rate(rate, alloc.burst_bytes)

    def scale(self, factor: float) -> None:
        """Run every topic allocation at `factor` of its configured rate (the path's share)."""
        factor = min(1.0, max(factor, 1e-6))
        self._factor = factor
        for name, alloc in self.allocations.items():
            bucket = self.buckets[name]
            if bucket.rate != alloc.rate_bytes_per_s * factor:
                bucket.set_rate(alloc.rate_bytes_per_s * factor)

    def priority(self, topic: str) -> int:
        """Return the priority of a topic: its allocation's, else `priorities`, else default."""
        alloc = self.allocations.get(topic)
        if alloc is not None:
            return alloc.priority
        return self.priorities.get(topic, self.default_priority)

    def grant(self, backlog: Mapping[str, int], now: float, *,
              filling: bool = False) -> Grant | None:
        """
        Pick the topic to serve next among those with bytes waiting, or None.

        `filling`: the link already allowed the datagram being built (packing fills it with
        more messages), so only the topics' own buckets decide; the caller bounds the size.
        """
        if filling:
            self.link.refill(now)
            link_tokens = math.inf
        elif not self.link.can_send(now):
            return None
        else:
            link_tokens = self.link.tokens
        waiting = [t for t, size in backlog.items() if size > 0]
        if not waiting:
            return None
        self._turn += 1
        order = self._order(waiting)
        for topic in order:
            bucket = self.buckets.get(topic)
            if bucket is None:
                # Unallocated topic: only the link limits it.
                return Grant(topic, self._size(link_tokens, backlog[topic]), False)
            if bucket.can_send(now):
                size = self._size(min(link_tokens, bucket.tokens), backlog[topic])
                return Grant(topic, size, False)
        if self.work_conserving:
            topic = order[0]
            return Grant(topic, self._size(link_tokens, backlog[topic]), True)
        return None

    def _order(self, waiting: list[str]) -> list[str]:
        # Priority first; equal priorities take turns so none starves another.
        names = sorted(waiting)
        count = len(names)
        turn = self._turn
        ranked = sorted(range(count), key=lambda i: (self.priority(names[i]), (i - turn) % count))
        return [names[i] for i in ranked]

    def _size(self, tokens: float, waiting: int) -> int:
        return max(1, int(min(tokens, waiting, self.quantum_bytes)))

    def charge(self, grant: Grant, size: float) -> None:
        """Pay for what a grant actually sent."""
        self.link.charge(size)
        bucket = self.buckets.get(grant.topic)
        if bucket is not None and not grant.borrowed:
            bucket.charge(size)

    def next_ready(self, backlog: Mapping[str, int], now: float) -> float:
        """Return the seconds until some waiting topic could be granted (inf if none)."""
        waiting = [t for t, size in backlog.items() if size > 0]
        if not waiting:
            return math.inf
        wait = self.link.time_until_positive(now)
        if self.work_conserving:
            return wait
        topic_wait = math.inf
        for topic in waiting:
            bucket = self.buckets.get(topic)
            topic_wait = min(topic_wait, 0.0 if bucket is None
                             else bucket.time_until_positive(now))
        return max(wait, topic_wait)
