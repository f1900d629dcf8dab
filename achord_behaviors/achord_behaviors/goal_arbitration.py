"""
Goal arbitration: one navigation goal out of exploration, return-to-comms and drop backtracking.

Each behaviour proposes goals independently; this picks one by a fixed priority so the planner
never receives two masters. The default order puts drop backtracking first (a short move back to
where a radio can still be dropped restores the mesh, which can make a return unnecessary), then
return-to-comms (the backlog must drain), then exploration. Goals older than `max_age_s` are
ignored: a behaviour that stopped proposing must not steer the robot with a stale goal.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math
from typing import Iterable


class GoalSource(enum.Enum):
    """Which behaviour proposed a goal."""

    DROP_BACKTRACK = 'drop_backtrack'
    RETURN_TO_COMMS = 'return_to_comms'
    EXPLORATION = 'exploration'

    @classmethod
    def parse(cls, text: str) -> 'GoalSource':
        """Read a source from parameter text such as 'return_to_comms'."""
        for member in cls:
            if member.value == text.strip().lower():
                return member
        allowed = ', '.join(m.value for m in cls)
        raise ValueError(f"unknown goal source '{text}' (expected one of: {allowed})")


DEFAULT_PRIORITY = (GoalSource.DROP_BACKTRACK, GoalSource.RETURN_TO_COMMS,
                    GoalSource.EXPLORATION)


@dataclass(frozen=True)
class Goal:
    """A navigation goal proposed by one behaviour."""

    source: GoalSource
    # Goal position in the map frame, in metres.
    x_m: float
    y_m: float
    # When the behaviour proposed it, in seconds of the injected clock.
    stamp_s: float
    # Free text for logs, e.g. the checkpoint name.
    label: str = ''

    def __post_init__(self) -> None:
        """Fail where a goal is made, not in the planner that cannot use it."""
        for name in ('x_m', 'y_m', 'stamp_s'):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f'{self.source.value} goal: {name} = '
                                 f'{getattr(self, name)!r}, expected a finite number')


@dataclass(frozen=True)
class ArbitrationConfig:
    """Priority order (first wins) and how old a goal may be before it is ignored."""

    priority: tuple[GoalSource, ...] = DEFAULT_PRIORITY
    # Goals older than this are ignored, in seconds.
    max_age_s: float = 10.0

    def __post_init__(self) -> None:
        """Require every source exactly once, and a usable age limit."""
        if sorted(s.value for s in self.priority) != sorted(s.value for s in GoalSource):
            names = ', '.join(s.value for s in self.priority) or '(empty)'
            raise ValueError(f'priority = [{names}] must list each of '
                             f"{', '.join(s.value for s in GoalSource)} exactly once")
        if math.isnan(self.max_age_s) or self.max_age_s <= 0:
            raise ValueError(f'max_age_s = {self.max_age_s!r}, expected a time > 0 s')


@dataclass(frozen=True)
class Arbitration:
    """The chosen goal and what was set aside, so a node can report why."""

    chosen: Goal | None
    # Fresh goals that lost to a higher priority or to a newer goal of the same source.
    suppressed: tuple[Goal, ...]
    # Goals ignored because they were older than max_age_s.
    stale: tuple[Goal, ...]


def arbitrate(goals: Iterable[Goal], *, now_s: float,
              config: ArbitrationConfig = ArbitrationConfig()) -> Arbitration:
    """Pick the newest fresh goal of the highest-priority source that has one."""
    fresh: list[Goal] = []
    stale: list[Goal] = []
    for goal in goals:
        (stale if now_s - goal.stamp_s > config.max_age_s else fresh).append(goal)
    rank = {source: index for index, source in enumerate(config.priority)}
    # Highest priority first, then newest first; the label breaks exact ties deterministically.
    ordered = sorted(fresh, key=lambda g: (rank[g.source], -g.stamp_s, g.label))
    chosen = ordered[0] if ordered else None
    return Arbitration(chosen, tuple(ordered[1:]), tuple(stale))


@dataclass(frozen=True)
class Decision:
    """One arbitration by the board, and whether its choice differs from the previous one."""

    arbitration: Arbitration
    # True when the chosen goal (source, position, label) differs from the last decision's.
    changed: bool


class GoalBoard:
    """
    The newest proposal of each source, and the choice among them.

    A proposal replaces the source's previous one (whatever its stamp: stamps are local receipt
    times, so the newest received is the newest); a withdrawal removes it at once, so a lower
    priority source takes over without waiting for the old goal to go stale.
    """

    def __init__(self, config: ArbitrationConfig = ArbitrationConfig()) -> None:
        self._config = config
        self._goals: dict[GoalSource, Goal] = {}
        self._last: tuple[object, ...] | None = None
        self.counters: dict[str, int] = {'proposals': 0, 'withdrawals': 0, 'decisions': 0,
                                         'choice_changes': 0}

    def goals(self) -> tuple[Goal, ...]:
        """Return the newest goal of each source that has one."""
        return tuple(self._goals.values())

    def propose(self, goal: Goal) -> None:
        """Record a source's newest goal."""
        self.counters['proposals'] += 1
        self._goals[goal.source] = goal

    def withdraw(self, source: GoalSource) -> None:
        """Forget a source's goal (it no longer wants one)."""
        self.counters['withdrawals'] += 1
        self._goals.pop(source, None)

    def decide(self, now_s: float) -> Decision:
        """Arbitrate now; `changed` tells a node whether to publish at once."""
        result = arbitrate(self._goals.values(), now_s=now_s, config=self._config)
        chosen = result.chosen
        key = None if chosen is None else (chosen.source, chosen.x_m, chosen.y_m, chosen.label)
        changed = key != self._last
        self._last = key
        self.counters['decisions'] += 1
        if changed:
            self.counters['choice_changes'] += 1
        return Decision(result, changed)
