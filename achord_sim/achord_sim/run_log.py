"""
The raw logs a mission run writes, one JSON document a line, and how to read them back.

Every mission figure (delay, rates, range, up time, backlog after reconnect) is computed from
these logs by `mission_metrics`; nothing is taken from the settings. Times are wall-clock
seconds (the ROS system clock of the process that measured them; all processes of a simulated
mission share the machine's clock).

- `deliveries.jsonl` (the base's mission monitor): one line per arrival of a report,
  `{"t": arrival, "robot", "topic", "index", "stamp": publish time, "bytes", "dup": bool}`.
- `traffic_<robot>.json` (each robot's traffic generator): per topic, `generated`, `bytes`,
  `first_stamp`, `last_stamp`.
- `world_track.jsonl` (the world, once a second): `{"t", "t_s", "base_id", "base": [x, y],
  "positions": {r: [x, y]},
  "routes": {r: {"hops", "snr_db"}}, "radios": {id: [x, y]}, "links": [[a, b, snr_db]],
  "behaviors": {r: name}, "base_rx_bytes", "base_tx_bytes"}` (the last two: datagram bytes
  the mesh delivered to / from the base since the start).
- `world_events.jsonl` (the world, as they happen): every goal taken and radio placed or
  removed with its world time (`world_events`), what a replay of the run reads.
- `robots.jsonl` (the base's recorder): `{"t", "robot", "kind": "buffer", "total_bytes",
  "by_class": {"1": bytes, "2": bytes}}`, `{"t", "robot", "kind": "behavior", "state",
  "reason"}` and `{"t", "robot", "kind": "ncds", "remaining"}`.
"""

from __future__ import annotations

import json
import os
import pathlib
from typing import Any, Iterator, Mapping, TextIO

DELIVERIES = 'deliveries.jsonl'
WORLD_TRACK = 'world_track.jsonl'
WORLD_EVENTS = 'world_events.jsonl'
ROBOTS = 'robots.jsonl'


def traffic_file(robot: str) -> str:
    """Return the file name of a robot's generated-traffic account."""
    return f'traffic_{robot}.json'


class JsonLines:
    """Appends one JSON document a line; write errors are counted, never raised."""

    def __init__(self, path: str | os.PathLike[str] | None) -> None:
        self.path = pathlib.Path(path) if path else None
        self.lines = 0
        self.errors = 0
        self._stream: TextIO | None = None
        if self.path is not None:
            try:
                self._stream = open(self.path, 'a', encoding='utf-8')
            except OSError:
                self.errors += 1

    def write(self, doc: Mapping[str, Any]) -> None:
        """Append one document."""
        if self._stream is None:
            return
        try:
            self._stream.write(json.dumps(doc, separators=(',', ':')) + '\n')
            self.lines += 1
        except (OSError, ValueError, TypeError):
            self.errors += 1

    def flush(self) -> None:
        """Push what was written to the file."""
        if self._stream is not None:
            try:
                self._stream.flush()
            except OSError:
                self.errors += 1

    def close(self) -> None:
        """Flush and close the file; later writes are ignored."""
        if self._stream is not None:
            self.flush()
            self._stream.close()
            self._stream = None


def write_json(path: str | os.PathLike[str], doc: Any) -> bool:
    """Write a JSON document atomically; return False when it could not be written."""
    path = pathlib.Path(path)
    tmp = path.with_name(path.name + '.tmp')
    try:
        tmp.write_text(json.dumps(doc, indent=1))
        os.replace(tmp, path)
    except OSError:
        return False
    return True


def read_lines(path: str | os.PathLike[str]) -> Iterator[dict[str, Any]]:
    """Yield every well-formed document of a JSON-lines file (a torn last line is skipped)."""
    try:
        stream = open(path, encoding='utf-8')
    except OSError:
        return
    with stream:
        for line in stream:
            try:
                doc = json.loads(line)
            except ValueError:
                continue
            if isinstance(doc, dict):
                yield doc


def read_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Return a JSON document, or {} when it is missing or unreadable."""
    try:
        doc = json.loads(pathlib.Path(path).read_text())
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}
