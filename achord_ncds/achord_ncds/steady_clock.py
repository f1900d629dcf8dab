"""
The clock of the NCDS timers: time that never goes back and never leaps.

A clock the node reads can step (an NTP step of the system clock, sim time reset or fast
forwarded). A timer measured on it would then stretch by the jump (back) or expire with no
real wait (ahead: a reply timeout that writes a slot off, a hold cut short, every teammate
intent expired at once). `SteadyClock` follows the source clock by its steps between two
readings, but a step back counts as no time and a step ahead counts as at most `max_step_s`;
either is counted in `jumps`. Read it often (the node does every tick) so that a real step
between two readings stays below `max_step_s`. A source that cannot jump (time.monotonic)
needs no bound: the default, infinity, only takes steps back out.
"""

from __future__ import annotations

import math
from typing import Callable


class SteadyClock:
    """Seconds on a timeline that follows `now` without its jumps."""

    def __init__(self, now: Callable[[], float], *, max_step_s: float = math.inf) -> None:
        if not max_step_s > 0:
            raise ValueError(f'max_step_s = {max_step_s!r}, expected > 0')
        self._now = now
        self._max_step_s = max_step_s
        self._last_now_s: float | None = None
        self._elapsed_s = 0.0
        # Steps back, and steps ahead longer than max_step_s, taken out.
        self.jumps = 0

    def __call__(self) -> float:
        """Return now on the steady timeline (it starts at the source's first reading)."""
        now = self._now()
        if self._last_now_s is None:
            self._elapsed_s = now
        else:
            step = now - self._last_now_s
            if step < 0 or step > self._max_step_s:
                self.jumps += 1
                step = 0.0 if step < 0 else self._max_step_s
            self._elapsed_s += step
        self._last_now_s = now
        return self._elapsed_s
