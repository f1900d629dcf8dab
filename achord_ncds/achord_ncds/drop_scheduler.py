"""
When and where to drop a relay radio, and the sequence that gets one on the ground.

The trigger is the bottleneck SNR to base falling below `drop_below_snr_db`. The site is the
robot's position or a better one on its own trail behind it (drop_site.choose_site: recorded
SNR >= `site_min_snr_db`, no overlap with the coverage of own radios, the base, teammates'
radios or teammates' intents; junctions first, then the least travel behind). Below the comms
floor the current position cannot qualify, so the robot backtracks or does not drop. A site
behind is reached by proposing it as a goal (BACKTRACKING) until the robot is within
`arrival_radius_m`, or given up after `backtrack_timeout_s`. Then the robot announces an intent,
holds still (it proposes its own position) for `intent_hold_s` so a conflicting teammate intent
can arrive (longer while a larger-id teammate's overlapping intent is live), and sends DROP;
jams and timeouts go through SlotBook. With no loaded slot left it says so once and never
proposes a goal again. Pure: time is an injected `now()` (claim stamps) and a SteadyClock
(timers, claim window: a step back counts as no time, a leap ahead as a bounded step).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import enum
import math
from typing import Callable, Sequence

from achord_comms_model.propagation import (DEFAULT_NOISE_DBM, DEFAULT_TX_POWER_DBM,
                                            PathLossModel)

from achord_ncds.coverage import Coverage, Disc, strong_radius_m
from achord_ncds.deployment_coordination import ClaimKind, Coordinator, DropClaim
from achord_ncds.drop_site import choose_site, HERE, NoSite, Site, TeamRecords
from achord_ncds.simulated_dispenser import NCDS_CAPACITY
from achord_ncds.slots import DropResult, Next, SlotBook
from achord_ncds.steady_clock import SteadyClock

DEFAULT_STRONG_SNR_DB = 20.0
DEFAULT_COVERAGE_RADIUS_M = strong_radius_m(
    PathLossModel(), strong_snr_db=DEFAULT_STRONG_SNR_DB, tx_power_dbm=DEFAULT_TX_POWER_DBM,
    noise_dbm=DEFAULT_NOISE_DBM)
"""28.98 m: where the default model's predicted SNR falls to T_C = 20 dB."""

HOLD_LABEL = 'hold'
"""GoalProposal label while the robot holds still for an announced drop."""


def radio_id(robot_id: str, slot: int) -> str:
    """Return the mesh id of the radio a robot dropped from a slot."""
    return f'{robot_id}/radio{slot}'


@dataclass(frozen=True)
class DropSchedulerConfig:
    """Thresholds of the drop decision and its timers."""

    # Drop when the bottleneck SNR falls below this, in dB: above T_C (20 dB), so that the
    # hop each radio joins over, a little weaker by the time it is dropped, is still strong.
    drop_below_snr_db: float = 23.0
    # Below this there are no comms: the robot may only drop at a recorded site, in dB.
    comms_floor_snr_db: float = 0.0
    # A site qualifies when its (recorded) bottleneck SNR is at least this, in dB.
    site_min_snr_db: float = 3.0
    # Strong-comms radius of every radio, in metres (from the path-loss model).
    coverage_radius_m: float = DEFAULT_COVERAGE_RADIUS_M
    # A site sharing at least this fraction of its disc with another radio's is skipped.
    max_coverage_overlap: float = 0.5
    # A teammate's intent counts this long after this robot first received it, in seconds.
    claim_window_s: float = 30.0
    # Time between announcing an intent and dropping, for conflicting intents to arrive, in s
    # (must exceed half the round trip of an intent through the IRM to a teammate and back).
    intent_hold_s: float = 3.0
    # After giving up a drop, time before a drop is considered again, in seconds.
    backoff_s: float = 5.0
    # Time to wait for the dispenser's reply to DROP before counting a timeout, in seconds.
    reply_timeout_s: float = 2.0
    # Trail sites up to this much travel behind the robot are candidates, in metres.
    backtrack_range_m: float = 30.0
    # The robot has reached a backtrack site within this distance, in metres.
    arrival_radius_m: float = 2.0
    # A backtrack not arrived after this long is given up, in seconds.
    backtrack_timeout_s: float = 60.0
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
                f'drop_below_snr_db = {self.drop_below_snr_db}: below it there are no comms')
        if self.site_min_snr_db < self.comms_floor_snr_db:
            raise ValueError(
                f'site_min_snr_db = {self.site_min_snr_db} must be at least '
                f'comms_floor_snr_db = {self.comms_floor_snr_db}: a radio there must join '
                'the mesh')
        for name in ('reply_timeout_s', 'coverage_radius_m', 'max_coverage_overlap'):
            if getattr(self, name) <= 0:
                raise ValueError(f'{name} = {getattr(self, name)}, expected > 0')
        if self.max_coverage_overlap > 1:
            raise ValueError(f'max_coverage_overlap = {self.max_coverage_overlap}, '
                             'expected a fraction 0 < f <= 1')


