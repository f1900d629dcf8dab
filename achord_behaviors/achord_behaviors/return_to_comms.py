"""
Return-to-comms: go back to strong comms when too much reliable data waits to be sent.

The trigger is the reliable backlog of the Data Reporter towards the configured destinations
(`select_backlog`). Two thresholds give hysteresis: the robot turns back at `upper_bytes` and
resumes exploring as soon as the backlog is below `lower_bytes` (while returning or waiting), so
a backlog hovering around one value cannot make it flip between goals.

The target is the strong-comms checkpoint nearest the robot by travel along the IRM (the base
when there is none). Within `arrival_radius_m` of it the robot WAITS. Only time spent waiting
counts towards the escalation: if `timeout_s` of waiting brings no decrease of the backlog (no
sample below the lowest seen since waiting began), the link there is not good enough and the
robot returns to the strong checkpoint nearest that one which is closer to base, and so on until
the base, where it keeps waiting.

While returning, the IRM keeps changing. The target changes only when
- it is gone (tombstoned, or no longer strong): a frontier target falls back to its checkpoint;
  otherwise the same question is asked again (nearest from the robot for a first target, closer
  to base than the checkpoint that failed after an escalation);
- or, for a first target only, the nearest strong checkpoint is clearly closer: its travel
  distance plus `reresolve_margin_m` is at most the straight-line distance to the current target
  (a lower bound of the travel distance to it, so the switch is always a real gain). An
  escalated target is never swapped for a nearer one: nearer ones did not work.
While waiting the target never changes except by escalation (the robot is there; it may even
have tombstoned a frontier target by arriving). Time comes from an injected `now()`.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math
from typing import Callable, Collection, Iterable, Sequence

from achord_comms_model.geometry import as_position, distance, Position
from achord_comms_model.irm import Irm

from achord_behaviors.checkpoints import CheckpointFinder, Target, TargetMode

KB = 1000
"""Kilobyte as used by the design constants (SI: 300 KB = 300 000 bytes)."""


@dataclass(frozen=True)
class ReturnToCommsConfig:
    """Thresholds of the state machine (DESIGN.md section 2 defaults)."""

    # Backlog at or above which the robot turns back, in bytes (T_B^u).
    upper_bytes: int = 300 * KB
    # Backlog below which exploration resumes, in bytes (T_B^l).
    lower_bytes: int = 200 * KB
    # Time WAITING without a backlog decrease before moving closer to base, in seconds.
    timeout_s: float = 60.0
    # SNR at or above which a checkpoint counts as strong comms, in dB (T_C).
    strong_snr_db: float = 20.0
    # Distance to the target within which the robot has arrived, in metres.
    arrival_radius_m: float = 2.0
    # How much nearer a new first target must be to replace the current one, in metres.
    reresolve_margin_m: float = 5.0
    target_mode: TargetMode = TargetMode.CHECKPOINT
    # Frontiers farther than this from the checkpoint are not "next to" it, in metres.
    frontier_radius_m: float = 10.0
    # Where the base is when the IRM has no base node, map frame, metres.
    base_position: Position = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        """Refuse thresholds that would break the hysteresis, the timer or the geometry."""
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
        for name in ('arrival_radius_m', 'reresolve_margin_m', 'frontier_radius_m'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f'{name} = {value!r}, expected a finite distance >= 0 m')
        object.__setattr__(self, 'base_position',
                           as_position(self.base_position, what='base_position'))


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
    CLOSER_CHECKPOINT = 'closer_checkpoint'
    TARGET_GONE = 'target_gone'


@dataclass(frozen=True)
class Transition:
    """A change of state or of target, for logs, behavior/state and the goal proposal."""

    # When the change happened, in seconds of the injected clock.
    stamp_s: float
    previous: BehaviorState
    state: BehaviorState
    reason: Reason
    # Where the robot is heading now (None while exploring).
    target: Target | None
    # Backlog the machine acts on when the change happened, in bytes.
    backlog_bytes: int


def select_backlog(entries: Iterable[tuple[str, int]], total_bytes: int,
                   destinations: Collection[str]) -> int:
    """
    Return the backlog to act on: queued bytes towards `destinations` (empty: all, the total).

    entries are (destination, queued_bytes) per (topic, destination) queue. Data for a teammate
    that is out of reach anyway need not drive the robot back to the base's comms.
    """
    if not destinations:
        return int(total_bytes)
    return sum(int(queued) for destination, queued in entries if destination in destinations)


class ReturnToComms:
    """The return-to-comms state machine; one instance per robot."""

    def __init__(self, config: ReturnToCommsConfig, *, now: Callable[[], float],
                 irm: Irm) -> None:
        self._config = config
        self._now = now
        self._finder = CheckpointFinder(irm, base_position=config.base_position,
                                        mode=config.target_mode,
                                        frontier_radius_m=config.frontier_radius_m)
        self._state = BehaviorState.EXPLORING
        self._reason: Reason | None = None
        self._target: Target | None = None
        self._episode = 0
        self._backlog: int | None = None
        self._position: Position | None = None
        # The checkpoint that failed, when the current target is one closer to base than it.
        self._escalated_from: str | None = None
        # The target was chosen before any pose was known (the base): re-ask on the first one.
        self._resolved_blind = False
        self._lowest: int | None = None
        self._progress_since: float | None = None
        self.counters: dict[str, int] = {
            'backlog_samples': 0, 'pose_samples': 0, 'returns': 0, 'resumes': 0,
            'arrivals': 0, 'timeouts': 0, 'timeouts_at_base': 0, 'closer_checkpoints': 0,
            'targets_gone': 0, 'resolved_without_pose': 0, 'clock_jumps': 0, 'retuned': 0,
        }

    def retune(self, config: ReturnToCommsConfig) -> None:
        """
        Put new thresholds and timers in force now, keeping the state and its target.

        The next backlog sample is judged against the new band; a WAITING robot's escalation
        timer keeps running against the new timeout.
        """
        self._config = config
        self.counters['retuned'] += 1

    # ----------------------------------------------------------------- reading
    @property
    def state(self) -> BehaviorState:
        """Return the current state."""
        return self._state

    @property
    def reason(self) -> Reason | None:
        """Return why the current state or target was entered (None at start)."""
        return self._reason

    @property
    def target(self) -> Target | None:
        """Return where the robot is returning to or waiting at (None when exploring)."""
        return self._target

    @property
    def episode(self) -> int:
        """Return how many returns (EXPLORING -> RETURNING) have started."""
        return self._episode

    @property
    def backlog_bytes(self) -> int | None:
        """Return the last backlog observed (None before the first sample)."""
        return self._backlog

    @property
    def position(self) -> Position | None:
        """Return the last robot position observed (None before the first pose)."""
        return self._position

    def seconds_without_progress(self) -> float:
        """Return how long the robot has waited without a backlog decrease (0 unless WAITING)."""
        if self._state is not BehaviorState.WAITING or self._progress_since is None:
            return 0.0
        return max(0.0, self._now() - self._progress_since)

    # ----------------------------------------------------------------- inputs
    def observe_backlog(self, backlog_bytes: int) -> Transition | None:
        """Feed one backlog sample; return the change it caused, if any."""
        if isinstance(backlog_bytes, bool) or not isinstance(backlog_bytes, int) \
                or backlog_bytes < 0:
            raise ValueError(f'backlog_bytes = {backlog_bytes!r}, expected an integer >= 0')
        self.counters['backlog_samples'] += 1
        self._backlog = backlog_bytes
        if self._state is BehaviorState.EXPLORING:
            if backlog_bytes >= self._config.upper_bytes:
                self.counters['returns'] += 1
                self._episode += 1
                self._escalated_from = None
                return self._change(BehaviorState.RETURNING, Reason.BACKLOG_HIGH,
                                    self._first_target())
            return None
        if backlog_bytes < self._config.lower_bytes:
            self.counters['resumes'] += 1
            return self._change(BehaviorState.EXPLORING, Reason.BACKLOG_LOW, None)
        if self._state is BehaviorState.WAITING and (
                self._lowest is None or backlog_bytes < self._lowest):
            self._lowest = backlog_bytes
            self._progress_since = self._now()
        return self.tick()

    def observe_pose(self, position: Sequence[float]) -> Transition | None:
        """Feed the robot's position (map frame); arrival is detected here and in tick()."""
        self._position = as_position(position, what='robot position')
        self.counters['pose_samples'] += 1
        if self._state is BehaviorState.RETURNING and self._resolved_blind:
            self._resolved_blind = False
            change = self._closer_first_target()
            if change is not None:
                return change
        return self.tick()

    def irm_changed(self) -> Transition | None:
        """Re-check the target after the IRM changed (only while RETURNING; see module doc)."""
        if self._state is not BehaviorState.RETURNING or self._target is None:
            return None
        if not self._finder.is_live(self._target):
            self.counters['targets_gone'] += 1
            replacement = self._replacement(self._target)
            if replacement == self._target:
                return None
            return self._change(BehaviorState.RETURNING, Reason.TARGET_GONE, replacement)
        return self._closer_first_target()

    def tick(self) -> Transition | None:
        """Check arrival and the waiting timer; call it periodically and after every input."""
        if self._state is BehaviorState.RETURNING:
            return self._check_arrival()
        if self._state is not BehaviorState.WAITING or self._progress_since is None:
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
        current = self._target
        if current is None:  # WAITING always has a target; keep the type checker honest
            return None
        closer = None if current.at_base else self._finder.closer_to_base(current.checkpoint_id)
        if closer is None or closer.checkpoint_id == current.checkpoint_id:
            # Waiting at the base: nothing is closer; keep waiting.
            self.counters['timeouts_at_base'] += 1
            self._restart_progress_timer(now)
            return None
        self._escalated_from = current.checkpoint_id
        return self._change(BehaviorState.RETURNING, Reason.NO_PROGRESS, closer)

    # ----------------------------------------------------------------- internals
    def _first_target(self) -> Target:
        if self._position is None:
            self.counters['resolved_without_pose'] += 1
            self._resolved_blind = True
            return self._finder.base()
        self._resolved_blind = False
        return self._finder.nearest(self._position)

    def _closer_first_target(self) -> Transition | None:
        """Swap a first target for a clearly nearer strong checkpoint (module doc)."""
        current = self._target
        if current is None or self._escalated_from is not None or self._position is None:
            return None
        candidate = self._finder.nearest(self._position)
        if candidate.checkpoint_id == current.checkpoint_id:
            return None
        if candidate.distance_m + self._config.reresolve_margin_m > \
                distance(self._position, current.position):
            return None
        self.counters['closer_checkpoints'] += 1
        return self._change(BehaviorState.RETURNING, Reason.CLOSER_CHECKPOINT, candidate)

    def _replacement(self, gone: Target) -> Target:
        if gone.frontier:
            checkpoint = self._finder.checkpoint_of(gone)
            if checkpoint is not None:
                return checkpoint
        if self._escalated_from is not None:
            return self._finder.closer_to_base(self._escalated_from)
        return self._first_target()

    def _check_arrival(self) -> Transition | None:
        if self._position is None or self._target is None:
            return None
        if distance(self._position, self._target.position) > self._config.arrival_radius_m:
            return None
        self.counters['arrivals'] += 1
        return self._change(BehaviorState.WAITING, Reason.ARRIVED, self._target)

    def _change(self, state: BehaviorState, reason: Reason,
                target: Target | None) -> Transition:
        now = self._now()
        previous = self._state
        self._state = state
        self._reason = reason
        self._target = target
        if state is BehaviorState.WAITING:
            self._restart_progress_timer(now)
        else:
            self._lowest = None
            self._progress_since = None
        if state is BehaviorState.EXPLORING:
            self._escalated_from = None
            self._resolved_blind = False
        backlog = self._backlog if self._backlog is not None else 0
        return Transition(now, previous, state, reason, target, backlog)

    def _restart_progress_timer(self, now: float) -> None:
        self._lowest = self._backlog
        self._progress_since = now
