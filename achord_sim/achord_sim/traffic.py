"""
What a simulated robot reports during a mission, as plain data.

Each message is a small JSON document carrying its producer, topic and a per-topic index, so
the base can check completeness, duplicates and order without any shared state.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
import random
import string


@dataclass(frozen=True)
class Report:
    """One generated message: who made it, on which topic, its index and when."""

    robot: str
    topic: str
    index: int
    stamp_s: float


def encode(report: Report, *, size_bytes: int = 0, rng: random.Random | None = None) -> str:
    """
    Return the JSON text of a report, padded to about size_bytes (never shorter).

    With an rng the padding is random letters, which compress about as badly as sensor data
    does (to ~75 %); without one it is a run of 'x' that compresses to almost nothing.
    """
    doc = {'robot': report.robot, 'topic': report.topic, 'index': report.index,
           'stamp_s': round(report.stamp_s, 6), 'pad': ''}
    text = json.dumps(doc, separators=(',', ':'))
    if size_bytes > len(text):
        count = size_bytes - len(text)
        doc['pad'] = 'x' * count if rng is None else random_letters(rng, count)
        text = json.dumps(doc, separators=(',', ':'))
    return text


# Byte value -> one of 52 letters (the 256 values cover them almost evenly).
_LETTERS = bytes(ord(string.ascii_letters[i % 52]) for i in range(256))


def random_letters(rng: random.Random, count: int) -> str:
    """Return count random ASCII letters (in C: a team of robots pads 30 kB/s each)."""
    return rng.randbytes(count).translate(_LETTERS).decode('ascii')


def decode(text: str) -> Report:
    """Parse a report; raise ValueError with the reason when it is not one."""
    try:
        doc = json.loads(text)
        report = Report(robot=str(doc['robot']), topic=str(doc['topic']),
                        index=int(doc['index']), stamp_s=float(doc['stamp_s']))
    except (ValueError, KeyError, TypeError) as error:
        raise ValueError(f'not a mission report: {error}') from None
    if report.index < 0 or not math.isfinite(report.stamp_s):
        raise ValueError(f'not a mission report: index {report.index}, stamp {report.stamp_s}')
    return report


@dataclass(frozen=True)
class Stream:
    """A periodic stream of reports on one topic, limited to count messages."""

    topic: str
    period_s: float
    count: int
    size_bytes: int = 0

    def due(self, elapsed_s: float, sent: int) -> int:
        """Return how many more messages are due after elapsed_s when sent were sent already."""
        if elapsed_s < 0:
            return 0
        wanted = min(self.count, int(elapsed_s / self.period_s) + 1)
        return max(0, wanted - sent)