class Phase(enum.Enum):
    """Where the scheduler is in the drop sequence."""

    IDLE = 'idle'
    BACKTRACKING = 'backtracking'
    ANNOUNCED = 'announced'
    DROPPING = 'dropping'
    BACKOFF = 'backoff'
    EXHAUSTED = 'exhausted'


@dataclass(frozen=True)
class Announce:
    """Publish this claim on ncds/drop_claims (the IRM server shares it as an IRM node)."""

    claim: DropClaim
    # The dispenser slot of a DROPPED claim, else None.
    slot: int | None = None


@dataclass(frozen=True)
class SendDrop:
    """Send DROP for this slot to the dispenser."""

    slot: int
    # 1 for the first try of this slot, 2 for the retry after a jam or timeout.
    attempt: int


@dataclass(frozen=True)
class BackOff:
    """This robot gave its drop up because of a teammate's intended or dropped radio."""

    blocking: Disc


@dataclass(frozen=True)
class ProposeGoal:
    """Propose this goal (SOURCE_DROP_BACKTRACK) and keep proposing it until ClearGoal."""

    x_m: float
    y_m: float
    # The IRM id of a backtrack site, or HOLD_LABEL while holding still for a drop.
    label: str


@dataclass(frozen=True)
class ClearGoal:
    """Withdraw the drop goal (active=false)."""


@dataclass(frozen=True)
class Exhausted:
    """No loaded slot is left: the robot explores on without drops (said once)."""


Action = Announce | SendDrop | BackOff | ProposeGoal | ClearGoal | Exhausted


