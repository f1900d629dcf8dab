"""
Sets of sequence numbers as sorted disjoint ranges, and the Ack form of them.

An Ack says "everything <= cumulative, plus these ranges"; the receiver's state for a stream
is exactly that shape, so one class serves dedupe, acks and the store.
"""

from __future__ import annotations

import bisect
from typing import Iterable, Iterator


class SeqRangeSet:
    """Received sequence numbers: all of 1..cumulative plus disjoint ranges above it."""

    def __init__(self, cumulative: int = 0,
                 ranges: Iterable[tuple[int, int]] = ()) -> None:
        self.cumulative = cumulative
        self._firsts: list[int] = []
        self._lasts: list[int] = []
        for first, last in ranges:
            self.add_range(first, last)

    def __contains__(self, seq: int) -> bool:
        if seq <= self.cumulative:
            return True
        i = bisect.bisect_right(self._firsts, seq) - 1
        return i >= 0 and self._lasts[i] >= seq

    def add(self, seq: int) -> bool:
        """Add one number; return False if it was already present."""
        if seq in self:
            return False
        self.add_range(seq, seq)
        return True

    def add_range(self, first: int, last: int) -> None:
        """Add an inclusive range, merging with neighbours and the cumulative prefix."""
        if last < first:
            raise ValueError(f'range {first}..{last} is empty')
        if last <= self.cumulative:
            return
        first = max(first, self.cumulative + 1)
        lo = bisect.bisect_left(self._lasts, first - 1)
        hi = bisect.bisect_right(self._firsts, last + 1)
        if lo < hi:
            first = min(first, self._firsts[lo])
            last = max(last, self._lasts[hi - 1])
        self._firsts[lo:hi] = [first]
        self._lasts[lo:hi] = [last]
        self._compact()

    def advance_to(self, cumulative: int) -> None:
        """Treat everything <= cumulative as present (source skipped it or it was received)."""
        if cumulative > self.cumulative:
            self.cumulative = cumulative
            lo = bisect.bisect_right(self._lasts, cumulative)
            del self._firsts[:lo]
            del self._lasts[:lo]
            if self._firsts and self._firsts[0] <= cumulative:
                self._firsts[0] = cumulative + 1
            self._compact()

    def _compact(self) -> None:
        if self._firsts and self._firsts[0] <= self.cumulative + 1:
            self.cumulative = max(self.cumulative, self._lasts[0])
            del self._firsts[0]
            del self._lasts[0]

    def ranges(self, limit: int | None = None) -> list[tuple[int, int]]:
        """Return the ranges above cumulative, lowest first (at most `limit`)."""
        pairs = zip(self._firsts, self._lasts)
        if limit is None:
            return list(pairs)
        return [pair for _, pair in zip(range(limit), pairs)]

    def highest(self) -> int:
        """Return the highest number present (cumulative if no ranges)."""
        return self._lasts[-1] if self._lasts else self.cumulative

    def __iter__(self) -> Iterator[int]:
        """Iterate over the numbers above cumulative."""
        for first, last in zip(self._firsts, self._lasts):
            yield from range(first, last + 1)


def encode_ranges(ranges: Iterable[tuple[int, int]]) -> str:
    """Write ranges as '3-5,9-9' for the store."""
    return ','.join(f'{a}-{b}' for a, b in ranges)


def decode_ranges(text: str) -> list[tuple[int, int]]:
    """Read ranges written by `encode_ranges`; raise ValueError on anything else."""
    if not text:
        return []
    out = []
    for part in text.split(','):
        first, _, last = part.partition('-')
        out.append((int(first), int(last)))
    return out
