"""
DROP requests sent to the dispenser and not answered yet, by their one-byte tag.

A DROP given up after its reply timeout may still be answered: an OK then means its radio
fell all the same, so the tag stays known (the newest KEPT of them) until it is answered or
reused. Only the latest DROP is the one the scheduler waits for (`current`).
"""

from __future__ import annotations

KEPT = 32


class OutstandingDrops:
    """Tag -> slot of every unanswered DROP; which one is current."""

    def __init__(self, kept: int = KEPT) -> None:
        self._slots: dict[int, int] = {}
        self._kept = kept
        self.current: int | None = None

    def sent(self, tag: int, slot: int) -> None:
        """Record a DROP asked for; it is the current one."""
        self._slots[tag] = slot
        self.current = tag
        if len(self._slots) > self._kept:
            del self._slots[next(iter(self._slots))]

    def not_sent(self) -> None:
        """Forget the current DROP: the line could not carry it."""
        if self.current is not None:
            self._slots.pop(self.current, None)
            self.current = None

    def forget(self, tag: int) -> None:
        """Forget a tag about to be reused: an answer to its old request is lost."""
        self._slots.pop(tag, None)

    def answer(self, tag: int) -> tuple[int, bool] | None:
        """Take an answer: (slot, whether it answers the current DROP), or None if unknown."""
        slot = self._slots.pop(tag, None)
        if slot is None:
            return None
        current = tag == self.current
        if current:
            self.current = None
        return slot, current
