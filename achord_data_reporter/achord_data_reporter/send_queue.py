"""
One sender queue per (destination, topic): what waits for an end-to-end ACK and when.

A message stays queued until the destination acknowledges it. Fresh messages go in sequence
order; a message whose resend timeout expired goes again before fresh ones (the receiver of a
key topic cannot deliver past it). Timers are per message with exponential backoff, and a
message is never resent while the previous copy may still be on its way: a timer starts when
the transport is expected to have sent the copy, not when it was handed over, since the
transport repairs its own link and a copy waiting in its queue is late, not lost.

An expired timer alone does not prove a loss: the transport may simply hold the copy (a link
that just went down, a queue longer than the timeout). As in RACK (RFC 8985), a message is
resent freely only when a message sent after it has been acknowledged; without that evidence
the queue sends one probe, the oldest message, and the rest wait for the probe's ACK or its
expiry. A silent outage then costs one resend per timeout instead of the whole window. The
ACK of a resent message is evidence for the copy it most likely answers (the last one only
if it came soon after that copy could leave), and an ACK that shows a resend was spurious
restarts the other timers (Eifel, RFC 3522): the transport is slow, not lossy.

While fresh messages still go out, they are the probe (as in RACK-TLP, RFC 8985: new data
first): the receiver's ACK of any of them says what it misses. So when no ACK at all came
back since the last probe and fresh data went out since, the next probe waits twice as long
each time (up to `silent_max_s`): a silent return path (the far bridge not sending, a far
reporter that is down) costs a few resends, not one per timeout, and a receiver that comes
back is found by the ACKs of the fresh data. Once no fresh data goes, or any ACK arrives,
probes go at the usual pace again (a restarted receiver with nothing new to come gets the
rest within a timeout).

Bounds (key topics only) shed the oldest messages; the receiver learns of it through a skip
marker ("nothing at or below `skip_through` will come") so in-order delivery continues.
"""

from __future__ import annotations

from collections import deque, OrderedDict
from dataclasses import dataclass, field
import math
from typing import Iterable


@dataclass
class Outgoing:
    """One queued message."""

    seq: int
    payload: bytes
    raw_size: int
    codec: int
    stamp: float
    durable: bool = False
    sent_at: float | None = None
    first_sent_at: float | None = None
    sends: int = 0
    # When the transport is expected to have sent the last copy (handover plus the time it
    # needs for what it already held): the resend timer and the round-trip sample run from
    # here, so a deep transport queue neither fires timers nor inflates the timeout.
    timer_from: float = 0.0
    # When the last copy was expected to leave; unlike timer_from, a reconnect keeps it.
    departs_at: float = 0.0
    # `LinkPacer.handed_bytes` once the last copy was handed over: that copy is still in the
    # transport while the pacer's `drained_bytes` is below it.
    handed_mark: float = 0.0
    # When the transport was last seen holding the last copy (0.0: never), and whether its
    # resend was held back for that (counted once per copy).
    held_at: float = 0.0
    held_counted: bool = False
    # Whether the ACK of this copy measures a round trip: sent once (Karn's rule) and not
    # held through an outage.
    sample: bool = False
    # Sent without its payload, as above a message-size limit on the path: its ACK means
    # refused, not delivered.
    withheld: bool = False


@dataclass(frozen=True)
class SkipMarker:
    """Tells the receiver that every sequence number <= seq it does not have was shed."""

    seq: int


@dataclass(frozen=True)
class QueueBounds:
    """Optional bounds of a key topic's queue (0: no bound)."""

    max_messages: int = 0
    max_bytes: int = 0
    keep_newest: int = 0


@dataclass
class AckOutcome:
    """What one ACK removed from the queue."""

    acked: list[int] = field(default_factory=list)
    # Of `acked`, those the receiver refused as above a size limit (or sent withheld).
    refused: list[int] = field(default_factory=list)
    acked_bytes: int = 0  # of the delivered ones
    rtt_s: float | None = None
    skip_acked: bool = False


