"""
Deployment coordination: two robots must not drop radios whose coverage is the same.

Teammates' plans and radios reach this robot as IRM nodes (RADIO_DEPLOYMENT_INTENT
`<robot>/intent`, DROPPED_RADIO `radio:<radio id>`), relayed by the robot's own IRM server.
The robots' clocks are not synchronised, so no sender stamp is ever compared with this robot's
clock or with another sender's: an intent counts for `window_s` from when THIS robot first saw
it (its local clock), and two intents that conflict are settled by robot id alone (the smaller
id keeps its intent, the other withdraws), which both robots compute alike. A robot that saw a
teammate's intent before announcing its own does not announce at all. The robot that keeps
its intent does not drop while the other's intent is still live: the other may have dropped
before learning of this one, and its radio then arrives and makes this robot withdraw. Both
robots drop only if each one's intent reached the other after the other's hold ended, i.e.
when the round trip of intents through the IRM exceeds twice `intent_hold_s`.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math
from typing import Callable, Iterable

from achord_ncds.coverage import Coverage, Disc


class ClaimKind(enum.Enum):
    """Whether an own claim is a plan, a fact, or a plan given up."""

    INTENT = 1
    DROPPED = 2
    WITHDRAWN = 3


@dataclass(frozen=True)
class DropClaim:
    """This robot's claim on a drop location, as published on ncds/drop_claims."""

    robot: str
    kind: ClaimKind
    # Drop position in the shared map frame, in metres.
    x_m: float
    y_m: float
    # When the claim was made, on this robot's clock (receivers never compare it).
    stamp_s: float

    def __post_init__(self) -> None:
        """Refuse a claim that cannot be published."""
        if not self.robot:
            raise ValueError('claim without a robot id')
        for name in ('x_m', 'y_m', 'stamp_s'):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"claim by '{self.robot}': {name} = {getattr(self, name)!r}, "
                                 'expected a finite number')


@dataclass(frozen=True)
class TeamIntent:
    """A teammate's live intent to drop at a place (from its IRM intent node)."""

    # The teammate's robot id (the node's label; '' when the node has none).
    robot: str
    x_m: float
    y_m: float
    # The IRM node id: two intent nodes with one label are two intents.
    node_id: str = ''


@dataclass(frozen=True)
class TeamRadio:
    """A radio a teammate dropped (from its IRM DROPPED_RADIO node); never expires."""

    radio: str
    robot: str
    x_m: float
    y_m: float


class Coordinator:
    """Teammates' intents (with local receipt times) and radios, asked about overlap."""

    def __init__(self, robot_id: str, *, coverage: Coverage, window_s: float,
                 now: Callable[[], float]) -> None:
        self._robot = robot_id
        self._coverage = coverage
        self._window_s = window_s
        self._now = now
        # Per intent (robot, node id): the intent and when this robot first received it
        # (local clock).
        self._intents: dict[tuple[str, str], tuple[TeamIntent, float]] = {}
        self._unlabelled: set[str] = set()
        self._radios: dict[str, TeamRadio] = {}
        # intents_seen: intents new or moved (each once, however often delivered);
        # intents_gone: intents tombstoned; intents_unlabelled: intent nodes without a robot
        # id, ignored (each once); radios_seen: teammates' radios new to this robot.
        self.counters: dict[str, int] = {'intents_seen': 0, 'intents_gone': 0,
                                         'intents_unlabelled': 0, 'radios_seen': 0,
                                         'own_records_ignored': 0,
                                         'intent_windows_restarted': 0}

    @property
    def radios(self) -> tuple[TeamRadio, ...]:
        """Return the radios teammates placed."""
        return tuple(self._radios.values())

    def update(self, intents: Iterable[TeamIntent], radios: Iterable[TeamRadio]) -> None:
        """
        Take the teammates' live intents and radios (a snapshot of the replica IRM).

        An intent not seen before (or moved) starts its window now; one gone from the
        snapshot (tombstoned: dropped or withdrawn) stops counting at once.
        """
        now = self._now()
        current: dict[tuple[str, str], tuple[TeamIntent, float]] = {}
        unlabelled: set[str] = set()
        for intent in intents:
            if not intent.robot:
                unlabelled.add(intent.node_id)
                continue
            if intent.robot == self._robot:
                self.counters['own_records_ignored'] += 1
                continue
            key = (intent.robot, intent.node_id)
            known = self._intents.get(key)
            if known is not None and known[0] == intent:
                current[key] = known
            else:
                self.counters['intents_seen'] += 1
                current[key] = (intent, now)
        self.counters['intents_gone'] += len(self._intents.keys() - current.keys())
        self.counters['intents_unlabelled'] += len(unlabelled - self._unlabelled)
        self._intents = current
        self._unlabelled = unlabelled
        for radio in radios:
            if radio.robot == self._robot:
                self.counters['own_records_ignored'] += 1
            elif radio.radio not in self._radios:
                self.counters['radios_seen'] += 1
                self._radios[radio.radio] = radio

    def live_intents(self) -> list[TeamIntent]:
        """Return the intents still counting (received no more than window_s ago, locally)."""
        now = self._now()
        if any(received_s > now for _, received_s in self._intents.values()):
            # This robot's clock went back (NTP step, sim time reset): a window restarts now
            # instead of lasting the jump longer.
            self.counters['intent_windows_restarted'] += 1
            self._intents = {key: (intent, min(received_s, now))
                             for key, (intent, received_s) in self._intents.items()}
        return [intent for intent, received_s in self._intents.values()
                if now - received_s <= self._window_s]

    def discs(self) -> list[Disc]:
        """Return the discs of teammates' live intents and of their radios."""
        return ([Disc(i.x_m, i.y_m, i.robot) for i in self.live_intents()]
                + [Disc(r.x_m, r.y_m, r.robot) for r in self._radios.values()])

    def covering(self, x_m: float, y_m: float) -> Disc | None:
        """Return a teammate's intended or dropped radio that makes a drop at (x, y) redundant."""
        return self._coverage.first_overlapping(x_m, y_m, self.discs())

    def conflict(self, mine: DropClaim) -> Disc | None:
        """
        Return what makes this robot withdraw its announced intent, if anything.

        A teammate's radio overlapping it always does; a teammate's overlapping intent does
        when that teammate's id is smaller (it keeps its intent, and computes the same).
        """
        cov = self._coverage
        for radio in self._radios.values():
            if cov.overlaps(mine.x_m, mine.y_m, Disc(radio.x_m, radio.y_m)):
                return Disc(radio.x_m, radio.y_m, radio.robot)
        for intent in sorted(self.live_intents(), key=lambda i: i.robot):
            if intent.robot < self._robot and cov.overlaps(
                    mine.x_m, mine.y_m, Disc(intent.x_m, intent.y_m)):
                return Disc(intent.x_m, intent.y_m, intent.robot)
        return None

    def pending(self, mine: DropClaim) -> TeamIntent | None:
        """
        Return an overlapping live intent of a teammate with a larger id, if any.

        That teammate withdraws when it learns of this intent, but it may have dropped
        before it did: this robot waits until the intent is tombstoned (withdrawn: drop) or
        its radio appears (dropped: conflict, withdraw), or the window ends. Waiting only on
        larger ids cannot deadlock.
        """
        cov = self._coverage
        return next((i for i in sorted(self.live_intents(), key=lambda i: i.robot)
                     if i.robot > self._robot and cov.overlaps(
                         mine.x_m, mine.y_m, Disc(i.x_m, i.y_m))), None)
