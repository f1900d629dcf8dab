"""
When to drop a relay radio, and the sequence that gets one on the ground.

The robot drops while it still has comms but the link is getting weak: the bottleneck SNR to
base is below `drop_below_snr_db` and still at or above `comms_floor_snr_db`. It does not drop
within `min_spacing_m` of a radio already placed (the base counts), nor near a recent claim of
another robot. It first announces an intent, waits `intent_hold_s` for a conflicting claim,
then sends DROP; jams and timeouts go through `SlotBook`. Pure: time is an injected `now()`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import enum
import math
from typing import Callable, Iterable

from achord_ncds.deployment_coordination import ClaimKind, Coordinator, DropClaim
from achord_ncds.simulated_dispenser import NCDS_CAPACITY
from achord_ncds.slots import DropResult, Next, SlotBook


@dataclass(frozen=True)
class DropSchedulerConfig:
    """Thresholds of the drop decision and its timers."""

    # Drop when the bottleneck SNR falls below this, in dB (T_C: each radio joins strongly).
    drop_below_snr_db: float = 20.0
    # ... while it is still at or above this (still in comms), in dB.
    comms_floor_snr_db: float = 0.0
    # No drop closer than this to an existing radio or the base, in metres.
    min_spacing_m: float = 10.0
    # Another robot's recent claim this close makes this robot back off, in metres.
    claim_radius_m: float = 10.0
    # How long another robot's claim counts as recent, in seconds.
    claim_window_s: float = 30.0
    # Time between announcing an intent and dropping, for conflicting claims to arrive, in s.
    intent_hold_s: float = 1.0
    # After backing off, time before a drop is considered again, in seconds.
    backoff_s: float = 5.0
    # Time to wait for the dispenser's reply to DROP before counting a timeout, in seconds.
    reply_timeout_s: float = 2.0
    # Slots in the dispenser.
    slots: int = NCDS_CAPACITY

    def __post_init__(self) -> None:
        """Refuse thresholds that make the decision meaningless."""
        for field in fields(self):
            value = getattr(self, field.name)
            if field.name == 'slots':
                if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 255:
                    raise ValueError(f'slots = {value!r}, expected an integer 1..255')
            elif not math.isfinite(value):
                raise ValueError(f'{field.name} = {value!r}, expected a finite number')
            elif not field.name.endswith('_db') and value < 0:
                raise ValueError(f'{field.name} = {value!r}, expected a value >= 0')
        if self.comms_floor_snr_db >= self.drop_below_snr_db:
            raise ValueError(
                f'comms_floor_snr_db = {self.comms_floor_snr_db} must be less than '
                f'drop_below_snr_db = {self.drop_below_snr_db}: between them the robot drops')
        if self.reply_timeout_s <= 0:
            raise ValueError(f'reply_timeout_s = {self.reply_timeout_s}, expected > 0 s')


class Phase(enum.Enum):
    """Where the scheduler is in the drop sequence."""

    IDLE = 'idle'
    ANNOUNCED = 'announced'
    DROPPING = 'dropping'
    BACKOFF = 'backoff'
    EXHAUSTED = 'exhausted'


@dataclass(frozen=True)
class Announce:
    """Publish this claim to the other robots."""

    claim: DropClaim


@dataclass(frozen=True)
class SendDrop:
    """Send DROP for this slot to the dispenser."""

    slot: int
    # 1 for the first try of this slot, 2 for the retry after a jam or timeout.
    attempt: int


@dataclass(frozen=True)
class BackOff:
    """This robot gave way to another robot's claim."""

    blocking: DropClaim


@dataclass(frozen=True)
class Exhausted:
    """No loaded slot is left."""


Action = Announce | SendDrop | BackOff | Exhausted


