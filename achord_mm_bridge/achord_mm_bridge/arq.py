"""
Selective-repeat ARQ per peer: sender window, SACK bitmaps, RFC 6298 RTO, liveness.

The sender keeps every unacknowledged datagram exactly as sent, so a retransmission repeats
the missing datagram byte for byte (same sequence number, same tag) and nothing else. The
receiver side is a `ReplayWindow` (auth.py) plus an ACK schedule. Bitmaps are Python ints:
setting and shifting thousands of bits costs far less than a loop over them.

The timeout never locks below the real round trip (a queue that fills after the first
samples were taken): an expiry with no valid sample since the previous one backs the
timeout off, whether or not the peer still answers (RFC 6298 5.5 with Karn: only a first
transmission's ACK clears it), and an ACK that comes back for a first retransmission sooner
than the fastest round trip ever measured answered the original: it counts as a spurious
retransmission and gives the original's round trip as a sample (Eifel's response, without
timestamps on the wire). Every ACK also yields a delivery-rate sample for path_rate.py.

A retransmission of a copy RACK found lost (below) answers for itself: its ACK is a valid
round trip (Karn's ambiguity is gone) and never a spurious one. A fastest round trip measured
behind a queue (every sample a robot took while others filled the bottleneck) would
otherwise read each quick ACK of a needed retransmission as the original's, with a round
trip as long as the timeout, and the timeout would grow on its own samples. After an outage,
what the peer's first ACK lacks is lost too (the resync), and an ACK for a copy sent before
the outage is no round trip (it would hold the outage).

Loss is detected by time, as RACK does (RFC 8985), not by counting later arrivals: a
datagram is lost once one sent after it has been acknowledged and a reordering window has
passed. Counting (three later arrivals, the TCP rule) misses a lost retransmission (nothing
counts twice) and waits for two more messages when a stream sends one small message at a
time; both left the RTO, at least 200 ms, to find the loss on a link of a few ms. The
window is zero until the path is seen to reorder (a retransmission found spurious), then
a quarter of the minimum round trip, growing with each spurious one, at most one srtt.

ACKs (protocol v4) report how long the receiver held them (`ack_delay_s`: since the latest
datagram they report arrived, measured inside the receiver's engine): the sender takes that
off its round-trip sample, so SRTT and RTTVAR describe the path, and adds the largest delay
the peer has lately reported back into the timeout, as QUIC does with max_ack_delay. The
receiver holds an ACK up to `ack_delay_s` after the first datagram it has not yet
acknowledged, sends it at once after `ack_every` new datagrams, and also at once when an
arrival leaves a hole below it (the moment RACK may retransmit it): a
lazy ACK policy costs no loss-recovery time. ACKs also ride in DATA frames going the other
way (engine.py).
"""

from __future__ import annotations

from collections import deque
import math
from typing import Any

from achord_mm_bridge.auth import ReplayWindow, Verdict

# IPv4 + UDP headers: what a datagram costs on the link beyond its payload.
WIRE_OVERHEAD_BYTES = 28
#: The least a tail loss probe waits besides the peer's ACK delay (two round trips of a
#: fast path are less than a busy host's lateness in answering).
TLP_MIN_S = 0.05
#: The receiver acknowledges at once when an arrival leaves a hole this many datagrams
#: below it: 1, since the sender's RACK calls a datagram lost as soon as one sent after it
#: is acknowledged (RFC 5681's immediate ACK for an out-of-order arrival).
DUPTHRESH = 1


class RtoEstimator:
    """Retransmission timeout from measured RTT, as RFC 6298 computes it, with backoff."""

    ALPHA = 1 / 8
    BETA = 1 / 4
    K = 4
    # The peer's reported ACK delay is held at its peak and decays by this per sample.
    ACK_DELAY_DECAY = 7 / 8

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
        self.min_rtt = math.inf
        #: The largest ACK delay the peer reported lately (peak, decaying), in the timeout.
        self.ack_delay = 0.0

    def sample(self, rtt: float, ack_delay: float = 0.0) -> float:
        """
        Take one RTT measurement (never from a retransmitted datagram: Karn).

        `ack_delay` is how long the peer held the ACK; it is taken off the sample (the peer
        measures it inside its engine, so what is left is never below the path's round
        trip) and its peak is added to the timeout. Return the sample taken.
        """
        rtt = max(0.0, rtt - ack_delay)
        self.ack_delay = max(ack_delay, self.ack_delay * self.ACK_DELAY_DECAY)
        if rtt < self.min_rtt:
            self.min_rtt = rtt
        if self.srtt is None:
            self.srtt = rtt
            self.rttvar = rtt / 2
        else:
            self.rttvar = (1 - self.BETA) * self.rttvar + self.BETA * abs(self.srtt - rtt)
            self.srtt = (1 - self.ALPHA) * self.srtt + self.ALPHA * rtt
        self.backoffs = 0
        self.rto = self._computed()
        return rtt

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
        rto = self.srtt + max(self.granularity_s, self.K * self.rttvar) + self.ack_delay
        return min(max(rto, self.min_s), self.max_s)


