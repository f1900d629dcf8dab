"""
Selective-repeat ARQ per peer: sender window, SACK bitmaps, RFC 6298 RTO, liveness.

The sender keeps every unacknowledged datagram exactly as sent, so a retransmission repeats
the missing datagram byte for byte (same sequence number, same tag) and nothing else. The
receiver side is a `ReplayWindow` (auth.py) plus an ACK schedule. Bitmaps are Python ints:
setting and shifting thousands of bits costs far less than a loop over them.
"""

from __future__ import annotations

from collections import deque
import math
from typing import Any

from achord_mm_bridge.auth import ReplayWindow, Verdict


class RtoEstimator:
    """Retransmission timeout from measured RTT, as RFC 6298 computes it, with backoff."""

    ALPHA = 1 / 8
    BETA = 1 / 4
    K = 4

    def __init__(self, *, initial_s: float = 1.0, min_s: float = 0.2, max_s: float = 60.0,
                 granularity_s: float = 0.001) -> None:
        self.initial_s = initial_s
        self.min_s = min_s
        self.max_s = max_s
        self.granularity_s = granularity_s
        self.srtt: float | None = None
        self.rttvar = 0.0
        self.rto = initial_s
        self.backoffs = 0

    def sample(self, rtt: float) -> None:
        """Take one RTT measurement (never from a retransmitted datagram: Karn)."""
        if self.srtt is None:
            self.srtt = rtt
            self.rttvar = rtt / 2
        else:
            self.rttvar = (1 - self.BETA) * self.rttvar + self.BETA * abs(self.srtt - rtt)
            self.srtt = (1 - self.ALPHA) * self.srtt + self.ALPHA * rtt
        self.backoffs = 0
        self.rto = self._computed()

    def backoff(self) -> None:
        """Double the timeout after it expired (RFC 6298 section 5.5)."""
        self.backoffs += 1
        self.rto = min(self.rto * 2, self.max_s)

    def clear_backoff(self) -> None:
        """Return to the measured timeout (the peer answered again)."""
        self.backoffs = 0
        self.rto = self._computed() if self.srtt is not None else self.initial_s

    def _computed(self) -> float:
        assert self.srtt is not None
        rto = self.srtt + max(self.granularity_s, self.K * self.rttvar)
        return min(max(rto, self.min_s), self.max_s)


class InFlight:
    """One sent, not yet acknowledged datagram."""

    __slots__ = ('datagram', 'sent_at', 'tx_count', 'size', 'msg', 'queued')

    def __init__(self, datagram: bytes, sent_at: float, size: int, msg: Any) -> None:
        self.datagram = datagram
        self.sent_at = sent_at
        self.tx_count = 1
        self.size = size
        self.msg = msg
        self.queued = False


def _bits(value: int):
    """Yield the indexes of the set bits of a non-negative int, lowest first."""
    while value:
        low = value & -value
        yield low.bit_length() - 1
        value ^= low


