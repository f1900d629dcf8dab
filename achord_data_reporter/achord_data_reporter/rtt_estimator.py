"""
Adaptive resend timeout from measured end-to-end ACK round trips (RFC 6298 shape).

Samples come only from messages sent once (Karn's rule), so a late ACK of a resent message
cannot shrink the timeout. A sample runs from when the transport was expected to send the
message (see send_queue.py), so it measures the link, the transport's repairs and the
receiver's ACK batching; the queue in front of the message is added per message instead,
which keeps the timeout right both for an empty transport queue and for a deep one.

The timeout never grows beyond what the link explains. When the transport reports its own
round trip to the peer, a silence far longer than that while the peer's transport answers is
the far reporter (killed, restarting), not the path: backing off to `max_rto_s` there would
leave a restarted receiver waiting half a minute for the resends. So back-off and per-message
backoff stop at `ceiling_s`, the larger of the measured end-to-end timeout and
`min_rto_s + LINK_RTTS x` the transport's RTT, and a lone sample that spans such an outage
(far above both) is not taken for the path's round trip.
"""

from __future__ import annotations

import math

# A silence longer than this many transport round trips (on top of min_rto_s) while the
# transport hears the peer is not explained by the link.
LINK_RTTS = 4.0
# A sample above OUTLIER_FACTOR x srtt and above the link's bound measures an outage of the far
# end; OUTLIERS_TO_ACCEPT such samples in a row mean the path really got slower.
OUTLIER_FACTOR = 3.0
OUTLIERS_TO_ACCEPT = 3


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
        self._initial_rto_s = initial_rto_s
        self.samples = 0
        self.outliers = 0
        self._outliers_in_row = 0
        self._backed_off_at = -math.inf
        self._link_rtt_s = math.nan

    def note_link_rtt(self, rtt_s: float) -> None:
        """Take the transport's own round trip to the peer (NaN or missing: unknown)."""
        self._link_rtt_s = rtt_s if math.isfinite(rtt_s) and rtt_s >= 0 else math.nan

    @property
    def link_bound_s(self) -> float:
        """Return the longest round trip the transport's link explains (inf if unknown)."""
        if math.isnan(self._link_rtt_s):
            return math.inf
        return self.min_rto_s + LINK_RTTS * self._link_rtt_s

    @property
    def base_rto_s(self) -> float:
        """Return the timeout from the measured round trips alone, without back-off."""
        if self.samples == 0:
            return self._clamp(self._initial_rto_s)
        return self._clamp(self.srtt_s + 4 * self.rttvar_s)

    @property
    def ceiling_s(self) -> float:
        """Return the most any timeout, backed off or per message, may reach now."""
        return self._clamp(max(self.base_rto_s, self.link_bound_s))

    def _clamp(self, value: float) -> float:
        return min(self.max_rto_s, max(self.min_rto_s, value))

    def sample(self, rtt_s: float) -> None:
        """Feed one measured round trip, in seconds."""
        if not math.isfinite(rtt_s) or rtt_s < 0:
            return
        if self.samples and rtt_s > max(OUTLIER_FACTOR * self.srtt_s, self.link_bound_s):
            self.outliers += 1
            self._outliers_in_row += 1
            if self._outliers_in_row < OUTLIERS_TO_ACCEPT:
                return
        self._outliers_in_row = 0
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
        self._rto_s = min(self.ceiling_s, max(self.min_rto_s, self._rto_s) * 2)

    @property
    def rto_s(self) -> float:
        """Return the resend timeout, clamped to [min_rto_s, ceiling_s]."""
        return min(self.ceiling_s, max(self.min_rto_s, self._rto_s))