class InFlight:
    """One sent, not yet acknowledged datagram."""

    # sent_at is the timer (reset when queued for retransmission); tx_at the last actual
    # transmission, prev_tx_at the one before; delivered / delivered_at / first_sent_at the
    # sender's delivery state at tx_at (BBR's delivery-rate sample). `body` is what a
    # retransmission repeats when the datagram is rebuilt (engine: the segments, without the
    # ACK that rode along); `seq` its sequence number. `clean`: every earlier copy is known
    # lost, so an ACK can only answer the last one; `lost`: the last copy is known lost (the
    # peer's first ACK after an outage lacked it); `stale`: it went before an outage (an ACK
    # for it holds the outage, no round trip); `app_limited`: it left while the link had
    # less to send than its rate allowed (its delivery-rate sample says what the sender
    # offered, not what the path carries: BBR's app-limited sample); `probe`: its last copy
    # was a tail loss probe (RFC 8985 TLP), sent without evidence of a loss.
    __slots__ = ('datagram', 'sent_at', 'tx_count', 'size', 'msg', 'queued', 'tx_at',
                 'prev_tx_at', 'delivered', 'delivered_at', 'first_sent_at', 'seq', 'body',
                 'clean', 'lost', 'stale', 'app_limited', 'probe')

    def __init__(self, datagram: bytes, sent_at: float, size: int, msg: Any, *, seq: int = 0,
                 body: Any = None) -> None:
        self.datagram = datagram
        self.seq = seq
        self.body = body
        self.sent_at = sent_at
        self.tx_count = 1
        self.size = size
        self.msg = msg
        self.queued = False
        self.tx_at = sent_at
        self.prev_tx_at = sent_at
        self.delivered = 0
        self.delivered_at = sent_at
        self.first_sent_at = sent_at
        self.clean = True
        self.lost = False
        self.stale = False
        self.app_limited = False
        self.probe = False


def _bits(value: int):
    """Yield the indexes of the set bits of a non-negative int, lowest first."""
    while value:
        low = value & -value
        yield low.bit_length() - 1
        value ^= low