class DropScheduler:
    """Decides when and where this robot drops a radio and runs the drop to completion."""

    def __init__(self, config: DropSchedulerConfig, robot_id: str, *, now: Callable[[], float],
                 steady: SteadyClock | None = None,
                 radios: Sequence[tuple[float, float]] = ((0.0, 0.0),),
                 trail: Callable[[float, float], Sequence[Site]] = lambda x, y: ()) -> None:
        self._config = config
        self._robot = robot_id
        # `now` stamps the claims; the timers and the claim window run on `steady` (by
        # default `now` with its steps back taken out).
        self._now = now
        self._steady = steady if steady is not None else SteadyClock(now)
        self._trail = trail
        self._coverage = Coverage(config.coverage_radius_m, config.max_coverage_overlap)
        # Own radios and the base, by id.
        self._own: dict[str, Disc] = {f'base{i}' if i else 'base': Disc(x, y)
                                      for i, (x, y) in enumerate(radios)}
        self._slots = SlotBook(config.slots)
        self._coordinator = Coordinator(robot_id, coverage=self._coverage,
                                        window_s=config.claim_window_s, now=self._steady)
        self._phase = Phase.IDLE
        self._position: tuple[float, float] | None = None
        self._intent: DropClaim | None = None
        self._site: Site | None = None
        self._from_backtrack = False
        # Hold over: a larger-id teammate's overlapping intent is still live.
        self._waiting = False
        self._goal: ProposeGoal | None = None
        self._unreachable: set[str] = set()
        self._skip_reason: NoSite | None = None
        self._slot: int | None = None
        self._attempt = 0
        # A DROP of the drop in progress went unanswered: a radio may have fallen.
        self._maybe_dropped = False
        # Where the robot held still for the latest drop (a late OK puts the radio there).
        self._drop_xy: tuple[float, float] | None = None
        self._deadline_s = 0.0
        self.counters: dict[str, int] = {
            'triggers': 0, 'intents': 0, 'drops': 0, 'backoffs': 0, 'withdrawn': 0,
            'skipped_for_teammate': 0, 'skipped_own_coverage': 0, 'no_drop_site': 0,
            'backtracks_started': 0, 'backtracks': 0, 'backtrack_timeouts': 0,
            'waits_for_teammate': 0, 'timeouts': 0, 'unexpected_replies': 0, 'exhausted': 0,
            'drops_not_sent': 0, 'clock_jumps': 0, 'late_drops': 0,
        }

    def retune(self, config: DropSchedulerConfig) -> None:
        """
        Put new thresholds in force from the next decision on (the phase carries on).

        Only thresholds may differ: the slots and the coverage disc shape what is already
        recorded, so a config that changes them is refused.
        """
        old = self._config
        if (config.slots, config.coverage_radius_m, config.max_coverage_overlap,
                config.claim_window_s) != (old.slots, old.coverage_radius_m,
                                           old.max_coverage_overlap, old.claim_window_s):
            raise ValueError('retune changes only thresholds and timers, not slots, coverage '
                             'or the claim window')
        self._config = config

    # ----------------------------------------------------------------- reading
    @property
    def phase(self) -> Phase:
        """Return the current phase."""
        return self._phase

    @property
    def slots(self) -> SlotBook:
        """Return the slot record (jam handling state)."""
        return self._slots

    @property
    def empty(self) -> bool:
        """Return whether no loaded slot is left (the robot explores without drops)."""
        return self._slots.remaining == 0

    @property
    def goal(self) -> ProposeGoal | None:
        """Return the goal this scheduler proposes now (None: none, or withdrawn)."""
        return self._goal

    @property
    def site(self) -> Site | None:
        """Return the backtrack site being driven to, if any."""
        return self._site

    @property
    def claim_counters(self) -> dict[str, int]:
        """Return the coordination counters (intents and radios of teammates seen)."""
        return dict(self._coordinator.counters)

    @property
    def radios(self) -> tuple[tuple[float, float], ...]:
        """Return every radio position known (base, own drops, teammates' drops)."""
        return tuple((d.x_m, d.y_m) for d in self._own.values()) + tuple(
            (r.x_m, r.y_m) for r in self._coordinator.radios)

    # ----------------------------------------------------------------- inputs
    def observe_team(self, records: TeamRecords) -> list[Action]:
        """Take the replica IRM's intents and radios; give a conflicting plan up at once."""
        self._coordinator.update(records.intents, records.radios)
        for radio in records.own_radios:
            self._own.setdefault(radio.radio, Disc(radio.x_m, radio.y_m))
        if self._phase is Phase.ANNOUNCED and self._intent is not None:
            blocking = self._coordinator.conflict(self._intent)
            if blocking is not None:
                return self._give_way(blocking)
        if self._phase is Phase.BACKTRACKING and self._site is not None:
            blocking = self._coordinator.covering(self._site.x_m, self._site.y_m)
            if blocking is not None:
                return self._give_way(blocking)
        return []

    def observe_pose(self, x_m: float, y_m: float) -> list[Action]:
        """Take the robot's position: arrival at a backtrack site starts the drop."""
        if not (math.isfinite(x_m) and math.isfinite(y_m)):
            raise ValueError(f'position ({x_m!r}, {y_m!r}) must be finite numbers')
        self._position = (x_m, y_m)
        return self._check_arrival()

    def observe_link(self, x_m: float, y_m: float, bottleneck_snr_db: float) -> list[Action]:
        """Take the robot's position and bottleneck SNR; start a drop when it is time."""
        if not (math.isfinite(x_m) and math.isfinite(y_m)) or math.isnan(bottleneck_snr_db):
            raise ValueError(f'position ({x_m!r}, {y_m!r}) and SNR {bottleneck_snr_db!r} '
                             'must be numbers')
        self._position = (x_m, y_m)
        actions = self.tick() + self._check_arrival()
        config = self._config
        if bottleneck_snr_db >= config.drop_below_snr_db:
            self._skip_reason = None  # the episode ended: a later skip is a new one
            return actions
        if self._phase is not Phase.IDLE or self.empty:
            return actions
        here = Site(HERE, x_m, y_m, bottleneck_snr_db)
        choice = choose_site(
            [here, *self._trail(x_m, y_m)], min_snr_db=config.site_min_snr_db,
            own_covered=lambda x, y: self._coverage.first_overlapping(
                x, y, self._own.values()) is not None,
            teammate_covered=lambda x, y: self._coordinator.covering(x, y) is not None,
            excluded=self._unreachable)
        if choice.site is None:
            assert choice.why_not is not None
            self._count_skip(choice.why_not)
            return actions
        self.counters['triggers'] += 1
        self._skip_reason = None
        site = choice.site
        if site.id == HERE or math.hypot(site.x_m - x_m, site.y_m - y_m) <= \
                config.arrival_radius_m:
            self._from_backtrack = site.id != HERE
            return actions + self._announce(x_m, y_m)
        self.counters['backtracks_started'] += 1
        self._phase = Phase.BACKTRACKING
        self._site = site
        self._from_backtrack = True
        self._deadline_s = self._clock() + config.backtrack_timeout_s
        return actions + [self._propose(site.x_m, site.y_m, site.id)]

    def tick(self) -> list[Action]:
        """Advance timers: backtrack timeout, intent hold, reply timeout, back-off."""
        now = self._clock()
        phase = self._phase
        if self.empty and phase not in (Phase.DROPPING, Phase.EXHAUSTED):
            return self._exhaust()  # e.g. the dispenser's STATUS reported every slot empty
        if phase is Phase.BACKOFF and now >= self._deadline_s:
            self._phase = Phase.IDLE
        elif phase is Phase.BACKTRACKING and now >= self._deadline_s:
            assert self._site is not None
            self.counters['backtrack_timeouts'] += 1
            self._unreachable.add(self._site.id)
            return self._abandon()
        elif phase is Phase.ANNOUNCED and now >= self._deadline_s:
            assert self._intent is not None
            blocking = self._coordinator.conflict(self._intent)
            if blocking is not None:
                return self._give_way(blocking)
            if self._coordinator.pending(self._intent) is not None:
                if not self._waiting:
                    self._waiting = True
                    self.counters['waits_for_teammate'] += 1
                return []  # it withdraws, or its radio appears and this robot withdraws
            slot = self._slots.next_slot()
            assert slot is not None  # not empty, checked above
            self._phase = Phase.DROPPING
            self._maybe_dropped = False
            self._drop_xy = self._position
            return [self._send(slot, 1)]
        elif phase is Phase.DROPPING and now >= self._deadline_s:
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

    def on_late_drop(self, slot: int) -> list[Action]:
        """
        Take an OK that came after its DROP was given up (timed out): that radio is down.

        A drop in progress ends with it (the DROP outstanding then finds its slot empty, or
        its radio is taken the same way); after the drop ended, the slot is recorded used and
        the radio announced where the robot held still for the drop.
        """
        if not 0 <= slot < len(self._slots.uses) or self._drop_xy is None:
            self.counters['unexpected_replies'] += 1
            return []
        self.counters['late_drops'] += 1
        if self._phase is Phase.DROPPING:
            return self._after_result(slot, DropResult.OK)
        self._slots.record(slot, DropResult.OK)
        self.counters['drops'] += 1
        x_m, y_m = self._drop_xy
        self._own[radio_id(self._robot, slot)] = Disc(x_m, y_m)
        return [Announce(DropClaim(self._robot, ClaimKind.DROPPED, x_m, y_m, self._now()),
                         slot)]

    def on_send_failed(self) -> list[Action]:
        """
        Take that the DROP just asked for could not be written (line down): no radio fell.

        It is no attempt, so the slot keeps its state. The drop is given up (back-off, goal
        withdrawn): with WITHDRAWN when no DROP of it can have put a radio down, without
        when an earlier DROP went out unanswered (once sent, a DROP is never withdrawn).
        """
        if self._phase is not Phase.DROPPING:
            return []
        self.counters['drops_not_sent'] += 1
        self._slot = None
        if not self._maybe_dropped:
            return self._abandon()
        self._intent = None
        self._site = None
        self._from_backtrack = False
        self._phase = Phase.BACKOFF
        self._deadline_s = self._clock() + self._config.backoff_s
        return self._clear_goal()

    # ----------------------------------------------------------------- steps
    def _clock(self) -> float:
        """Return now for the timers: a clock jump (NTP step, sim reset) is taken out."""
        now = self._steady()
        self.counters['clock_jumps'] = self._steady.jumps
        return now

    def _check_arrival(self) -> list[Action]:
        if self._phase is not Phase.BACKTRACKING or self._position is None:
            return []
        assert self._site is not None
        x_m, y_m = self._position
        if math.hypot(x_m - self._site.x_m, y_m - self._site.y_m) > \
                self._config.arrival_radius_m:
            return []
        blocking = self._coordinator.covering(x_m, y_m)
        if blocking is not None:
            return self._give_way(blocking)
        return self._announce(x_m, y_m)

    def _announce(self, x_m: float, y_m: float) -> list[Action]:
        intent = DropClaim(self._robot, ClaimKind.INTENT, x_m, y_m, self._now())
        self.counters['intents'] += 1
        self._intent = intent
        self._waiting = False
        self._phase = Phase.ANNOUNCED
        self._deadline_s = self._clock() + self._config.intent_hold_s
        return [Announce(intent), self._propose(x_m, y_m, HOLD_LABEL)]

    def _propose(self, x_m: float, y_m: float, label: str) -> ProposeGoal:
        self._goal = ProposeGoal(x_m, y_m, label)
        return self._goal

    def _clear_goal(self) -> list[Action]:
        if self._goal is None:
            return []
        self._goal = None
        return [ClearGoal()]

    def _count_skip(self, reason: NoSite) -> None:
        """Count a skipped drop once per trigger episode and reason, not once per sample."""
        if reason is self._skip_reason:
            return
        self._skip_reason = reason
        self.counters[{NoSite.TEAMMATE: 'skipped_for_teammate',
                       NoSite.OWN_COVERAGE: 'skipped_own_coverage',
                       NoSite.NOTHING: 'no_drop_site'}[reason]] += 1

    def _withdraw(self) -> list[Action]:
        """Publish WITHDRAWN for the intent (or the backtrack) being given up."""
        x_m, y_m = ((self._intent.x_m, self._intent.y_m) if self._intent is not None else
                    (self._site.x_m, self._site.y_m) if self._site is not None else
                    self._position or (0.0, 0.0))
        self.counters['withdrawn'] += 1
        self._intent = None
        self._site = None
        self._from_backtrack = False
        return [Announce(DropClaim(self._robot, ClaimKind.WITHDRAWN, x_m, y_m, self._now()))]

    def _abandon(self) -> list[Action]:
        actions = self._withdraw() + self._clear_goal()
        self._phase = Phase.BACKOFF
        self._deadline_s = self._clock() + self._config.backoff_s
        return actions

    def _give_way(self, blocking: Disc) -> list[Action]:
        self.counters['backoffs'] += 1
        self._count_skip(NoSite.TEAMMATE)
        return self._abandon() + [BackOff(blocking)]

    def _exhaust(self) -> list[Action]:
        actions: list[Action] = []
        if self._intent is not None or self._site is not None:
            actions += self._withdraw()
        actions += self._clear_goal()
        self._phase = Phase.EXHAUSTED
        self._slot = None
        self.counters['exhausted'] += 1
        return actions + [Exhausted()]

    def _send(self, slot: int, attempt: int) -> SendDrop:
        self._slot = slot
        self._attempt = attempt
        self._deadline_s = self._clock() + self._config.reply_timeout_s
        return SendDrop(slot, attempt)

    def _after_result(self, slot: int, result: DropResult) -> list[Action]:
        self._maybe_dropped |= result is DropResult.TIMEOUT
        decision = self._slots.record(slot, result)
        if decision.next is Next.DONE:
            assert self._position is not None
            self.counters['drops'] += 1
            if self._from_backtrack:
                self.counters['backtracks'] += 1
            x_m, y_m = self._position
            self._own[radio_id(self._robot, slot)] = Disc(x_m, y_m)
            self._phase = Phase.IDLE
            self._intent = None
            self._site = None
            self._from_backtrack = False
            self._slot = None
            done: list[Action] = [
                Announce(DropClaim(self._robot, ClaimKind.DROPPED, x_m, y_m, self._now()),
                         slot)]
            done += self._clear_goal()
            if self.empty:
                done += self._exhaust()
            return done
        if decision.next is Next.EXHAUSTED:
            return self._exhaust()
        assert decision.slot is not None
        attempt = self._attempt + 1 if decision.next is Next.RETRY else 1
        return [self._send(decision.slot, attempt)]
