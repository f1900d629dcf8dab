"""
A model of the radio dispenser that speaks the real protocol over a byte stream.

Tests and the simulator drive the driver against this instead of hardware. A drop jams with a
configurable probability (from a seeded RNG, so runs repeat exactly), and `stuck_slots` jam on
every attempt, which is how a mechanically blocked slot behaves.
"""

from __future__ import annotations

import random
from typing import Iterable

from achord_ncds.dispenser_protocol import (Command, encode, ErrorCode, Frame, FrameParser, Reply,
                                            reply, SlotState, tag_of)

NCDS_CAPACITY = 6
"""Radios per dispenser (DESIGN.md section 2)."""


class SimulatedDispenser:
    """The dispenser's firmware: one reply per valid request frame."""

    def __init__(self, *, rng: random.Random, slots: int = NCDS_CAPACITY,
                 jam_probability: float = 0.0, stuck_slots: Iterable[int] = ()) -> None:
        if not 1 <= slots <= 0xFF:
            raise ValueError(f'slots = {slots}, expected 1..255')
        if not 0.0 <= jam_probability <= 1.0:
            raise ValueError(f'jam_probability = {jam_probability!r}, expected 0..1')
        self._rng = rng
        self._jam_probability = jam_probability
        self._stuck = frozenset(stuck_slots)
        self._slots = [SlotState.LOADED] * slots
        self._parser = FrameParser()
        self.counters: dict[str, int] = {'requests': 0, 'drops': 0, 'jams': 0, 'errors': 0}

    @property
    def slot_states(self) -> tuple[SlotState, ...]:
        """Return every slot's state."""
        return tuple(self._slots)

    @property
    def parser_counters(self) -> dict[str, int]:
        """Return what the device's own frame parser rejected."""
        return dict(self._parser.counters)

    def reload(self) -> None:
        """Put a radio in every slot (what a person does between missions)."""
        self._slots = [SlotState.LOADED] * len(self._slots)

    def feed(self, data: bytes) -> bytes:
        """Take bytes from the line; return the reply bytes to send back."""
        return b''.join(encode(self.handle(frame)) for frame in self._parser.feed(data))

    def handle(self, frame: Frame) -> Frame:
        """Answer one request, echoing its tag."""
        self.counters['requests'] += 1
        tag = tag_of(frame) or 0
        if not isinstance(frame.code, Command):
            return self._error(ErrorCode.NOT_A_REQUEST, tag, frame.slot)
        if len(frame.payload) != 1:
            return self._error(ErrorCode.BAD_PAYLOAD, tag, frame.slot)
        if frame.code is Command.STATUS:
            return reply(Reply.OK, tag=tag, data=bytes(int(s) for s in self._slots))
        if frame.code is Command.RESET:
            self._slots = [SlotState.LOADED if s is SlotState.JAMMED else s for s in self._slots]
            return reply(Reply.OK, tag=tag)
        return self._drop(frame.slot, tag)

    def _drop(self, slot: int, tag: int) -> Frame:
        if slot >= len(self._slots):
            return self._error(ErrorCode.BAD_SLOT, tag, slot)
        if self._slots[slot] is SlotState.EMPTY:
            return reply(Reply.EMPTY, tag=tag, slot=slot)
        # Draw on every attempt, stuck or not, so the jam sequence depends only on the seed.
        jammed = self._rng.random() < self._jam_probability or slot in self._stuck
        if jammed:
            self.counters['jams'] += 1
            self._slots[slot] = SlotState.JAMMED
            return reply(Reply.JAMMED, tag=tag, slot=slot)
        self.counters['drops'] += 1
        self._slots[slot] = SlotState.EMPTY
        return reply(Reply.OK, tag=tag, slot=slot)

    def _error(self, code: ErrorCode, tag: int, slot: int) -> Frame:
        self.counters['errors'] += 1
        return reply(Reply.ERROR, tag=tag, slot=slot, data=bytes((int(code),)))