class ArqSender:
    """Sender half of selective repeat towards one peer."""

    # The reordering window grows by a quarter of min RTT per spurious retransmission, up to.
    MAX_REO_MULT = 4

    def __init__(self, *, window: int, rto: RtoEstimator, max_ack_delay_s: float = 0.0
                 ) -> None:
        if window < 1:
            raise ValueError(f'send window {window} must be >= 1')
        if not max_ack_delay_s >= 0:
            raise ValueError(f'max_ack_delay_s {max_ack_delay_s} must be >= 0')
        self.window = window
        self.rto = rto
        # Tail loss probe (RFC 8985 section 7): the longest the peer holds an ACK, the
        # latest transmission, and whether a probe is out (one until an ACK acknowledges).
        self.max_ack_delay_s = max_ack_delay_s
        self._last_tx_at = -math.inf
        self._probe_out = False
        self.tail_probes = 0
        self.next_seq = 1
        self.base = 1
        self.inflight: dict[int, InFlight] = {}
        self.sacked = 0
        self.retx: deque[int] = deque()
        # RACK: every transmission in the order sent, (tx_at, seq, tx_count); the newest
        # acknowledged transmission and its round trip; the reordering window's multiple.
        self._tx_order: deque[tuple[float, int, int]] = deque()
        self._rack_xmit = (-math.inf, 0)
        self._rack_rtt = 0.0
        self._reo_mult = 0
        self._reorder_at = math.inf
        self.retransmitted = 0
        self.timeouts = 0
        self.spurious = 0
        self.backoffs = 0
        self._sampled_since_timeout = True
        self._episode_at = -math.inf
        self._acked_in_episode = False
        self.sent_datagrams = 0
        # Delivery state (wire bytes acknowledged, when), and what the last ACK measured.
        self.delivered_bytes = 0
        self.delivered_at = -math.inf
        self.first_sent_at = -math.inf
        self.rtt_sample: float | None = None
        self.rate_sample: float | None = None
        #: Whether the last rate sample came from a datagram sent app-limited.
        self.rate_sample_app_limited = False
        # While non-zero, what is sent is app-limited: until delivered_bytes passes this
        # (everything in flight when the link ran out of data has been acknowledged).
        self._app_limited_until = 0
        #: The link sends below its rate on purpose (a slowdown): what leaves now is
        #: app-limited, and only that (the overload a slowdown's end brings must show).
        self.held = False

    @property
    def room(self) -> int:
        """Return how many new datagrams the window allows now."""
        return self.window - (self.next_seq - self.base)

    def allocate(self) -> int:
        """Return the next sequence number (the caller sends it and calls `sent`)."""
        seq = self.next_seq
        self.next_seq += 1
        return seq

    def sent(self, seq: int, datagram: bytes, size: int, msg: Any, now: float, *,
             body: Any = None) -> None:
        """Record a first transmission (`body`: what a rebuilt retransmission repeats)."""
        f = InFlight(datagram, now, size, msg, seq=seq, body=body)
        self._stamp(f, now)
        self.inflight[seq] = f
        self._tx_order.append((now, seq, 1))
        self.sent_datagrams += 1

    def mark_app_limited(self) -> None:
        """
        Note that the link had nothing more to send while its rate allowed more.

        What it sends until everything in flight now is acknowledged is app-limited: a
        delivery-rate sample over that stretch measures the sender's pace, not the path.
        """
        if not self._app_limited_until:
            self._app_limited_until = max(1, self.delivered_bytes + sum(
                len(f.datagram) + WIRE_OVERHEAD_BYTES for f in self.inflight.values()))

    def _stamp(self, f: InFlight, now: float) -> None:
        f.app_limited = self.held or bool(self._app_limited_until)
        self._last_tx_at = now
        if not self.inflight:
            # Nothing in flight: the delivery clock restarts here (an idle gap is not a
            # slow path).
            self.delivered_at = now
            self.first_sent_at = now
        f.delivered = self.delivered_bytes
        f.delivered_at = self.delivered_at
        f.first_sent_at = self.first_sent_at

    def on_ack(self, cum: int, mask: int, now: float, ack_delay: float = 0.0
               ) -> list[InFlight]:
        """
        Apply a selective ACK; return the datagrams it newly acknowledged.

        `ack_delay` is how long the peer held it after the latest datagram it reports arrived.
        """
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
        self._measure(newly, now, ack_delay)
        self._detect_losses(now)
        return newly

    def _measure(self, newly: list[InFlight], now: float, ack_delay: float) -> None:
        # RTT (Karn, plus spurious retransmissions detected) and one delivery-rate sample.
        # The peer held the ACK for ack_delay after the latest arrival it reports, so a copy
        # it answered left at least min_rtt + ack_delay before now.
        self.rtt_sample = None
        self.rate_sample = None
        self.rate_sample_app_limited = False
        if not newly:
            return
        self._acked_in_episode = True
        self._probe_out = False
        latest = -math.inf
        newest: InFlight | None = None
        min_rtt = self.rto.min_rtt
        rack = self._rack_xmit
        for f in newly:
            self.delivered_bytes += len(f.datagram) + WIRE_OVERHEAD_BYTES
            sent: float | None = f.tx_at
            if f.stale:
                sent = None
            elif f.clean:
                if f.tx_at > latest:
                    latest = f.tx_at
            elif f.tx_count == 2 and min_rtt < math.inf and \
                    now - f.tx_at - ack_delay < min_rtt:
                # Back sooner than any round trip ever took: this ACK answered the original,
                # the retransmission was spurious (the path reorders or delays more than the
                # window allowed: widen it). Only a first one: with more copies, which one
                # it answered is unknown (FreeBSD's bad-retransmit check).
                if not f.probe:  # a probe was sent on no evidence: no sign of reordering
                    self.spurious += 1
                    self._reo_mult = min(self._reo_mult + 1, self.MAX_REO_MULT)
                if f.prev_tx_at > latest:
                    latest = f.prev_tx_at
                sent = f.prev_tx_at
            else:
                # Which copy arrived is unknown (no timestamps on the wire): a retransmission
                # taken as delivered would call everything sent before it lost, the RTO lock
                # again when the round trip outgrew the timeout. Only certain times count.
                sent = None
            if sent is not None and (sent, f.seq) > rack:
                rack = (sent, f.seq)
                self._rack_rtt = max(0.0, now - sent)
            if newest is None or f.tx_at > newest.tx_at:
                newest = f
        self._rack_xmit = rack
        if latest > -math.inf:
            self.rtt_sample = self.rto.sample(max(0.0, now - latest), ack_delay)
            self._sampled_since_timeout = True
        assert newest is not None
        interval = max(now - newest.delivered_at, newest.tx_at - newest.first_sent_at)
        if interval > 0 and newest.delivered_at > -math.inf:
            self.rate_sample = (self.delivered_bytes - newest.delivered) / interval
            self.rate_sample_app_limited = newest.app_limited
        if self._app_limited_until and self.delivered_bytes > self._app_limited_until:
            self._app_limited_until = 0
        self.delivered_at = now
        self.first_sent_at = newest.tx_at

    @property
    def reo_wnd(self) -> float:
        """Return how long a datagram may trail one sent after it before it counts as lost."""
        if not self._reo_mult or self.rto.min_rtt == math.inf:
            return 0.0
        window = self._reo_mult * self.rto.min_rtt / 4
        return min(window, self.rto.srtt) if self.rto.srtt is not None else window

    def _detect_losses(self, now: float) -> None:
        # RACK: in the order sent, every datagram sent before the newest one acknowledged is
        # lost once it trails it by the reordering window; the first that does not yet sets
        # the reorder timer. Entries for datagrams acknowledged or sent again are stale.
        self._reorder_at = math.inf
        order = self._tx_order
        inflight = self.inflight
        rack = self._rack_xmit
        wait = self._rack_rtt + self.reo_wnd
        while order:
            tx_at, seq, count = order[0]
            f = inflight.get(seq)
            if f is None or f.tx_count != count or f.queued:
                order.popleft()
                continue
            if (tx_at, seq) >= rack:
                break
            if now - tx_at >= wait:
                order.popleft()
                self._queue(seq, f, now)
                continue
            self._reorder_at = tx_at + wait
            break

    def _queue(self, seq: int, f: InFlight, now: float) -> None:
        f.queued = True
        f.probe = False
        del self.inflight[seq]
        self.inflight[seq] = f
        f.sent_at = now
        self.retx.append(seq)

    def _probe_timeout(self) -> float:
        # RFC 8985's PTO: two smoothed round trips (at least TLP_MIN_S, as Linux floors it)
        # and the peer's ACK delay (our round trips have that delay taken off); never before
        # a round trip is known. Without the floor, on a 1 ms path the probe raced the
        # peer's held ACK: 124 probes in the 30 s steady benchmark, most of them needless.
        srtt = self.rto.srtt
        return math.inf if srtt is None else max(2 * srtt, TLP_MIN_S) + self.max_ack_delay_s

    def tail_probe_at(self) -> float:
        """Return when a tail loss probe would be due (inf: none can be)."""
        if self._probe_out or self.retx or not self.inflight:
            return math.inf
        at = self._last_tx_at + self._probe_timeout()
        return at if at < self.next_timeout() else math.inf

    def tail_probe(self, now: float) -> bool:
        """
        Queue the newest datagram again if a tail loss probe is due; return whether it was.

        Call it only when the link has nothing new to send: a lost datagram at the end of a
        burst has no later one whose ACK would show the loss (RACK), so it waited a whole RTO
        (200 ms or more; 2-3 % of a 10 s drain when the last datagram of it was lost). The
        probe's ACK shows the loss or acknowledges everything.
        """
        if now < self.tail_probe_at():
            return False
        for _tx_at, seq, tx_count in reversed(self._tx_order):
            f = self.inflight.get(seq)
            if f is not None and f.tx_count == tx_count and not f.queued:
                break
        else:
            return False
        self._queue(seq, f, now)
        f.probe = True
        self._probe_out = True
        self.tail_probes += 1
        return True

    def check_timeouts(self, now: float) -> int:
        """
        Queue every datagram whose RTO expired (and those the reorder timer finds lost).

        Back off (once per RTO) when no valid round trip was measured since the previous
        expiry, once even if the peer keeps answering: ACKs for retransmissions only say
        nothing about the round trip (Karn), and a timeout below the real round trip would
        otherwise never learn it. A first transmission's ACK clears the backoff.
        """
        if now >= self._reorder_at:
            self._detect_losses(now)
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
            if self._sampled_since_timeout:
                # The first expiry since a valid sample opens an episode.
                self._sampled_since_timeout = False
                self._acked_in_episode = False
                self._episode_at = now
            elif now - self._episode_at >= self.rto.rto:
                # A whole RTO of expiries and no valid sample: back off, once per RTO; while
                # the peer answers at most once (a lossy link's tail stays quick), in
                # silence up to rto_max.
                if not self._acked_in_episode or self.rto.backoffs < 1:
                    self.rto.backoff()
                    self.backoffs += 1
                self._acked_in_episode = False
                self._episode_at = now
        return len(expired)

    def next_timeout(self) -> float:
        """Return when the reorder timer or the oldest RTO expires (inf with none in flight)."""
        for f in self.inflight.values():
            return min(f.sent_at + self.rto.rto, self._reorder_at)
        return math.inf

    def pop_retransmission(self, now: float) -> InFlight | None:
        """Return the next datagram to send again, updating its timing (or None)."""
        while self.retx:
            seq = self.retx.popleft()
            f = self.inflight.get(seq)
            if f is None or not f.queued:
                continue
            f.queued = False
            # Its ACK answers this copy only if every earlier one is known lost.
            f.clean = f.clean and (f.lost or self._known_lost(f, now))
            f.lost = f.stale = False
            f.tx_count += 1
            f.sent_at = now
            f.prev_tx_at = f.tx_at
            f.tx_at = now
            del self.inflight[seq]
            self._stamp(f, now)
            self.inflight[seq] = f
            self._tx_order.append((now, seq, f.tx_count))
            self.retransmitted += 1
            return f
        return None

    def _known_lost(self, f: InFlight, now: float) -> bool:
        # Sent before the newest acknowledged copy and out longer than its round trip and a
        # reordering window of at least a quarter of the fastest: no late arrival is left to
        # expect (RACK's test with a margin; RACK itself may act sooner, at zero reordering).
        if (f.tx_at, f.seq) >= self._rack_xmit:
            return False
        min_rtt = self.rto.min_rtt
        margin = max(self.reo_wnd, min_rtt / 4 if min_rtt < math.inf else 0.0)
        return now - f.tx_at > self._rack_rtt + margin

    def requeue_unacked(self, now: float) -> int:
        """
        Mark what went before the outage and is unacknowledged for retransmission.

        Call it on the peer's first ACK after the outage: what that ACK lacks of what went
        before it is lost, every copy of it, so the ACK of its retransmission is a valid round
        trip. A datagram sent since the link came back is only in flight: sent again it would
        cost airtime, and its ACK, taken for the copy's, a round trip far too short. Return
        how many wait for retransmission now (also those queued before).
        """
        count = 0
        for seq, f in list(self.inflight.items()):
            if not f.stale:
                continue
            f.clean = f.lost = True
            if not f.queued:
                self._queue(seq, f, now)
            count += 1
        return count

    def reset_timers(self, now: float) -> None:
        """
        Restart every timer (the link just came back; wait for its ACK before judging).

        The delivery clock restarts too: a delivery-rate sample across the outage would say
        the path carries next to nothing; and an ACK for a copy sent before the outage gives
        no round trip (it would hold the outage).
        """
        self.delivered_at = now
        self.first_sent_at = now
        for f in self.inflight.values():
            f.stale = True
            f.sent_at = now
            f.delivered = self.delivered_bytes
            f.delivered_at = now
            f.first_sent_at = now

    def rebuild(self, seq: int, datagram: bytes, size: int, msg: Any, now: float, *,
                body: Any = None) -> None:
        """
        Replace an unacknowledged datagram by a smaller one under the same seq, and resend it.

        Only for a datagram the path no longer carries (path MTU fell, pmtu.py): it could
        never arrive as it was. Had the original arrived, the receiver's window drops the
        new one as a copy.
        """
        f = self.inflight[seq]
        f.datagram = datagram
        f.body = body
        f.size = size
        f.msg = msg
        if not f.queued:
            self._queue(seq, f, now)

    def abandon(self) -> list[InFlight]:
        """Forget everything in flight (the peer restarted); return what was dropped."""
        dropped = list(self.inflight.values())
        self.inflight.clear()
        self.retx.clear()
        self._tx_order.clear()
        self._reorder_at = math.inf
        self.base = self.next_seq
        self.sacked = 0
        return dropped

    @property
    def inflight_bytes(self) -> int:
        """Return payload bytes sent and not yet acknowledged."""
        return sum(f.size for f in self.inflight.values())