class ArqSender:
    """Sender half of selective repeat towards one peer."""

    def __init__(self, *, window: int, rto: RtoEstimator, dupthresh: int = 3) -> None:
        if window < 1:
            raise ValueError(f'send window {window} must be >= 1')
        self.window = window
        self.rto = rto
        self.dupthresh = dupthresh
        self.next_seq = 1
        self.base = 1
        self.inflight: dict[int, InFlight] = {}
        self.sacked = 0
        self.retx: deque[int] = deque()
        self._scan = 1
        self.retransmitted = 0
        self.timeouts = 0
        self._heard_since_timeout = True
        self._last_timeout_at = -math.inf
        self.sent_datagrams = 0

    @property
    def room(self) -> int:
        """Return how many new datagrams the window allows now."""
        return self.window - (self.next_seq - self.base)

    def allocate(self) -> int:
        """Return the next sequence number (the caller sends it and calls `sent`)."""
        seq = self.next_seq
        self.next_seq += 1
        return seq

    def sent(self, seq: int, datagram: bytes, size: int, msg: Any, now: float) -> None:
        """Record a first transmission."""
        self.inflight[seq] = InFlight(datagram, now, size, msg)
        self.sent_datagrams += 1

    def on_ack(self, cum: int, mask: int, now: float) -> list[InFlight]:
        """Apply a selective ACK; return the datagrams it newly acknowledged."""
        newly: list[InFlight] = []
        inflight = self.inflight
        cum = min(cum, self.next_seq)
        base = self.base
        if cum > base:
            for seq in range(base, cum):
                f = inflight.pop(seq, None)
                if f is not None:
                    newly.append(f)
            self.sacked >>= cum - base
            base = self.base = cum
        offset = cum + 1 - base
        aligned = mask << offset if offset >= 0 else mask >> -offset
        aligned &= (1 << max(0, self.next_seq - base)) - 1
        new = aligned & ~self.sacked
        if new:
            self.sacked |= new
            for j in _bits(new):
                f = inflight.pop(base + j, None)
                if f is not None:
                    newly.append(f)
        if self.sacked & 1:
            ones = (~self.sacked & (self.sacked + 1)).bit_length() - 1
            self.sacked >>= ones
            self.base += ones
        if not inflight:
            self.base = self.next_seq
            self.sacked = 0
        latest = -math.inf
        for f in newly:
            if f.tx_count == 1 and f.sent_at > latest:
                latest = f.sent_at
        if latest > -math.inf:
            self.rto.sample(max(0.0, now - latest))
        if newly:
            self._heard_since_timeout = True
        if self.sacked:
            self._fast_retransmit(self.base + self.sacked.bit_length() - 1, now)
        return newly

    def _fast_retransmit(self, highest_sacked: int, now: float) -> None:
        # A hole with `dupthresh` later arrivals reported is lost: queue it once; if the copy
        # is lost too, the RTO finds it.
        limit = highest_sacked - self.dupthresh
        inflight = self.inflight
        for seq in range(max(self._scan, self.base), limit + 1):
            f = inflight.get(seq)
            if f is not None and f.tx_count == 1 and not f.queued:
                self._queue(seq, f, now)
        self._scan = max(self._scan, limit + 1)

    def _queue(self, seq: int, f: InFlight, now: float) -> None:
        f.queued = True
        del self.inflight[seq]
        self.inflight[seq] = f
        f.sent_at = now
        self.retx.append(seq)

    def check_timeouts(self, now: float) -> int:
        """
        Queue every datagram whose RTO expired.

        Back off only if the peer said nothing since the previous expiry: a peer that keeps
        answering is there and lost those datagrams (the token bucket, not the RTO, paces
        the link); silence means slow down.
        """
        deadline = now - self.rto.rto
        expired = []
        for seq, f in self.inflight.items():
            if f.sent_at > deadline:
                break
            expired.append(seq)
        for seq in expired:
            f = self.inflight[seq]
            if f.queued:
                del self.inflight[seq]
                self.inflight[seq] = f
                f.sent_at = now
            else:
                self._queue(seq, f, now)
        if expired:
            self.timeouts += 1
            # Expiries within one RTO of the last belong to the same silence: back off once.
            if not self._heard_since_timeout and now - self._last_timeout_at >= self.rto.rto:
                self.rto.backoff()
            self._heard_since_timeout = False
            self._last_timeout_at = now
        return len(expired)

    def peer_heard(self) -> None:
        """Note that the peer answered (an ACK, probe or datagram of any kind)."""
        self._heard_since_timeout = True

    def next_timeout(self) -> float:
        """Return when the oldest datagram's RTO expires (inf with nothing in flight)."""
        for f in self.inflight.values():
            return f.sent_at + self.rto.rto
        return math.inf

    def pop_retransmission(self, now: float) -> InFlight | None:
        """Return the next datagram to send again, updating its timing (or None)."""
        while self.retx:
            seq = self.retx.popleft()
            f = self.inflight.get(seq)
            if f is None or not f.queued:
                continue
            f.queued = False
            f.tx_count += 1
            f.sent_at = now
            del self.inflight[seq]
            self.inflight[seq] = f
            self.retransmitted += 1
            return f
        return None

    def requeue_unacked(self, now: float) -> int:
        """Mark every unacknowledged datagram for retransmission (after a link came back)."""
        count = 0
        for seq, f in list(self.inflight.items()):
            if not f.queued:
                self._queue(seq, f, now)
                count += 1
        return count

    def reset_timers(self, now: float) -> None:
        """Restart every timer (the link just came back; wait for its ACK before judging)."""
        for f in self.inflight.values():
            f.sent_at = now

    def abandon(self) -> list[InFlight]:
        """Forget everything in flight (the peer restarted); return what was dropped."""
        dropped = list(self.inflight.values())
        self.inflight.clear()
        self.retx.clear()
        self.base = self.next_seq
        self.sacked = 0
        self._scan = self.next_seq
        return dropped

    @property
    def inflight_bytes(self) -> int:
        """Return payload bytes sent and not yet acknowledged."""
        return sum(f.size for f in self.inflight.values())


