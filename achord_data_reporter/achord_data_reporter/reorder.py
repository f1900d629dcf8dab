"""
Receiver state of one (source, topic) stream: dedupe, and in-order delivery for key data.

Mission-critical messages are delivered the moment they arrive, in any order, so a lost
earlier message never blocks later ones. Key messages above a gap are held and delivered
strictly in sequence once the gap fills (or the source says it shed the missing ones).
The `received` set is exactly what an ACK reports: delivered messages plus held ones.
"""

from __future__ import annotations

import enum

from achord_data_reporter.ack_ranges import SeqRangeSet


class Verdict(enum.Enum):
    """What happened to one arriving message."""

    DELIVERED = 'delivered'
    HELD = 'held'
    DUPLICATE = 'duplicate'
    OUT_OF_WINDOW = 'out_of_window'
    INVALID_SEQ = 'invalid_seq'


class ReceiveStream:
    """Dedupe and reorder state of one stream."""

    def __init__(self, *, ordered: bool, window: int, received: SeqRangeSet | None = None,
                 held: dict[int, bytes] | None = None) -> None:
        self.ordered = ordered
        self.window = window
        self.received = received if received is not None else SeqRangeSet()
        self.held: dict[int, bytes] = dict(held or {})

    @property
    def held_bytes(self) -> int:
        """Return the bytes held for in-order delivery."""
        return sum(len(p) for p in self.held.values())

    def classify(self, seq: int) -> Verdict | None:
        """Return why a message would be refused, or None if it is new and in the window."""
        if seq < 1:
            return Verdict.INVALID_SEQ
        if seq in self.received:
            return Verdict.DUPLICATE
        if seq > self.received.cumulative + self.window:
            return Verdict.OUT_OF_WINDOW
        return None

    def accept(self, seq: int, payload: bytes) -> tuple[Verdict, list[tuple[int, bytes]]]:
        """Take one message; return the verdict and what is now deliverable, in order."""
        refused = self.classify(seq)
        if refused is not None:
            return refused, []
        before = self.received.cumulative
        self.received.add(seq)
        if not self.ordered:
            return Verdict.DELIVERED, [(seq, payload)]
        if self.received.cumulative == before:
            self.held[seq] = payload
            return Verdict.HELD, []
        out = [(seq, payload)]
        if self.held:
            out.extend(self._release_held())
        return Verdict.DELIVERED, out

    def refuse(self, seq: int) -> list[tuple[int, bytes]]:
        """
        Count a message refused for good (above a size limit) as received, delivering nothing.

        Key data behind it is then delivered in order past it; returns what is now
        deliverable. The caller checked `classify` first.
        """
        before = self.received.cumulative
        self.received.add(seq)
        if self.ordered and self.received.cumulative != before:
            return self._release_held()
        return []

    def skip_through(self, seq: int) -> list[tuple[int, bytes]]:
        """Skip what the source shed (everything <= seq not yet here) and deliver what is held."""
        self.received.advance_to(seq)
        return self._release_held() if self.ordered else []

    def _release_held(self) -> list[tuple[int, bytes]]:
        limit = self.received.cumulative
        ready = sorted(s for s in self.held if s <= limit)
        return [(s, self.held.pop(s)) for s in ready]