class ArqReceiver:
    """
    Receiver half towards one peer: which seqs arrived, and when to say so.

    An ACK is due `ack_delay_s` after the first datagram not yet acknowledged, at once after
    `ack_every` of them, at once when an arrival makes a hole `dupthresh` datagrams old (the
    sender may then retransmit it: 1 with RACK), and soon after a duplicate (the sender
    missed an ACK).
    Any ACK the engine sends, alone or riding in a DATA frame, clears the schedule.
    """

    def __init__(self, *, span: int, ack_every: int, ack_delay_s: float,
                 dupthresh: int = DUPTHRESH) -> None:
        self.window = ReplayWindow(span)
        self.ack_every = ack_every
        self.ack_delay_s = ack_delay_s
        self.dupthresh = dupthresh
        self.unacked = 0
        self.ack_due = math.inf
        self.highest = 0
        self.last_arrival = -math.inf
        #: ACKs made due at once by a hole `dupthresh` datagrams old.
        self.hole_acks = 0

    @property
    def ack_pending(self) -> bool:
        """Return whether there is anything to acknowledge (due now or later)."""
        return self.ack_due < math.inf

    def ack_delay(self, now: float) -> float:
        """Return how long ago the latest datagram arrived (what an ACK sent now reports)."""
        return max(0.0, now - self.last_arrival) if self.last_arrival > -math.inf else 0.0

    def on_data(self, seq: int, now: float) -> Verdict:
        """Record a DATA seq; schedule an ACK. Duplicates are re-acknowledged soon."""
        verdict = self.window.accept(seq)
        if verdict is Verdict.ACCEPT:
            self.unacked += 1
            self.last_arrival = now
            ripe = self._hole_ripe(seq)
            if self.unacked >= self.ack_every:
                self.ack_due = now
            elif ripe:
                self.ack_due = now
                self.hole_acks += 1
            elif self.ack_due == math.inf:
                self.ack_due = now + self.ack_delay_s
        elif verdict is Verdict.DUPLICATE or verdict is Verdict.TOO_OLD:
            self.ack_due = min(self.ack_due, now + self.ack_delay_s)
        return verdict

    def _hole_ripe(self, seq: int) -> bool:
        # Whether a new highest seq makes some hole exactly old enough for the sender to
        # call it lost: a missing seq in (previous highest, seq] shifted by dupthresh.
        previous = self.highest
        if seq <= previous:
            return False
        self.highest = seq
        window = self.window
        cum = window.cum
        low = max(cum, previous - self.dupthresh + 1)
        high = seq - self.dupthresh
        if low > high:
            return False
        if low == cum:
            return True  # cum itself never arrived
        width = high - low + 1
        full = (1 << width) - 1
        return (window.mask >> (low - cum - 1)) & full != full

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
        # Sending is paused (a local send error, or a whole RTO of silence): probe as fast as
        # for an unreachable peer, the link may be back any moment.
        self.suspect = False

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
        return self.keepalive_s if self.connected and not self.suspect \
            else self.unreachable_probe_s

    def probe_due(self, now: float) -> bool:
        """Return whether to send a keepalive / probe now."""
        period = self.probe_period_s
        if self.suspect:
            return now - self.last_probe >= period
        return now - self.last_heard >= period and now - self.last_probe >= period

    def probed(self, now: float) -> None:
        """Record that a probe was sent."""
        self.last_probe = now

    def next_event(self) -> float:
        """Return the next time a probe or a down transition may happen."""
        probe = (self.last_probe if self.suspect else max(self.last_heard, self.last_probe)) \
            + self.probe_period_s
        if self.connected:
            return min(probe, self.last_heard + self.dead_after_s + 1e-6)
        return probe
