"""
Freshness of time-sensitive samples at a receiver: only something newer than all before.

Per key (source, destination, topic) the newest (source epoch, number) accepted so far; a
sample at or below it is stale (a late, reordered or duplicated copy) and is refused. The
number of keys is bounded: the key not heard from longest is forgotten first (then one late
copy of it could pass once; `evicted` counts how often that room was needed). Pure.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Hashable


class FreshnessFilter:
    """Accept a sample only if it is newer than every sample of its key accepted before."""

    def __init__(self, max_keys: int = 4096) -> None:
        if max_keys < 1:
            raise ValueError(f'max_keys {max_keys} must be >= 1')
        self.max_keys = max_keys
        self.evicted = 0
        self._newest: OrderedDict[Hashable, tuple[int, int]] = OrderedDict()

    def accept(self, key: Hashable, order: tuple[int, int]) -> bool:
        """Record `order` for `key` and return True if it is newer than the newest seen."""
        newest = self._newest.get(key)
        if newest is not None:
            if order <= newest:
                return False
            self._newest.move_to_end(key)
        elif len(self._newest) >= self.max_keys:
            self._newest.popitem(last=False)
            self.evicted += 1
        self._newest[key] = order
        return True

    def newest(self, key: Hashable) -> tuple[int, int] | None:
        """Return the newest order accepted for a key, or None."""
        return self._newest.get(key)
