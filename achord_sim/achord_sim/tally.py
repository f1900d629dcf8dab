"""
The base's account of a mission: what arrived from whom, what is missing, what was repeated.

Key topics must arrive in order; mission-critical topics may arrive in any order. Both must
arrive complete and exactly once; the tally says where that failed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from achord_sim.traffic import Report


@dataclass
class StreamTally:
    """Arrivals of one (robot, topic) stream."""

    expected: int
    ordered: bool
    seen: set[int] = field(default_factory=set)
    duplicates: int = 0
    out_of_order: int = 0
    last_index: int = -1
    first_arrival_s: float | None = None
    last_arrival_s: float | None = None

    def add(self, report: Report, now_s: float) -> None:
        """Record one arrival."""
        if report.index in self.seen:
            self.duplicates += 1
            return
        if report.index < self.last_index:
            self.out_of_order += 1
        self.last_index = max(self.last_index, report.index)
        self.seen.add(report.index)
        if self.first_arrival_s is None:
            self.first_arrival_s = now_s
        self.last_arrival_s = now_s

    @property
    def missing(self) -> int:
        """Return how many expected messages have not arrived."""
        return sum(1 for i in range(self.expected) if i not in self.seen)

    @property
    def ok(self) -> bool:
        """Return whether the stream is complete, exactly once, and ordered where it must be."""
        order_ok = self.out_of_order == 0 or not self.ordered
        return self.missing == 0 and self.duplicates == 0 and order_ok


class MissionTally:
    """All streams the base expects, keyed by (robot, topic)."""

    def __init__(self, streams: dict[tuple[str, str], StreamTally]) -> None:
        self.streams = streams
        self.rejected = 0
        self.unexpected = 0

    def add(self, report: Report, now_s: float) -> None:
        """Record one arrival; reports from unknown streams are counted, not trusted."""
        stream = self.streams.get((report.robot, report.topic))
        if stream is None:
            self.unexpected += 1
            return
        stream.add(report, now_s)

    @property
    def complete(self) -> bool:
        """Return whether every expected message has arrived."""
        return all(s.missing == 0 for s in self.streams.values())

    @property
    def ok(self) -> bool:
        """Return whether every stream is correct and nothing bogus arrived."""
        return (all(s.ok for s in self.streams.values())
                and self.rejected == 0 and self.unexpected == 0)

    def as_dict(self) -> dict:
        """Return the account as JSON-able data (what the mission report reads)."""
        return {
            'complete': self.complete, 'ok': self.ok, 'rejected': self.rejected,
            'unexpected': self.unexpected,
            'streams': [{'robot': robot, 'topic': topic, 'expected': s.expected,
                         'delivered': len(s.seen), 'missing': s.missing,
                         'duplicates': s.duplicates, 'out_of_order': s.out_of_order,
                         'ordered': s.ordered, 'ok': s.ok}
                        for (robot, topic), s in sorted(self.streams.items())]}

    def report_lines(self) -> list[str]:
        """Return a human-readable table of the mission's delivery."""
        lines = [f"{'robot':<8} {'topic':<12} {'got':>5} {'expected':>8} {'missing':>7} "
                 f"{'dups':>5} {'reordered':>9}  verdict"]
        for (robot, topic), s in sorted(self.streams.items()):
            verdict = 'ok' if s.ok else 'FAIL'
            reordered = f'{s.out_of_order}' + ('' if s.ordered else ' (allowed)')
            lines.append(f'{robot:<8} {topic:<12} {len(s.seen):>5} {s.expected:>8} '
                         f'{s.missing:>7} {s.duplicates:>5} {reordered:>9}  {verdict}')
        lines.append(f'rejected (not a report): {self.rejected}, '
                     f'unexpected stream: {self.unexpected}')
        return lines
