"""Named counters for every drop, rejection and retry, and a once-per-reason logger."""

from __future__ import annotations

from collections import Counter
from typing import Callable


class Counters(Counter[str]):
    """Counts by name; shown in /diagnostics and printed by the benchmark."""

    def inc(self, name: str, amount: int = 1) -> None:
        """Add to a counter."""
        self[name] += amount


class LogOnce:
    """Log a message the first time its key appears; later ones are only counted."""

    def __init__(self, log: Callable[[str], None]) -> None:
        self._log = log
        self._seen: set[str] = set()

    def __call__(self, key: str, text: str) -> None:
        """Log `text` unless `key` was logged before."""
        if key not in self._seen:
            self._seen.add(key)
            self._log(text)
