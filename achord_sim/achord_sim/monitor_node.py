"""The base's mission monitor: tallies every report that arrives and says when all are in."""

from __future__ import annotations

from dataclasses import dataclass
import pathlib
import sys
from typing import Any, Mapping

from achord_common import qos
from achord_common.data_classes import DataClass
from achord_common.entrypoint import run_node
from achord_common.param_spec import ParameterError, ParamSpec
from achord_common.params import declare_all
from achord_common.topic_names import ROBOT_ID, TOPIC_NAME
from achord_sim.run_log import JsonLines, write_json
from achord_sim.tally import MissionTally, StreamTally
from achord_sim.traffic import decode
import rclpy
from rclpy.node import Node
from std_msgs.msg import String

PARAMS = [
    ParamSpec('robots', ['spot1'], 'Robot ids whose reports the base expects'),
    ParamSpec('artifact_count', 20, 'Artifact reports expected from each robot', minimum=0),
    ParamSpec('telemetry_count', 100, 'Telemetry reports expected from each robot', minimum=0),
    ParamSpec('topic_pattern', '{robot}/{topic}',
              'Local topic a received stream is republished on ({robot}, {topic} replaced)'),
    ParamSpec('report_period_s', 2.0, 'Seconds between progress lines', minimum=0.1),
    ParamSpec('exit_when_complete', True, 'Shut down once every expected report arrived'),
    ParamSpec('key_depth', 1000,
              'History depth of the key-data subscriptions: a burst released after a gap '
              'must fit, or the monitor misses what was delivered', minimum=1,
              maximum=1_000_000),
    ParamSpec('report_path', '',
              "Write the delivery account here as JSON, every period and at the end ('': no)"),
    ParamSpec('log_path', '',
              "Append one JSON line per arrival here (time, stamp, size; '': no)"),
]


LINGER_S = 1.0
STREAMS = ('artifacts', 'telemetry')


@dataclass(frozen=True)
class MonitorConfig:
    """Validated parameters of the mission monitor."""

    robots: tuple[str, ...]
    # (robot, stream) -> the local topic it is republished on.
    topics: Mapping[tuple[str, str], str]


def make_config(values: Mapping[str, Any]) -> MonitorConfig:
    """Check the robots and the topic each of their streams arrives on; name what is wrong."""
    robots = tuple(values['robots'])
    if not robots:
        raise ParameterError("parameter 'robots' is empty: the monitor would wait forever")
    if len(set(robots)) != len(robots):
        raise ParameterError(f"parameter 'robots' = {list(robots)} names a robot twice")
    for robot in robots:
        if not ROBOT_ID.match(robot):
            raise ParameterError(f"parameter 'robots': {robot!r} must be a robot id (a "
                                 'letter, then letters, digits or _)')
    pattern = values['topic_pattern']
    topics = {}
    for robot in robots:
        for stream in STREAMS:
            try:
                name = pattern.format(robot=robot, topic=stream)
            except (KeyError, IndexError, ValueError) as error:
                raise ParameterError(f"parameter 'topic_pattern' = {pattern!r} is not a valid "
                                     f'name template ({error}); use {{robot}} and '
                                     '{topic}') from None
            if not TOPIC_NAME.match(name.removeprefix('/')):
                raise ParameterError(f"parameter 'topic_pattern' = {pattern!r} gives "
                                     f'{name!r}, not a valid ROS topic name')
            topics[robot, stream] = name
    if len(set(topics.values())) != len(topics):
        raise ParameterError(f"parameter 'topic_pattern' = {pattern!r} gives one topic to "
                             'two streams: use both {robot} and {topic}')
    return MonitorConfig(robots, topics)


class MissionMonitor(Node):
    """Subscribes to every robot's republished streams and prints a delivery table."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__('mission_monitor', **node_options)
        values = declare_all(self, PARAMS)
        config = make_config(values)
        self._exit_when_complete = values['exit_when_complete']
        self._report_path = pathlib.Path(values['report_path']) if values['report_path'] else None
        self._report_errors = 0
        streams = {}
        for robot in config.robots:
            for topic, count, ordered, profile in (
                    ('artifacts', values['artifact_count'], False, qos.MISSION_CRITICAL),
                    ('telemetry', values['telemetry_count'], True,
                     qos.profile_for(DataClass.KEY, {'depth': values['key_depth']}))):
                streams[(robot, topic)] = StreamTally(expected=count, ordered=ordered)
                self.create_subscription(String, config.topics[robot, topic], self._on_report,
                                         profile)
        self.tally = MissionTally(streams)
        self._log = JsonLines(values['log_path'] or None)
        # A file that cannot be written is a wrong parameter: the mission's verdict and its
        # metrics are read from these files.
        if self._log.errors:
            raise ParameterError(f"parameter 'log_path' = {values['log_path']!r}: cannot "
                                 'open it for appending')
        if not self._write_report():
            raise ParameterError(f"parameter 'report_path' = {values['report_path']!r}: "
                                 'cannot write it')
        self.exit_code = 1  # until every report has arrived
        self._finishing = None
        self.create_timer(values['report_period_s'], self._progress)

    def _on_report(self, msg: String) -> None:
        try:
            report = decode(msg.data)
        except ValueError as error:
            self.tally.rejected += 1
            self.get_logger().warn(str(error), throttle_duration_sec=5.0)
            return
        now_s = self.get_clock().now().nanoseconds / 1e9
        stream = self.tally.streams.get((report.robot, report.topic))
        dup = stream is not None and report.index in stream.seen
        self.tally.add(report, now_s)
        self._log.write({'t': round(now_s, 6), 'robot': report.robot, 'topic': report.topic,
                         'index': report.index, 'stamp': report.stamp_s,
                         'bytes': len(msg.data), 'dup': dup})
        if self._exit_when_complete and self.tally.complete and self._finishing is None:
            # Linger a second: the process's other nodes (the recorder) take their copies of
            # the last arrivals before it shuts down.
            self._finishing = self.create_timer(LINGER_S, self._finish)

    def _progress(self) -> None:
        got = sum(len(s.seen) for s in self.tally.streams.values())
        want = sum(s.expected for s in self.tally.streams.values())
        self.get_logger().info(f'received {got}/{want} reports')
        self._write_report()

    def _write_report(self) -> bool:
        """Flush the arrival log and write the report; return False when it failed."""
        self._log.flush()
        if self._report_path is None or write_json(self._report_path, self.tally.as_dict()):
            return True
        if not self._report_errors:
            self.get_logger().error(f"cannot write report_path '{self._report_path}'")
        self._report_errors += 1
        return False

    def _finish(self) -> None:
        self._finishing.cancel()
        for line in self.tally.report_lines():
            self.get_logger().info(line)
        self.get_logger().info('MISSION OK' if self.tally.ok else 'MISSION FAILED')
        # The mission reads its verdict from report_path: one that was not written fails.
        written = self._write_report()
        self.exit_code = 0 if self.tally.ok and written else 1
        rclpy.try_shutdown(context=self.context)

    def destroy_node(self) -> None:
        """Close the arrival log with the node."""
        if hasattr(self, '_log'):
            self._log.close()
        super().destroy_node()


def main(args=None) -> int:
    """Run the mission monitor."""
    return run_node(MissionMonitor, args)


if __name__ == '__main__':
    sys.exit(main(sys.argv))
