"""A simulated robot's data sources: mission-critical artifacts and key telemetry."""

from __future__ import annotations

from dataclasses import dataclass
import random
import sys
from typing import Any
import zlib

from achord_common import qos
from achord_common.entrypoint import run_node
from achord_common.param_spec import ParameterError, ParamSpec
from achord_common.params import declare_all
from achord_sim.run_log import write_json
from achord_sim.traffic import encode, Report, Stream
from rclpy.node import Node
from std_msgs.msg import String

PARAMS = [
    ParamSpec('robot_id', 'spot1', 'Robot id written into every report'),
    ParamSpec('artifact_period_s', 1.0, 'Seconds between artifact reports', minimum=0.001),
    ParamSpec('artifact_count', 20, 'Artifact reports to send in all', minimum=0),
    ParamSpec('artifact_bytes', 200, 'Size of one artifact report in bytes', minimum=0,
              maximum=10_000_000),
    ParamSpec('telemetry_period_s', 0.2, 'Seconds between telemetry reports', minimum=0.001),
    ParamSpec('telemetry_count', 100, 'Telemetry reports to send in all', minimum=0),
    ParamSpec('telemetry_bytes', 1000, 'Size of one telemetry report in bytes', minimum=0,
              maximum=10_000_000),
    ParamSpec('start_delay_s', 2.0, 'Seconds to wait before the first report', minimum=0.0),
    ParamSpec('random_padding', True,
              'Pad reports with random letters (compress like sensor data) instead of one letter'),
    ParamSpec('log_path', '',
              "Write what was generated (per topic: count, bytes, first and last stamp) here "
              "as JSON, every second and at the end ('': no)"),
]


@dataclass(frozen=True)
class TrafficConfig:
    """Validated parameters of the traffic generator."""

    robot_id: str
    streams: tuple[Stream, ...]
    start_delay_s: float
    random_padding: bool
    log_path: str = ''


def make_config(values: dict) -> TrafficConfig:
    """Build the generator's config from declared parameter values."""
    return TrafficConfig(
        robot_id=values['robot_id'],
        streams=(Stream('artifacts', values['artifact_period_s'], values['artifact_count'],
                        values['artifact_bytes']),
                 Stream('telemetry', values['telemetry_period_s'], values['telemetry_count'],
                        values['telemetry_bytes'])),
        start_delay_s=values['start_delay_s'], random_padding=values['random_padding'],
        log_path=values['log_path'])


class TrafficGenerator(Node):
    """Publishes `artifacts` (mission-critical) and `telemetry` (key) reports on a schedule."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__('traffic_generator', **node_options)
        self._config = make_config(declare_all(self, PARAMS))
        profiles = {'artifacts': qos.MISSION_CRITICAL, 'telemetry': qos.KEY}
        self._pubs = {s.topic: self.create_publisher(
            String, s.topic, profiles[s.topic], qos_overriding_options=qos.overriding_options())
            for s in self._config.streams}
        self._sent = {s.topic: 0 for s in self._config.streams}
        self._account = {s.topic: {'generated': 0, 'bytes': 0, 'first_stamp': None,
                                   'last_stamp': None} for s in self._config.streams}
        self._log_errors = 0
        if not self._write_account():  # the mission's metrics are computed from it
            raise ParameterError(f"parameter 'log_path' = {self._config.log_path!r}: cannot "
                                 'write it')
        self._written_ns = 0
        self._start_ns = self.get_clock().now().nanoseconds
        seed = zlib.crc32(self._config.robot_id.encode())
        self._rng = random.Random(seed) if self._config.random_padding else None
        # Catch-up scheduling (Stream.due) keeps the rate exact; waking more often than the
        # fastest stream only costs CPU that a 2-core machine running a team needs.
        fastest = min(s.period_s for s in self._config.streams)
        self.create_timer(min(0.1, max(0.01, fastest / 2)), self._tick)

    def _tick(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        elapsed = (now_ns - self._start_ns) / 1e9 - self._config.start_delay_s
        for stream in self._config.streams:
            for _ in range(stream.due(elapsed, self._sent[stream.topic])):
                report = Report(self._config.robot_id, stream.topic, self._sent[stream.topic],
                                now_ns / 1e9)
                text = encode(report, size_bytes=stream.size_bytes, rng=self._rng)
                self._pubs[stream.topic].publish(String(data=text))
                self._sent[stream.topic] += 1
                account = self._account[stream.topic]
                account['generated'] += 1
                account['bytes'] += len(text)
                account['first_stamp'] = account['first_stamp'] or report.stamp_s
                account['last_stamp'] = report.stamp_s
        if now_ns - self._written_ns >= 10**9:
            self._written_ns = now_ns
            self._write_account()

    def _write_account(self) -> bool:
        """Write what was generated to log_path (if any); return False when it failed."""
        if self._config.log_path and not write_json(
                self._config.log_path, {'robot': self._config.robot_id,
                                        'topics': self._account}):
            if not self._log_errors:
                self.get_logger().error(f"cannot write log_path '{self._config.log_path}'")
            self._log_errors += 1
            return False
        return True

    def destroy_node(self) -> None:
        """Write the final account with the node."""
        if hasattr(self, '_account'):
            self._write_account()
        super().destroy_node()


def main(args=None) -> int:
    """Run the traffic generator."""
    return run_node(TrafficGenerator, args)


if __name__ == '__main__':
    sys.exit(main(sys.argv))