class ArqReceiver:
    """Receiver half towards one peer: which seqs arrived, and when to say so."""

    def __init__(self, *, span: int, ack_every: int, ack_delay_s: float) -> None:
        self.window = ReplayWindow(span)
        self.ack_every = ack_every
        self.ack_delay_s = ack_delay_s
        self.unacked = 0
        self.ack_due = math.inf

    def on_data(self, seq: int, now: float) -> Verdict:
        """Record a DATA seq; schedule an ACK. Duplicates are re-acknowledged soon."""
        verdict = self.window.accept(seq)
        if verdict is Verdict.ACCEPT:
            self.unacked += 1
            if self.unacked >= self.ack_every:
                self.ack_due = now
            elif self.ack_due == math.inf:
                self.ack_due = now + self.ack_delay_s
        elif verdict is Verdict.DUPLICATE or verdict is Verdict.TOO_OLD:
            self.ack_due = min(self.ack_due, now + self.ack_delay_s)
        return verdict

    def ack_now(self) -> None:
        """Ask for an ACK at the next send opportunity (a probe arrived)."""
        self.ack_due = -math.inf

    def ack_sent(self) -> None:
        """Clear the ACK schedule."""
        self.unacked = 0
        self.ack_due = math.inf


class Liveness:
    """Whether a peer answers: down after `dead_after_s` of silence, up on the next word."""

    def __init__(self, *, dead_after_s: float, keepalive_s: float,
                 unreachable_probe_s: float | None = None) -> None:
        self.dead_after_s = dead_after_s
        self.keepalive_s = keepalive_s
        # A returning peer is found within about this: it sets when a drain can start.
        self.unreachable_probe_s = keepalive_s if unreachable_probe_s is None \
            else unreachable_probe_s
        self.connected = False
        self.last_heard = -math.inf
        self.last_probe = -math.inf
        self.went_down = 0
        self.came_up = 0

    def heard(self, now: float) -> bool:
        """Record a valid datagram from the peer; return True if the link just came up."""
        self.last_heard = now
        if not self.connected:
            self.connected = True
            self.came_up += 1
            return True
        return False

    def update(self, now: float) -> bool:
        """Return True if the link just went down."""
        if self.connected and now - self.last_heard > self.dead_after_s:
            self.connected = False
            self.went_down += 1
            return True
        return False

    @property
    def probe_period_s(self) -> float:
        """Return the probe period: keepalive while connected, faster while unreachable."""
        return self.keepalive_s if self.connected else self.unreachable_probe_s

    def probe_due(self, now: float) -> bool:
        """Return whether to send a keepalive / probe now."""
        period = self.probe_period_s
        return now - self.last_heard >= period and now - self.last_probe >= period

    def probed(self, now: float) -> None:
        """Record that a probe was sent."""
        self.last_probe = now

    def next_event(self) -> float:
        """Return the next time a probe or a down transition may happen."""
        probe = max(self.last_heard, self.last_probe) + self.probe_period_s
        if self.connected:
            return min(probe, self.last_heard + self.dead_after_s + 1e-6)
        return probe