class SendQueue:
    """Unacknowledged messages of one topic towards one destination."""

    def __init__(self, destination: str, topic: str, *, bounds: QueueBounds = QueueBounds(),
                 max_in_flight: int = 4096, max_backoff: int = 64) -> None:
        self.destination = destination
        self.topic = topic
        self.bounds = bounds
        self.max_in_flight = max_in_flight
        self.max_backoff = max_backoff
        self._items: OrderedDict[int, Outgoing] = OrderedDict()
        self._unsent: deque[int] = deque()
        self._inflight: OrderedDict[int, None] = OrderedDict()
        self.queued_bytes = 0
        self.skip_through = 0
        self.skip_acked = True
        self._skip_sent_at: float | None = None
        self._skip_sends = 0
        # Latest send time of any acknowledged message: what was sent before it and is still
        # unacknowledged once its timer expires is lost, not merely late.
        self._acked_sent_at = -math.inf
        self._probe: int | None = None
        self.probes = 0
        # The silent-return-path back-off (module doc): when a fresh message last went, when
        # the last probe was handed over and expected to leave, and how many probes went
        # since the last ACK of this queue.
        self._fresh_at = -math.inf
        self._probe_at = -math.inf
        self._probe_from = -math.inf
        self._silent_probes = 0
        # Probes held back because fresh data still crossed and nothing came back.
        self.silent_holds = 0
        self.spurious_resends = 0
        self.shed_bound = 0
        self.shed_superseded = 0
        self.resends = 0
        # Copies whose resend was held back because the transport still held them.
        self.held_resends = 0

    def __len__(self) -> int:
        return len(self._items)

    @property
    def shed_messages(self) -> int:
        """Return the messages shed by bounds and superseding since start."""
        return self.shed_bound + self.shed_superseded

    def items(self) -> Iterable[Outgoing]:
        """Iterate over the queued messages in sequence order."""
        return self._items.values()

    def lowest_seq(self, *, default: int) -> int:
        """Return the lowest queued seq: all below it were acknowledged or shed."""
        for seq in self._items:
            return seq
        return default

    def oldest_stamp(self) -> float | None:
        """Return the stamp of the oldest queued message."""
        for item in self._items.values():
            return item.stamp
        return None

    def push(self, item: Outgoing) -> list[int]:
        """Queue a message (sequence numbers ascending); return the numbers shed to fit."""
        if self._items and item.seq <= next(reversed(self._items)):
            raise ValueError(f'seq {item.seq} is not above the queue tail')
        self._items[item.seq] = item
        self._unsent.append(item.seq)
        self.queued_bytes += len(item.payload)
        return self._apply_bounds()

    def restore_skip(self, skip_through: int, acked: bool) -> None:
        """Restore the shed point after a restart."""
        self.skip_through = skip_through
        self.skip_acked = acked

    def _apply_bounds(self) -> list[int]:
        b = self.bounds
        shed: list[int] = []
        while len(self._items) > 1:
            if b.keep_newest and len(self._items) > b.keep_newest:
                self.shed_superseded += 1
            elif (b.max_messages and len(self._items) > b.max_messages) or (
                    b.max_bytes and self.queued_bytes > b.max_bytes):
                self.shed_bound += 1
            else:
                break
            seq, item = self._items.popitem(last=False)
            self._inflight.pop(seq, None)
            self.queued_bytes -= len(item.payload)
            shed.append(seq)
        if shed:
            self.skip_through = shed[-1]
            self.skip_acked = False
            self._skip_sent_at = None
            self._skip_sends = 0
        return shed

    def _due_at(self, sent_at: float, sends: int, rto_s: float, max_rto_s: float) -> float:
        return sent_at + min(max_rto_s, rto_s * min(self.max_backoff, 2 ** (sends - 1)))

    def take_due(self, now: float, rto_s: float, max_rto_s: float = 30.0,
                 queued_s: float = 0.0, rate_bytes_per_s: float = math.inf,
                 drained_bytes: float = math.inf,
                 silent_max_s: float | None = None) -> Outgoing | SkipMarker | None:
        """
        Return the next thing to send now and mark it sent, or None if nothing is due.

        `queued_s` is how long the transport needs for what it already holds: the timer of
        what is handed over now starts when the transport is expected to have sent it, its
        own bytes too at `rate_bytes_per_s` (a 50 MB message on a 2 MB/s link takes 25 s to
        leave: timed from its handover, it would be resent whole long before it could
        have arrived). `drained_bytes` is how much of what was handed over the transport no
        longer holds (`LinkPacer.drained_bytes`): a copy the transport still holds is not
        resent (however slower than its rate the link turns out to be); its timeout runs
        from when it was last seen there, plus its own bytes at the rate (the receiving
        side's time for them). `silent_max_s` (default: `max_rto_s`) is the longest the next
        probe waits while fresh data crosses and no ACK comes back (the reporter passes the
        configured max_rto_s; its `max_rto_s` here is the ceiling, which bounds it otherwise).
        """
        if not self.skip_acked and (self._skip_sent_at is None or now >= self._due_at(
                self._skip_sent_at, self._skip_sends, rto_s, max_rto_s)):
            self._skip_sent_at = now
            self._skip_sends += 1
            return SkipMarker(self.skip_through)
        if self._inflight:
            seq = next(iter(self._inflight))
            item = self._items[seq]
            assert item.sent_at is not None
            if drained_bytes < item.handed_mark:
                item.held_at = now  # still in the transport: not lost, only slow
            due = now >= self._due_at(item.timer_from, item.sends, rto_s, max_rto_s)
            # Once it left, the receiving side needs about as long as the link for its bytes
            # (its bridge, local DDS and store): only then does the timeout run.
            if due and item.held_at and now < self._due_at(
                    item.held_at + len(item.payload) / rate_bytes_per_s, item.sends, rto_s,
                    max_rto_s):
                due = False
                if not item.held_counted:
                    item.held_counted = True
                    self.held_resends += 1
            evidence = item.sent_at < self._acked_sent_at
            if due and not evidence and not self._probe_outstanding(now, rto_s, max_rto_s) \
                    and self._silent_hold(now, rto_s, max_rto_s if silent_max_s is None
                                          else max(max_rto_s, silent_max_s)):
                due = False
            if due and (evidence or not self._probe_outstanding(now, rto_s, max_rto_s)):
                if not evidence:
                    self._probe = seq
                    self.probes += 1
                    self._silent_probes += 1
                self._inflight.move_to_end(seq)
                self._mark_sent(item, now, queued_s + len(item.payload) / rate_bytes_per_s,
                                sample=False)
                if not evidence:
                    self._probe_at, self._probe_from = now, item.timer_from
                self.resends += 1
                return item
        if len(self._inflight) >= self.max_in_flight:
            return None
        while self._unsent:
            seq = self._unsent[0]
            item = self._items.get(seq)
            if item is None:
                self._unsent.popleft()
                continue
            if not item.durable:
                return None
            self._unsent.popleft()
            self._mark_sent(item, now, queued_s + len(item.payload) / rate_bytes_per_s,
                            sample=True)
            self._inflight[seq] = None
            self._fresh_at = now
            return item
        return None

    @staticmethod
    def _mark_sent(item: Outgoing, now: float, queued_s: float, *, sample: bool) -> None:
        if item.first_sent_at is None:
            item.first_sent_at = now
        item.sent_at = now
        item.timer_from = item.departs_at = now + max(0.0, queued_s)
        item.sends += 1
        item.sample = sample
        item.held_at, item.held_counted = 0.0, False

    def _silent_hold(self, now: float, rto_s: float, silent_max_s: float) -> bool:
        """
        Return whether the next probe waits: no ACK since the last probe, fresh data since.

        The wait from the last probe doubles with every probe since the last ACK (2, 4, 8 ...
        timeouts, at most `silent_max_s`). Counted once per probe held.
        """
        if not self._silent_probes or self._fresh_at <= self._probe_at:
            return False
        wait = min(silent_max_s, rto_s * 2 ** min(self._silent_probes, self.max_backoff))
        if now >= self._probe_from + wait:
            return False
        if self._probe is not None:
            self._probe = None  # expired: what is left is the hold, counted once
            self.silent_holds += 1
        return True

    def _probe_outstanding(self, now: float, rto_s: float, max_rto_s: float) -> bool:
        """Return whether the last probe may still be answered (sent, unacked, not expired)."""
        if self._probe is None:
            return False
        probe = self._items.get(self._probe)
        if probe is None or probe.sent_at is None:
            self._probe = None
            return False
        return now < self._due_at(probe.timer_from, probe.sends, rto_s, max_rto_s)

    def ack(self, cumulative: int, ranges: Iterable[tuple[int, int]], now: float,
            rto_s: float = math.inf, *, refused_above: int = 0) -> AckOutcome:
        """
        Remove what an ACK covers; measure the round trip of messages sent only once.

        An ACK that also covers a resent copy gives no sample: the resend may be what made
        the receiver acknowledge again, after the ACK of the single copies was lost.
        For loss evidence, the ACK of a resent message names its last copy only if it came
        within `rto_s` after that copy was expected to leave the transport; before, or much
        later, it is the first copy's (which waited in the transport queue or an outage)
        and proves nothing about what was sent since.

        A removed message sent withheld, or whose raw_size is above `refused_above` (the
        receiver's limit, 0: not said), was refused by the receiver, not delivered: it is
        listed in `refused` too.
        """
        out = AckOutcome()
        removed: list[Outgoing] = []
        items = self._items
        # Any ACK, even of nothing new, shows the return path works and the receiver
        # answers: probes go at the usual pace again.
        self._silent_probes = 0
        while items:
            seq = next(iter(items))
            if seq > cumulative:
                break
            removed.append(self._remove(seq, out, now, rto_s, refused_above))
        for first, last in ranges:
            if last < first or last <= cumulative:
                continue
            first = max(first, cumulative + 1)
            if last - first + 1 <= len(items):
                candidates: Iterable[int] = range(first, last + 1)
            else:
                candidates = [s for s in items if first <= s <= last]
            for seq in candidates:
                if seq in items:
                    removed.append(self._remove(seq, out, now, rto_s, refused_above))
        if not self.skip_acked and cumulative >= self.skip_through:
            self.skip_acked = True
            out.skip_acked = True
        if not any(item.sends > 1 for item in removed):
            starts = [item.timer_from for item in removed if item.sample]
            if starts:
                out.rtt_s = max(0.0, now - max(starts))
        if any(item.sent_at != item.first_sent_at and not self._fresh(item, now, rto_s)
               for item in removed):
            # A resend was spurious: the first copy was only late, so the transport is
            # slower than its queue suggested. Time the rest from now (Eifel, RFC 3522).
            self.spurious_resends += 1
            for seq in self._inflight:
                queued = self._items[seq]
                queued.timer_from = max(queued.timer_from, now)
        return out

    @staticmethod
    def _fresh(item: Outgoing, now: float, rto_s: float) -> bool:
        """Return whether an ACK now can be for the last copy (not for an earlier one)."""
        return item.sent_at == item.first_sent_at or 0.0 <= now - item.departs_at <= rto_s

    def _remove(self, seq: int, out: AckOutcome, now: float, rto_s: float,
                refused_above: int) -> Outgoing:
        item = self._items.pop(seq)
        self._inflight.pop(seq, None)
        self.queued_bytes -= len(item.payload)
        out.acked.append(seq)
        if item.withheld or 0 < refused_above < item.raw_size:
            out.refused.append(seq)
        else:
            out.acked_bytes += len(item.payload)
        if item.sent_at is not None:
            left = item.sent_at if self._fresh(item, now, rto_s) else item.first_sent_at
            if left is not None and left > self._acked_sent_at:
                self._acked_sent_at = left
        return item

    def restart_timers(self, start: float) -> None:
        """
        After a reconnect, time every in-flight message from `start`, with a clean backoff.

        The copies handed over before the outage still wait in the transport, which sends
        them once the link is back; timing them from their first send would resend all of
        them at once and carry each twice. The caller passes the reconnect time plus the
        time the transport needs for what it holds.
        """
        for seq in self._inflight:
            item = self._items[seq]
            item.sends = min(item.sends, 1)
            item.timer_from = max(item.timer_from, start)
            item.sample = False
        self._skip_sends = min(self._skip_sends, 1)
        self._probe = None
        self._silent_probes = 0
