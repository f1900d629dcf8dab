"""
How many bytes may go to one peer now, from what its transport reports.

The bridge reports, per peer, whether it is connected, the rate it can carry and the bytes it
holds unsent. The reporter keeps the bridge's queue for a peer under a window of about
`window_s` seconds of that rate: a reconnect then drains at the link's pace instead of
dumping the whole backlog into the bridge at once. Between reports (1 Hz) the bridge's queue
is estimated as a leaky bucket: it grows by what we hand over and drains at the reported rate;
a report can raise that estimate but not lower it below what the rate allows.
"""

from __future__ import annotations

import math


class LinkPacer:
    """Send window towards one peer."""

    def __init__(self, *, default_rate_bytes_per_s: float, window_s: float,
                 min_window_bytes: int, now: float) -> None:
        if default_rate_bytes_per_s <= 0 or window_s <= 0 or min_window_bytes < 1:
            raise ValueError('pacer needs a positive rate, window and minimum window')
        self.rate_bytes_per_s = default_rate_bytes_per_s
        self.window_s = window_s
        self.min_window_bytes = min_window_bytes
        self.connected = True
        self.reported = False
        #: Every byte ever handed to the transport for this peer.
        self.handed_bytes = 0.0
        self._level = 0.0
        self._at = now

    def report(self, *, connected: bool, rate_bytes_per_s: float, queued_bytes: int,
               now: float) -> None:
        """Take a link status report from the transport."""
        self.reported = True
        self.connected = connected
        if math.isfinite(rate_bytes_per_s) and rate_bytes_per_s > 0:
            self.rate_bytes_per_s = rate_bytes_per_s
        # The report is a snapshot taken a little earlier: what we handed over since is not in
        # it. Keep our own estimate when it is higher, so an optimistic report cannot open a
        # second window on top of the first.
        self._level = max(float(max(0, queued_bytes)), self.level(now))
        self._at = now

    @property
    def window_bytes(self) -> float:
        """Return the most the transport should hold for this peer."""
        return max(float(self.min_window_bytes), self.rate_bytes_per_s * self.window_s)

    def level(self, now: float) -> float:
        """Return the estimated bytes the transport still holds for this peer."""
        dt = max(0.0, now - self._at)
        return max(0.0, self._level - self.rate_bytes_per_s * dt)

    def may_send(self, now: float) -> bool:
        """Return whether one more message may be handed over now (it may overshoot once)."""
        return self.connected and self.level(now) < self.window_bytes

    def sent(self, nbytes: int, now: float) -> None:
        """Account for bytes handed to the transport."""
        self._level = self.level(now) + nbytes
        self._at = max(self._at, now)
        self.handed_bytes += nbytes

    def drained_bytes(self, now: float) -> float:
        """
        Return how many of the bytes handed over the transport no longer holds (estimated).

        A message handed over when `handed_bytes` reached M has left the transport (its
        peer bridge acknowledged it) once this passes M: what the transport still holds,
        as it reports it, was handed over before or with it.
        """
        return self.handed_bytes - self.level(now)
