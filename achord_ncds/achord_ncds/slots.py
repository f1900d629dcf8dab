"""
Jam handling: which slot to drop from next, and what to do when a drop does not happen.

A jam is often transient (the radio sticks once, then falls), so a jammed slot is tried once
more; a second failure marks it jammed and the next loaded slot is used. An EMPTY reply means
the robot's idea of the dispenser was wrong: the slot is marked empty and the next one used at
once. No reply (timeout) counts like a jam: the robot cannot tell whether the radio fell.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum

from typing import Sequence

from achord_ncds.dispenser_protocol import Frame, Reply, SlotState


class DropResult(enum.Enum):
    """Outcome of one DROP request."""

    OK = 'ok'
    JAMMED = 'jammed'
    EMPTY = 'empty'
    ERROR = 'error'
    TIMEOUT = 'timeout'


_RESULT_OF_REPLY = {Reply.OK: DropResult.OK, Reply.JAMMED: DropResult.JAMMED,
                    Reply.EMPTY: DropResult.EMPTY, Reply.ERROR: DropResult.ERROR}


def result_of(reply: Frame) -> DropResult:
    """Return what a dispenser reply to DROP means (a request code here is an ERROR)."""
    return _RESULT_OF_REPLY.get(reply.code, DropResult.ERROR)  # type: ignore[call-overload]


class SlotUse(enum.Enum):
    """What the robot believes a slot holds."""

    LOADED = 'loaded'
    USED = 'used'
    JAMMED = 'jammed'
    EMPTY = 'empty'
    FAILED = 'failed'


class Next(enum.Enum):
    """What the scheduler does after a drop result."""

    DONE = 'done'
    RETRY = 'retry'
    NEXT_SLOT = 'next_slot'
    EXHAUSTED = 'exhausted'


@dataclass(frozen=True)
class SlotDecision:
    """The action after one result, and the slot it applies to (None when exhausted)."""

    next: Next
    slot: int | None


class SlotBook:
    """The robot's record of its dispenser's slots and of the attempts on each."""

    def __init__(self, slots: int, *, attempts_per_slot: int = 2) -> None:
        if slots < 1:
            raise ValueError(f'slots = {slots}, expected at least 1')
        if attempts_per_slot < 1:
            raise ValueError(f'attempts_per_slot = {attempts_per_slot}, expected at least 1')
        self._use = [SlotUse.LOADED] * slots
        self._attempts = [0] * slots
        self._per_slot = attempts_per_slot
        self.counters: dict[str, int] = {r.value: 0 for r in DropResult}

    @property
    def uses(self) -> tuple[SlotUse, ...]:
        """Return what each slot is believed to hold."""
        return tuple(self._use)

    @property
    def remaining(self) -> int:
        """Return how many slots may still hold a droppable radio."""
        return self._use.count(SlotUse.LOADED)

    def next_slot(self) -> int | None:
        """Return the first slot still loaded (None when none is)."""
        try:
            return self._use.index(SlotUse.LOADED)
        except ValueError:
            return None

    def sync(self, states: Sequence[int]) -> int:
        """Take the device's STATUS slot states; mark empty slots; return how many changed."""
        if len(states) != len(self._use):
            raise ValueError(f'STATUS reports {len(states)} slots, the dispenser has '
                             f'{len(self._use)}: check the slots parameter')
        changed = 0
        for slot, state in enumerate(states):
            if state == SlotState.EMPTY and self._use[slot] is SlotUse.LOADED:
                self._use[slot] = SlotUse.EMPTY
                changed += 1
        return changed

    def record(self, slot: int, result: DropResult) -> SlotDecision:
        """Record a result for slot and say what to do next."""
        if not 0 <= slot < len(self._use):
            raise ValueError(f'slot = {slot}, expected 0..{len(self._use) - 1}')
        self.counters[result.value] += 1
        self._attempts[slot] += 1
        if result is DropResult.OK:
            self._use[slot] = SlotUse.USED
            return SlotDecision(Next.DONE, slot)
        if result in (DropResult.JAMMED, DropResult.TIMEOUT) \
                and self._attempts[slot] < self._per_slot:
            return SlotDecision(Next.RETRY, slot)
        self._use[slot] = {DropResult.JAMMED: SlotUse.JAMMED, DropResult.TIMEOUT: SlotUse.JAMMED,
                           DropResult.EMPTY: SlotUse.EMPTY,
                           DropResult.ERROR: SlotUse.FAILED}[result]
        following = self.next_slot()
        if following is None:
            return SlotDecision(Next.EXHAUSTED, None)
        return SlotDecision(Next.NEXT_SLOT, following)