class DropScheduler:
    """Decides when this robot drops a radio and runs the drop to completion."""

    def __init__(self, config: DropSchedulerConfig, robot_id: str, *, now: Callable[[], float],
                 radios: Iterable[tuple[float, float]] = ((0.0, 0.0),)) -> None:
        self._config = config
        self._robot = robot_id
        self._now = now
        self._radios: list[tuple[float, float]] = list(radios)
        self._slots = SlotBook(config.slots)
        self._coordinator = Coordinator(robot_id, radius_m=config.claim_radius_m,
                                        window_s=config.claim_window_s, now=now)
        self._phase = Phase.IDLE
        self._position: tuple[float, float] | None = None
        self._intent: DropClaim | None = None
        self._slot: int | None = None
        self._attempt = 0
        self._deadline_s = 0.0
        self.counters: dict[str, int] = {
            'intents': 0, 'drops': 0, 'backoffs': 0, 'blocked_by_spacing': 0,
            'blocked_by_claims': 0, 'timeouts': 0, 'unexpected_replies': 0,
        }

    @property
    def phase(self) -> Phase:
        """Return the current phase."""
        return self._phase

    @property
    def slots(self) -> SlotBook:
        """Return the slot record (jam handling state)."""
        return self._slots

    @property
    def claim_counters(self) -> dict[str, int]:
        """Return the coordination counters (claims seen, own echoes ignored)."""
        return dict(self._coordinator.counters)

    @property
    def radios(self) -> tuple[tuple[float, float], ...]:
        """Return every radio position known (base, own drops, other robots' drops)."""
        others = tuple((c.x_m, c.y_m) for c in self._coordinator.dropped)
        return tuple(self._radios) + others

    def observe_claim(self, claim: DropClaim) -> list[Action]:
        """Take another robot's claim; back off at once if it blocks the announced intent."""
        self._coordinator.observe(claim)
        if self._phase is Phase.ANNOUNCED and self._intent is not None:
            blocking = self._coordinator.blocking(self._intent)
            if blocking is not None:
                return [self._back_off(blocking)]
        return []

    def observe_link(self, x_m: float, y_m: float, bottleneck_snr_db: float) -> list[Action]:
        """Take the robot's position and bottleneck SNR; start a drop when it is time."""
        if not (math.isfinite(x_m) and math.isfinite(y_m)) or math.isnan(bottleneck_snr_db):
            raise ValueError(f'position ({x_m!r}, {y_m!r}) and SNR {bottleneck_snr_db!r} '
                             'must be numbers')
        self._position = (x_m, y_m)
        actions = self.tick()
        if self._phase is not Phase.IDLE or not self._should_drop(bottleneck_snr_db):
            return actions
        intent = DropClaim(self._robot, ClaimKind.INTENT, x_m, y_m, self._now())
        blocking = self._coordinator.blocking(intent)
        if blocking is not None:
            self.counters['blocked_by_claims'] += 1
            return actions
        self.counters['intents'] += 1
        self._intent = intent
        self._phase = Phase.ANNOUNCED
        self._deadline_s = intent.stamp_s + self._config.intent_hold_s
        return actions + [Announce(intent)]

    def tick(self) -> list[Action]:
        """Advance timers: end of intent hold, reply timeout, end of back-off."""
        now = self._now()
        if self._phase is Phase.BACKOFF and now >= self._deadline_s:
            self._phase = Phase.IDLE
        elif self._phase is Phase.ANNOUNCED and now >= self._deadline_s:
            assert self._intent is not None
            blocking = self._coordinator.blocking(self._intent)
            if blocking is not None:
                return [self._back_off(blocking)]
            slot = self._slots.next_slot()
            if slot is None:
                self._phase = Phase.EXHAUSTED
                return [Exhausted()]
            self._phase = Phase.DROPPING
            return [self._send(slot, 1)]
        elif self._phase is Phase.DROPPING and now >= self._deadline_s:
            assert self._slot is not None
            self.counters['timeouts'] += 1
            return self._after_result(self._slot, DropResult.TIMEOUT)
        return []

    def on_result(self, slot: int, result: DropResult) -> list[Action]:
        """Take the dispenser's answer to the outstanding DROP."""
        if self._phase is not Phase.DROPPING or slot != self._slot:
            self.counters['unexpected_replies'] += 1
            return []
        return self._after_result(slot, result)

    def _should_drop(self, snr_db: float) -> bool:
        config = self._config
        if not config.comms_floor_snr_db <= snr_db < config.drop_below_snr_db:
            return False
        if self._slots.remaining == 0:
            return False
        assert self._position is not None
        x_m, y_m = self._position
        if any(math.hypot(x_m - rx, y_m - ry) < config.min_spacing_m for rx, ry in self.radios):
            self.counters['blocked_by_spacing'] += 1
            return False
        return True

    def _send(self, slot: int, attempt: int) -> SendDrop:
        self._slot = slot
        self._attempt = attempt
        self._deadline_s = self._now() + self._config.reply_timeout_s
        return SendDrop(slot, attempt)

    def _back_off(self, blocking: DropClaim) -> BackOff:
        self.counters['backoffs'] += 1
        self._phase = Phase.BACKOFF
        self._intent = None
        self._deadline_s = self._now() + self._config.backoff_s
        return BackOff(blocking)

    def _after_result(self, slot: int, result: DropResult) -> list[Action]:
        decision = self._slots.record(slot, result)
        if decision.next is Next.DONE:
            assert self._position is not None
            self.counters['drops'] += 1
            self._radios.append(self._position)
            self._phase = Phase.IDLE
            self._intent = None
            self._slot = None
            x_m, y_m = self._position
            done: list[Action] = [
                Announce(DropClaim(self._robot, ClaimKind.DROPPED, x_m, y_m, self._now()))]
            if self._slots.remaining == 0:
                self._phase = Phase.EXHAUSTED
                done.append(Exhausted())
            return done
        if decision.next is Next.EXHAUSTED:
            self._phase = Phase.EXHAUSTED
            self._slot = None
            return [Exhausted()]
        assert decision.slot is not None
        attempt = self._attempt + 1 if decision.next is Next.RETRY else 1
        return [self._send(decision.slot, attempt)]
