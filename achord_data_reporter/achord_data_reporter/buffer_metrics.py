"""
Measured drain rate of a queue and the transfer time autonomy reads from it.

The rate is bytes acknowledged over a sliding window, measured from the first ACK in the
window so that it has no ramp-up bias after a reconnect (an exponential average would start
at zero and overstate the transfer time for several time constants).
"""

from __future__ import annotations

from collections import deque
import math


class DrainRateMeter:
    """Bytes per second acknowledged recently."""

    def __init__(self, window_s: float = 5.0) -> None:
        if window_s <= 0:
            raise ValueError(f'window_s = {window_s} must be > 0')
        self.window_s = window_s
        self._events: deque[tuple[float, int]] = deque()
        self._sum = 0

    def acked(self, nbytes: int, now: float) -> None:
        """Record bytes acknowledged at `now`."""
        if nbytes > 0:
            self._events.append((now, nbytes))
            self._sum += nbytes
        self._expire(now)

    def _expire(self, now: float) -> None:
        while self._events and self._events[0][0] < now - self.window_s:
            self._sum -= self._events.popleft()[1]

    def measured(self, now: float) -> bool:
        """Return whether the window holds enough ACKs, over long enough, to trust the rate."""
        self._expire(now)
        if len(self._events) < 2:
            return False
        return now - self._events[0][0] >= min(1.0, self.window_s / 2)

    def rate(self, now: float) -> float:
        """Return the smoothed rate in bytes/s (0 when nothing was acknowledged lately)."""
        self._expire(now)
        if not self._events:
            return 0.0
        first_t, first_b = self._events[0]
        span = now - first_t
        if span <= 0 or len(self._events) < 2:
            # One ACK so far: the rate is its bytes over the time since the window opened.
            return self._sum / max(span, self.window_s) if span > 0 else 0.0
        return (self._sum - first_b) / span


def eta_s(queued_bytes: int, rate_bytes_per_s: float) -> float:
    """Return the time to drain `queued_bytes` at the rate (inf while nothing drains)."""
    if queued_bytes <= 0:
        return 0.0
    if rate_bytes_per_s <= 0:
        return math.inf
    return queued_bytes / rate_bytes_per_s
