"""
What changed the world during a run (goals taken, radios placed and removed), to replay it.

Two runs of a mission on the same seed do not follow the same paths: five processes on two
cores never replay the same timing, so goals arrive at other moments and the team spreads
differently. A comparison of two transport settings (ordered against unordered
mission-critical data) must hold the radio channel fixed. The world therefore writes every
event that moved a robot or changed the mesh, with the world time it took effect
(`world_events.jsonl`, one JSON document a line), and a later run can replay them: the
robots then drive the same tracks and the radios fall at the same places at the same times,
whatever their own autonomy decides, so the two runs differ only in what their settings do
to the data.

    {"t_s": float, "kind": "goal", "robot": str, "x": float, "y": float}
    {"t_s": float, "kind": "radio", "id": str, "by": str, "x": float, "y": float}
    {"t_s": float, "kind": "radio_removed", "id": str}

Motion is deterministic given its goals and their times (`motion.GoalMotion`), so a goal
replayed at its recorded time (kept to the microsecond) puts the robot where it was.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
import os
from typing import Any, Iterable, Mapping

KINDS = ('goal', 'radio', 'radio_removed')


class WorldEventsError(ValueError):
    """A replay file that cannot be replayed (missing, or a malformed line)."""


@dataclass(frozen=True)
class WorldEvent:
    """One event: a goal a robot took, or a radio that entered or left the mesh."""

    t_s: float
    kind: str
    # The robot whose goal it is, or the radio's id.
    subject: str
    # The goal or the radio's place (None for radio_removed).
    position: tuple[float, float] | None = None
    # The robot that dropped the radio ('' for goals and removals).
    by: str = ''

    def row(self) -> dict[str, Any]:
        """Return the event as one world_events.jsonl document."""
        doc: dict[str, Any] = {'t_s': round(self.t_s, 6), 'kind': self.kind}
        doc['robot' if self.kind == 'goal' else 'id'] = self.subject
        if self.position is not None:
            doc['x'], doc['y'] = self.position
        if self.kind == 'radio':
            doc['by'] = self.by
        return doc


def goal(t_s: float, robot: str, position: tuple[float, float]) -> WorldEvent:
    """Return the event of a robot taking a goal at world time t_s."""
    return WorldEvent(t_s, 'goal', robot, (float(position[0]), float(position[1])))


def radio(t_s: float, radio_id: str, by: str, position: tuple[float, float]) -> WorldEvent:
    """Return the event of a radio placed in the mesh."""
    return WorldEvent(t_s, 'radio', radio_id, (float(position[0]), float(position[1])), by)


def radio_removed(t_s: float, radio_id: str) -> WorldEvent:
    """Return the event of a radio leaving the mesh."""
    return WorldEvent(t_s, 'radio_removed', radio_id)


def parse(doc: Mapping[str, Any], where: str) -> WorldEvent:
    """Return the event one document describes; raise WorldEventsError naming where."""
    def number(key: str) -> float:
        value = doc.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise WorldEventsError(f'{where}: {key!r} must be a finite number, got {value!r}')
        return float(value)

    def name(key: str) -> str:
        value = doc.get(key)
        if not isinstance(value, str) or not value:
            raise WorldEventsError(f'{where}: {key!r} must be a non-empty string, got '
                                   f'{value!r}')
        return value

    kind = doc.get('kind')
    if kind not in KINDS:
        raise WorldEventsError(f'{where}: kind must be one of {", ".join(KINDS)}, got {kind!r}')
    t_s = number('t_s')
    if t_s < 0:
        raise WorldEventsError(f'{where}: t_s must be >= 0, got {t_s}')
    if kind == 'goal':
        return goal(t_s, name('robot'), (number('x'), number('y')))
    if kind == 'radio':
        return radio(t_s, name('id'), name('by'), (number('x'), number('y')))
    return radio_removed(t_s, name('id'))


def load(path: str | os.PathLike[str]) -> list[WorldEvent]:
    """
    Return a world_events.jsonl file's events in time order.

    Unlike the run logs the metrics read, a replay must be whole: a malformed line (other than
    a torn last one, left by a world that was killed) is an error, not a skip.
    """
    try:
        with open(path, encoding='utf-8') as stream:
            lines = stream.read().split('\n')
    except OSError as error:
        raise WorldEventsError(f'{path}: {error.strerror or error}') from None
    events: list[WorldEvent] = []
    last = max((i for i, line in enumerate(lines) if line.strip()), default=-1)
    for number, line in enumerate(lines):
        if not line.strip():
            continue
        where = f'{path}:{number + 1}'
        try:
            doc = json.loads(line)
        except ValueError:
            if number == last:
                break  # torn by a kill while writing
            raise WorldEventsError(f'{where}: not a JSON document') from None
        if not isinstance(doc, dict):
            raise WorldEventsError(f'{where}: not a JSON object')
        events.append(parse(doc, where))
    return sorted(events, key=lambda e: e.t_s)  # stable: same-time events keep their order


class Replay:
    """Hands out recorded events as world time passes them."""

    def __init__(self, events: Iterable[WorldEvent]) -> None:
        self._events = sorted(events, key=lambda e: e.t_s)
        self._next = 0

    @property
    def remaining(self) -> int:
        """Return how many events are still to come."""
        return len(self._events) - self._next

    def robots(self) -> set[str]:
        """Return the robots the recording has goals for."""
        return {e.subject for e in self._events if e.kind == 'goal'}

    def due(self, t_s: float) -> list[WorldEvent]:
        """Return, in time order, the events at or before t_s not handed out yet."""
        start = self._next
        while self._next < len(self._events) and self._events[self._next].t_s <= t_s:
            self._next += 1
        return self._events[start:self._next]
