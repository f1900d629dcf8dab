"""
What a node's /diagnostics level says: growing rejection counters and stranded data.

Counters only grow, so "the counter is not zero" would keep a node at WARN for ever after one
bad datagram, and "the level is OK" said nothing about a flood. Here a counter raises its
level (WARN or ERROR) while it grows and for `quiet_s` after it last grew, then clears; the
total stays visible in the values. Data that is queued towards a connected peer without any
progress for longer than `stranded_after_s` is an ERROR until it moves again.

Pure: plain numbers in, (level, text) out; used by the data reporter and the MM bridge
nodes, which map the levels onto diagnostic_msgs/DiagnosticStatus.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import fnmatch
from typing import Iterable, Mapping

from achord_common.param_spec import ParamSpec

# The two health timers every node with CounterWatch / ProgressWatch declares.
HEALTH_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('diagnostics.quiet_s', 30.0,
              'A rejection counter raises WARN/ERROR while it grows and this long after, in s',
              minimum=0.1, maximum=86400.0),
    ParamSpec('diagnostics.stranded_after_s', 60.0,
              'Queued data with no acknowledged progress this long while its link is '
              'connected is ERROR, in s', minimum=0.1, maximum=86400.0),
)


class Level(enum.IntEnum):
    """The levels of diagnostic_msgs/DiagnosticStatus (OK 0, WARN 1, ERROR 2)."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True)
class Rule:
    """A counter (or an fnmatch pattern of counters) and the level its growth raises."""

    pattern: str
    level: Level
    #: What the growth means, for the status message ('' : the counter's name).
    meaning: str = ''


@dataclass(frozen=True)
class Problem:
    """One reason the level is not OK."""

    level: Level
    text: str


class CounterWatch:
    """Raise a rule's level while its counter grows; clear `quiet_s` after it last grew."""

    def __init__(self, rules: Iterable[Rule], *, quiet_s: float) -> None:
        if quiet_s <= 0:
            raise ValueError(f'quiet_s must be > 0, got {quiet_s}')
        self.rules = tuple(rules)
        self.quiet_s = quiet_s
        self._last: dict[str, float] = {}
        self._grew: dict[str, tuple[float, float]] = {}  # name -> (when, by how much)

    def _rule(self, name: str) -> Rule | None:
        for rule in self.rules:  # the first matching rule decides
            if fnmatch.fnmatchcase(name, rule.pattern):
                return rule
        return None

    def update(self, counters: Mapping[str, float], now: float) -> list[Problem]:
        """Take the current counter values; return the problems active now, worst first."""
        for name, value in counters.items():
            before = self._last.get(name, 0.0)
            if value > before and self._rule(name) is not None:
                when, total = self._grew.get(name, (now, 0.0))
                # Growth within one quiet period adds up; after it, a new episode starts.
                total = total + (value - before) if now - when < self.quiet_s else value - before
                self._grew[name] = (now, total)
            self._last[name] = value
        problems = []
        for name, (when, total) in sorted(self._grew.items()):
            if now - when >= self.quiet_s:
                continue
            rule = self._rule(name)
            assert rule is not None
            label = rule.meaning or name.replace('_', ' ')
            problems.append(Problem(rule.level, f'{label}: +{total:g} ({name}, '
                                                f'{now - when:.0f} s ago)'))
        return sorted(problems, key=lambda p: -p.level)


class ProgressWatch:
    """ERROR while a peer with queued data and a connected link makes no progress."""

    def __init__(self, *, stranded_after_s: float) -> None:
        if stranded_after_s <= 0:
            raise ValueError(f'stranded_after_s must be > 0, got {stranded_after_s}')
        self.stranded_after_s = stranded_after_s
        self._since: dict[str, tuple[float, float]] = {}  # peer -> (progress seen, when)

    def update(self, peers: Mapping[str, tuple[float, bool, float]], now: float
               ) -> list[Problem]:
        """
        Take, per peer, (queued amount, connected, progress counter); return the stranded.

        The clock of a peer restarts whenever its progress counter moves, its queue empties
        or its link is down (a cut link is not a stall: nothing can move).
        """
        problems = []
        for peer, (queued, connected, progress) in sorted(peers.items()):
            if not queued or not connected:
                self._since.pop(peer, None)
                continue
            seen = self._since.get(peer)
            if seen is None or progress != seen[0]:
                self._since[peer] = (progress, now)
                continue
            stuck = now - seen[1]
            if stuck > self.stranded_after_s:
                problems.append(Problem(Level.ERROR, f'{queued:g} queued for {peer} stranded: '
                                                     f'no progress for {stuck:.0f} s while '
                                                     'connected'))
        return problems


def worst(problems: Iterable[Problem]) -> Level:
    """Return the highest level among problems (OK when there are none)."""
    return max((p.level for p in problems), default=Level.OK)


def summary(problems: list[Problem], ok_text: str) -> str:
    """Return the status message: every problem, worst first, or `ok_text`."""
    return '; '.join(p.text for p in problems) if problems else ok_text
