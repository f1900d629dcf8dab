"""
One sender queue per (destination, topic): what waits for an end-to-end ACK and when.

A message stays queued until the destination acknowledges it. Fresh messages go in sequence
order; a message whose resend timeout expired goes again before fresh ones (the receiver of a
key topic cannot deliver past it). Timers are per message with exponential backoff, and a
message is never resent while the previous copy may still be on its way.

Bounds (key topics only) shed the oldest messages; the receiver learns of it through a skip
marker ("nothing at or below `skip_through` will come") so in-order delivery continues.
"""

from __future__ import annotations

from collections import deque, OrderedDict
from dataclasses import dataclass, field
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
    sends: int = 0
    # Set by a reconnect: the resend timer runs from here instead of sent_at, and the ACK of
    # this copy is no round-trip sample (it waited out the outage in the transport).
    timer_from: float | None = None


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
    acked_bytes: int = 0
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
        self.shed_bound = 0
        self.shed_superseded = 0
        self.resends = 0

    def __len__(self) -> int:
        return len(self._items)

    @property
    def shed_messages(self) -> int:
        """Return the messages shed by bounds and superseding since start."""
        return self.shed_bound + self.shed_superseded

    def items(self) -> Iterable[Outgoing]:
        """Iterate over the queued messages in sequence order."""
        return self._items.values()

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

    def take_due(self, now: float, rto_s: float, max_rto_s: float = 30.0
                 ) -> Outgoing | SkipMarker | None:
        """Return the next thing to send now and mark it sent, or None if nothing is due."""
        if not self.skip_acked and (self._skip_sent_at is None or now >= self._due_at(
                self._skip_sent_at, self._skip_sends, rto_s, max_rto_s)):
            self._skip_sent_at = now
            self._skip_sends += 1
            return SkipMarker(self.skip_through)
        if self._inflight:
            seq = next(iter(self._inflight))
            item = self._items[seq]
            assert item.sent_at is not None
            start = item.sent_at if item.timer_from is None else item.timer_from
            if now >= self._due_at(start, item.sends, rto_s, max_rto_s):
                self._inflight.move_to_end(seq)
                item.sent_at = now
                item.timer_from = None
                item.sends += 1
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
            item.sent_at = now
            item.sends += 1
            self._inflight[seq] = None
            return item
        return None

    def ack(self, cumulative: int, ranges: Iterable[tuple[int, int]], now: float
            ) -> AckOutcome:
        """Remove what an ACK covers; measure the round trip of messages sent only once."""
        out = AckOutcome()
        latest_single_send: float | None = None
        items = self._items
        while items:
            seq = next(iter(items))
            if seq > cumulative:
                break
            latest_single_send = self._remove(seq, out, latest_single_send)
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
                    latest_single_send = self._remove(seq, out, latest_single_send)
        if not self.skip_acked and cumulative >= self.skip_through:
            self.skip_acked = True
            out.skip_acked = True
        if latest_single_send is not None:
            out.rtt_s = max(0.0, now - latest_single_send)
        return out

    def _remove(self, seq: int, out: AckOutcome, latest: float | None) -> float | None:
        item = self._items.pop(seq)
        self._inflight.pop(seq, None)
        self.queued_bytes -= len(item.payload)
        out.acked.append(seq)
        out.acked_bytes += len(item.payload)
        if item.sends == 1 and item.sent_at is not None and item.timer_from is None:
            if latest is None or item.sent_at > latest:
                return item.sent_at
        return latest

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
            if item.sent_at is not None:
                item.timer_from = max(item.sent_at, start)
        self._skip_sends = min(self._skip_sends, 1)
