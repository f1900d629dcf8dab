"""
Deployment coordination: two robots must not drop radios in the same place.

A robot announces an INTENT before it drops and a DROPPED claim after. A claim by another robot
within `radius_m` that is recent (within `window_s`) makes this robot back off when it has
precedence: a DROPPED claim always has; between two intents the earlier one wins, and the
smaller robot id when both are stamped alike, so both robots agree without another round.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math
from typing import Callable


class ClaimKind(enum.Enum):
    """Whether a claim is a plan or a fact."""

    INTENT = 1
    DROPPED = 2


@dataclass(frozen=True)
class DropClaim:
    """A robot's claim on a drop location."""

    robot: str
    kind: ClaimKind
    # Drop position in the shared map frame, in metres.
    x_m: float
    y_m: float
    # When the claim was made, in seconds of the shared clock.
    stamp_s: float

    def __post_init__(self) -> None:
        """Refuse a claim that cannot be compared with others."""
        if not self.robot:
            raise ValueError('claim without a robot id')
        for name in ('x_m', 'y_m', 'stamp_s'):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"claim by '{self.robot}': {name} = {getattr(self, name)!r}, "
                                 'expected a finite number')

    def distance_m(self, x_m: float, y_m: float) -> float:
        """Return the distance from this claim to a point, in metres."""
        return math.hypot(self.x_m - x_m, self.y_m - y_m)

    def precedes(self, other: 'DropClaim') -> bool:
        """Return whether this claim wins over another one."""
        if self.kind is ClaimKind.DROPPED:
            return True
        if other.kind is ClaimKind.DROPPED:
            return False
        return (self.stamp_s, self.robot) < (other.stamp_s, other.robot)


class Coordinator:
    """Recent claims by other robots, asked whether this robot may drop at a point."""

    def __init__(self, robot_id: str, *, radius_m: float, window_s: float,
                 now: Callable[[], float]) -> None:
        self._robot = robot_id
        self._radius_m = radius_m
        self._window_s = window_s
        self._now = now
        self._claims: dict[str, DropClaim] = {}
        self._dropped: list[DropClaim] = []
        self.counters: dict[str, int] = {'claims': 0, 'own_claims_ignored': 0}

    @property
    def dropped(self) -> tuple[DropClaim, ...]:
        """Return the radios other robots placed; unlike intents they never expire."""
        return tuple(self._dropped)

    def observe(self, claim: DropClaim) -> None:
        """Record another robot's claim (our own echo is ignored)."""
        if claim.robot == self._robot:
            self.counters['own_claims_ignored'] += 1
            return
        self.counters['claims'] += 1
        if claim.kind is ClaimKind.DROPPED:
            self._dropped.append(claim)
        # One live claim per robot: the latest one replaces the earlier intent.
        latest = self._claims.get(claim.robot)
        if latest is None or claim.stamp_s >= latest.stamp_s:
            self._claims[claim.robot] = claim

    def blocking(self, mine: DropClaim) -> DropClaim | None:
        """Return a recent nearby claim of another robot that wins over mine, if any."""
        now = self._now()
        for claim in sorted(self._claims.values(), key=lambda c: (c.stamp_s, c.robot)):
            recent = now - claim.stamp_s <= self._window_s
            near = claim.distance_m(mine.x_m, mine.y_m) <= self._radius_m
            if recent and near and claim.precedes(mine):
                return claim
        return None
