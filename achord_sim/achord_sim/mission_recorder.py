"""
The mission recorder's core: an MCAP file of serialized ROS 2 messages, and the robots' log.

`McapBag` writes CDR messages as they came off DDS under `ros2msg` schemas (what `ros2 bag`
records, so Foxglove and `ros2 bag` open it), one channel per topic, and counts what it wrote
per topic. `robot_row` turns a robot's buffer status, behaviour state or dispenser status
(already read into plain values) into a `robots.jsonl` row (see `run_log`). No rclpy.
"""

from __future__ import annotations

from collections import Counter
import pathlib
from typing import Any, BinaryIO

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from achord_sim.msgdef import Finder, full_text


class McapBag:
    """One MCAP file; `write` takes a topic, its type, CDR bytes and times in ns."""

    def __init__(self, path: str | pathlib.Path, *, find: Finder,
                 profile: str = 'ros2') -> None:
        self.path = pathlib.Path(path)
        self._stream: BinaryIO | None = open(self.path, 'wb')
        self._writer = Writer(self._stream, compression=CompressionType.ZSTD)
        self._writer.start(profile=profile, library='achord_sim mission_recorder')
        self._find = find
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: Counter[str] = Counter()
        self.counts: Counter[str] = Counter()
        self.errors: Counter[str] = Counter()

    def _channel(self, topic: str, type_name: str) -> int:
        channel = self._channels.get(topic)
        if channel is not None:
            return channel
        schema = self._schemas.get(type_name)
        if schema is None:
            name = type_name if '/msg/' in type_name else type_name.replace('/', '/msg/', 1)
            schema = self._writer.register_schema(
                name=name, encoding='ros2msg', data=full_text(name, self._find).encode())
            self._schemas[type_name] = schema
        channel = self._writer.register_channel(topic=topic, message_encoding='cdr',
                                                schema_id=schema)
        self._channels[topic] = channel
        return channel

    def write(self, topic: str, type_name: str, data: bytes, *, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Write one message (an unknown type is counted in `errors`, never raised)."""
        if self._stream is None:
            self.errors['closed'] += 1
            return
        try:
            channel = self._channel(topic, type_name)
        except (FileNotFoundError, ValueError):
            self.errors[f'schema:{type_name}'] += 1
            return
        self._writer.add_message(channel_id=channel, log_time=log_time_ns, data=data,
                                 publish_time=publish_time_ns or log_time_ns,
                                 sequence=self._sequence[topic])
        self._sequence[topic] += 1
        self.counts[topic] += 1

    def close(self) -> None:
        """Write the summary and close the file (idempotent)."""
        if self._stream is None:
            return
        self._writer.finish()
        self._stream.close()
        self._stream = None


def buffer_row(t: float, robot: str, total_bytes: int,
               topics: list[tuple[int, int]]) -> dict[str, Any]:
    """Return a `buffer` row: total queued bytes and bytes per data class ((class, bytes))."""
    by_class: Counter[str] = Counter()
    for data_class, queued in topics:
        by_class[str(int(data_class))] += int(queued)
    return {'t': round(t, 3), 'robot': robot, 'kind': 'buffer', 'total_bytes': int(total_bytes),
            'by_class': dict(by_class)}


def behavior_row(t: float, robot: str, state: str, reason: str) -> dict[str, Any]:
    """Return a `behavior` row (state as a name: EXPLORING, RETURNING, WAITING)."""
    return {'t': round(t, 3), 'robot': robot, 'kind': 'behavior', 'state': state,
            'reason': reason}


def ncds_row(t: float, robot: str, remaining: int) -> dict[str, Any]:
    """Return an `ncds` row: radios left in the dispenser."""
    return {'t': round(t, 3), 'robot': robot, 'kind': 'ncds', 'remaining': int(remaining)}


def bag_counts(path: str | pathlib.Path) -> dict[str, int]:
    """Return the messages per topic an MCAP file's summary says it holds."""
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    if summary is None or summary.statistics is None:
        return {}
    counts = summary.statistics.channel_message_counts
    return {summary.channels[c].topic: int(n) for c, n in counts.items()}
