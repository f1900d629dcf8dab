"""
When link_status goes out before its period.

The Data Reporter paces each peer to the rate the last link_status gave and hands nothing over
while it says the peer is unreachable. Sent only every `status_period_s` (1 s), a report taken
while a link starts (its path rate at 16 kB/s, growing 1.5 x per round trip) held the reporter
at that rate for up to a second while the link could carry ten times as much, so the key
stream queued behind it (the steady benchmark's first second: latency p99 0.8-2.5 s against
0.13 s after it), and a link that came back was fed up to a second late. A report therefore
also goes out, at most every `min_interval_s`, when a peer appears, comes up or goes down, or
the rate it reports rises to `RISE` times or falls to `FALL` times what the last report said
(the path rate's 20 % cuts alone do not trigger one: the periodic report follows them).
The look every `min_interval_s` takes only those two figures per peer (`LinkView`,
Engine.link_views); the full link figures are built only for a report that goes out.
"""

from __future__ import annotations

import math
from typing import Iterable, Mapping

from achord_mm_bridge.peer_link import LinkStats, LinkView

#: A rate this many times the last report's goes out early.
RISE = 1.25
#: A rate this fraction of the last report's goes out early.
FALL = 0.67


def link_views(links: Iterable[LinkStats]) -> dict[str, LinkView]:
    """Return, per peer, the part of its link figures the trigger compares."""
    return {link.peer: LinkView(link.connected, link.send_rate_bytes_per_s) for link in links}


class StatusTrigger:
    """Decides whether a link_status is due before the next periodic one."""

    def __init__(self, min_interval_s: float) -> None:
        if not min_interval_s >= 0:
            raise ValueError(f'min_interval_s {min_interval_s} must be >= 0')
        self.min_interval_s = min_interval_s
        self._sent_at = -math.inf
        self._last: dict[str, LinkView] = {}

    def sent(self, now: float, views: Mapping[str, LinkView]) -> None:
        """Record a report that went out (periodic or early)."""
        self._sent_at = now
        self._last = dict(views)

    def due(self, now: float, views: Mapping[str, LinkView]) -> bool:
        """Return whether a report should go out now, before its period."""
        if self.min_interval_s <= 0 or now - self._sent_at < self.min_interval_s:
            return False
        return any(self._changed(self._last.get(peer), view) for peer, view in views.items())

    @staticmethod
    def _changed(last: LinkView | None, view: LinkView) -> bool:
        if last is None or last.connected != view.connected:
            return True
        rate, before = view.rate_bytes_per_s, last.rate_bytes_per_s
        if not (math.isfinite(rate) and math.isfinite(before)):
            return False
        return (rate > 0 and rate >= before * RISE) or (before > 0 and rate <= before * FALL)
