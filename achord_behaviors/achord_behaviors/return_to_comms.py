"""
Return-to-comms: go back towards base when too much reliable data waits to be sent.

The trigger is the total reliable backlog of the Data Reporter (`BufferStatus.total_bytes`).
Two thresholds give hysteresis: the robot turns back at `upper_bytes` and resumes exploring only
once the backlog is below `lower_bytes`, so a backlog hovering around one value cannot make it
flip between goals. While it returns or waits at a checkpoint, a backlog that has not decreased
for `timeout_s` means the link there is not good enough: it moves one strong checkpoint closer to
base. Time comes from an injected `now()` so every timer is tested exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math
from typing import Callable, Iterable

from achord_behaviors.checkpoints import BASE, Checkpoint, closer_to_base, first_target

KB = 1000
"""Kilobyte as used by the design constants (SI: 300 KB = 300 000 bytes)."""


@dataclass(frozen=True)
class ReturnToCommsConfig:
    """Thresholds of the state machine (DESIGN.md section 2 defaults)."""

    # Backlog at or above which the robot turns back, in bytes (T_B^u).
    upper_bytes: int = 300 * KB
    # Backlog below which exploration resumes, in bytes (T_B^l).
    lower_bytes: int = 200 * KB
    # Time without a backlog decrease before moving closer to base, in seconds.
    timeout_s: float = 60.0
    # SNR at or above which a checkpoint counts as strong comms, in dB (T_C).
    strong_snr_db: float = 20.0

    def __post_init__(self) -> None:
        """Refuse thresholds that would break the hysteresis or the timer."""
        for name in ('upper_bytes', 'lower_bytes'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f'{name} = {value!r}, expected an integer number of bytes >= 0')
        if self.lower_bytes >= self.upper_bytes:
            raise ValueError(
                f'lower_bytes = {self.lower_bytes} must be less than upper_bytes = '
                f'{self.upper_bytes}: the gap between them is the hysteresis band')
        if not (math.isfinite(self.timeout_s) and self.timeout_s > 0):
            raise ValueError(f'timeout_s = {self.timeout_s!r}, expected a finite time > 0 s')
        if math.isnan(self.strong_snr_db):
            raise ValueError('strong_snr_db is NaN, expected a threshold in dB')


class BehaviorState(enum.Enum):
    """What the robot is doing about comms."""

    EXPLORING = 'EXPLORING'
    RETURNING = 'RETURNING'
    WAITING = 'WAITING'


class Reason(enum.Enum):
    """Why the machine changed state or target."""

    BACKLOG_HIGH = 'backlog_high'
    BACKLOG_LOW = 'backlog_low'
    ARRIVED = 'arrived'
    NO_PROGRESS = 'no_progress'


@dataclass(frozen=True)
class Transition:
    """A change of state or of target checkpoint, for logs and for the goal arbiter."""

    # When the change happened, in seconds of the injected clock.
    stamp_s: float
    previous: BehaviorState
    state: BehaviorState
    reason: Reason
    # Where the robot is heading now (None while exploring).
    target: Checkpoint | None
    # Total reliable backlog when the change happened, in bytes.
    backlog_bytes: int


class ReturnToComms:
    """The return-to-comms state machine; one instance per robot."""

    def __init__(self, config: ReturnToCommsConfig, *, now: Callable[[], float],
                 checkpoints: Iterable[Checkpoint] = ()) -> None:
        self._config = config
        self._now = now
        self._checkpoints: tuple[Checkpoint, ...] = tuple(checkpoints)
        self._state = BehaviorState.EXPLORING
        self._target: Checkpoint | None = None
        self._backlog: int | None = None
        self._lowest: int | None = None
        self._progress_since: float | None = None
        self.counters: dict[str, int] = {
            'backlog_samples': 0, 'returns': 0, 'resumes': 0, 'arrivals': 0,
            'ignored_arrivals': 0, 'timeouts': 0, 'timeouts_at_base': 0, 'clock_jumps': 0,
        }

    @property
    def state(self) -> BehaviorState:
        """Return the current state."""
        return self._state

    @property
    def target(self) -> Checkpoint | None:
        """Return the checkpoint the robot is returning to or waiting at (None when exploring)."""
        return self._target

    @property
    def backlog_bytes(self) -> int | None:
        """Return the last backlog observed (None before the first sample)."""
        return self._backlog

    def seconds_without_progress(self) -> float:
        """Return how long the backlog has not decreased while returning (0 when exploring)."""
        if self._progress_since is None:
            return 0.0
        return max(0.0, self._now() - self._progress_since)

    def set_checkpoints(self, checkpoints: Iterable[Checkpoint]) -> None:
        """Replace the known checkpoints (the IRM changes as the robot explores)."""
        self._checkpoints = tuple(checkpoints)

    def observe_backlog(self, backlog_bytes: int) -> Transition | None:
        """Feed one total-backlog sample; return the change it caused, if any."""
        if isinstance(backlog_bytes, bool) or not isinstance(backlog_bytes, int) \
                or backlog_bytes < 0:
            raise ValueError(f'backlog_bytes = {backlog_bytes!r}, expected an integer >= 0')
        self.counters['backlog_samples'] += 1
        self._backlog = backlog_bytes
        if self._state is BehaviorState.EXPLORING:
            if backlog_bytes >= self._config.upper_bytes:
                self.counters['returns'] += 1
                target = first_target(self._checkpoints, self._config.strong_snr_db)
                return self._change(BehaviorState.RETURNING, Reason.BACKLOG_HIGH, target)
            return None
        if backlog_bytes < self._config.lower_bytes:
            self.counters['resumes'] += 1
            return self._change(BehaviorState.EXPLORING, Reason.BACKLOG_LOW, None)
        if self._lowest is None or backlog_bytes < self._lowest:
            self._lowest = backlog_bytes
            self._progress_since = self._now()
        return self.tick()

    def arrived(self) -> Transition | None:
        """Report that the robot reached its target checkpoint."""
        if self._state is not BehaviorState.RETURNING:
            self.counters['ignored_arrivals'] += 1
            return None
        self.counters['arrivals'] += 1
        return self._change(BehaviorState.WAITING, Reason.ARRIVED, self._target)

    def tick(self) -> Transition | None:
        """Check the no-progress timer; call it periodically and after every sample."""
        if self._state is BehaviorState.EXPLORING or self._progress_since is None:
            return None
        now = self._now()
        if now < self._progress_since:
            # The clock went backwards (sim time reset): restart the timer from here.
            self.counters['clock_jumps'] += 1
            self._progress_since = now
            return None
        if now - self._progress_since < self._config.timeout_s:
            return None
        self.counters['timeouts'] += 1
        current = self._target if self._target is not None else BASE
        closer = closer_to_base(self._checkpoints, current, self._config.strong_snr_db)
        if closer == current:
            # Already heading for (or waiting at) the base: nothing closer; keep waiting.
            self.counters['timeouts_at_base'] += 1
            self._restart_progress_timer(now)
            return None
        return self._change(BehaviorState.RETURNING, Reason.NO_PROGRESS, closer)

    def _change(self, state: BehaviorState, reason: Reason,
                target: Checkpoint | None) -> Transition:
        now = self._now()
        previous = self._state
        self._state = state
        self._target = target
        if state is BehaviorState.EXPLORING:
            self._lowest = None
            self._progress_since = None
        elif reason is not Reason.ARRIVED:
            # A new target: measure progress from here (arriving keeps the running timer,
            # since a backlog that did not fall on the way has not fallen at all).
            self._restart_progress_timer(now)
        backlog = self._backlog if self._backlog is not None else 0
        return Transition(now, previous, state, reason, target, backlog)

    def _restart_progress_timer(self, now: float) -> None:
        self._lowest = self._backlog
        self._progress_since = now
