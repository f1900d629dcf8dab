"""
Adaptive resend timeout from measured end-to-end ACK round trips (RFC 6298 shape).

Samples come only from messages sent once (Karn's rule), so a late ACK of a resent message
cannot shrink the timeout. A sample runs from when the transport was expected to send the
message (see send_queue.py), so it measures the link, the transport's repairs and the
receiver's ACK batching; the queue in front of the message is added per message instead,
which keeps the timeout right both for an empty transport queue and for a deep one.
"""

from __future__ import annotations

import math


class RttEstimator:
    """Smoothed RTT, its variation, and the resend timeout derived from them."""

    def __init__(self, *, initial_rto_s: float = 1.0, min_rto_s: float = 1.0,
                 max_rto_s: float = 30.0) -> None:
        if not 0 < min_rto_s <= initial_rto_s <= max_rto_s:
            raise ValueError('need 0 < min_rto_s <= initial_rto_s <= max_rto_s')
        self.min_rto_s = min_rto_s
        self.max_rto_s = max_rto_s
        self.srtt_s = math.nan
        self.rttvar_s = math.nan
        self._rto_s = initial_rto_s
        self.samples = 0
        self._backed_off_at = -math.inf

    def sample(self, rtt_s: float) -> None:
        """Feed one measured round trip, in seconds."""
        if not math.isfinite(rtt_s) or rtt_s < 0:
            return
        if self.samples == 0:
            self.srtt_s = rtt_s
            self.rttvar_s = rtt_s / 2
        else:
            self.rttvar_s = 0.75 * self.rttvar_s + 0.25 * abs(self.srtt_s - rtt_s)
            self.srtt_s = 0.875 * self.srtt_s + 0.125 * rtt_s
        self.samples += 1
        self._rto_s = self.srtt_s + 4 * self.rttvar_s

    def back_off(self, now: float) -> None:
        """
        Double the timeout after a resend timer expired, until a round trip is measured.

        RFC 6298 5.5. Without it, a transport that queues a message longer than the timeout
        makes every message time out once: none is acknowledged on its first copy, Karn's
        rule leaves no sample, the timeout never grows and every byte crosses twice.
        Expiries within one timeout of the last back-off count once.
        """
        if now - self._backed_off_at < self.rto_s:
            return
        self._backed_off_at = now
        self._rto_s = min(self.max_rto_s, max(self.min_rto_s, self._rto_s) * 2)

    @property
    def rto_s(self) -> float:
        """Return the resend timeout, clamped to [min_rto_s, max_rto_s]."""
        return min(self.max_rto_s, max(self.min_rto_s, self._rto_s))
