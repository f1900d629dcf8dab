"""
The base's mission recorder: an MCAP bag of the run and the robots' log for the report.

Records the base's received topics (every robot's `artifacts`, `telemetry` and the IRM deltas
the base receives) and every robot's `buffer_status`, `behavior/state`, `ncds/status` and
`pose` (in the simulation the base's process can see the robots' DDS topics; on real robots a
recorder runs on each). Messages go to the bag serialized as they came; buffer status,
behaviour state and dispenser status are also appended to `robots.jsonl`.
"""

from __future__ import annotations

import sys
from typing import Any

from achord_common import qos
from achord_common.data_classes import DataClass
from achord_common.entrypoint import run_node
from achord_common.param_spec import ParamSpec
from achord_common.params import declare_all
from achord_msgs.msg import BehaviorState, BufferStatus, IrmDelta, NcdsStatus
from achord_msgs.names import behavior_state_name
from achord_sim.mission_recorder import behavior_row, buffer_row, McapBag, ncds_row
from achord_sim.msgdef import find_in_prefixes
from achord_sim.run_log import JsonLines
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.serialization import serialize_message
from std_msgs.msg import String

PARAMS = [
    ParamSpec('robots', ['spot1'], 'Robot ids whose topics are recorded'),
    ParamSpec('received_topics', ['artifacts', 'telemetry'],
              "Topics the base receives from each robot (recorded as '<robot>/<topic>')"),
    ParamSpec('key_depth', 1000, 'History depth of the received key-data subscriptions',
              minimum=1, maximum=1_000_000),
    ParamSpec('mcap_path', '', "MCAP file of the run ('': no bag)"),
    ParamSpec('log_path', '', "JSON-lines robots' log for the report ('': none)"),
]


def behavior_name(msg: BehaviorState) -> str:
    """Return a behaviour state's name (the one place that reads BehaviorState.state)."""
    return behavior_state_name(msg.state) or f'UNKNOWN_{int(msg.state)}'


class MissionRecorder(Node):
    """Writes the run's bag and the robots' log."""

    def __init__(self, **options: Any) -> None:
        super().__init__('mission_recorder', **options)
        values = declare_all(self, PARAMS)
        self._bag = McapBag(values['mcap_path'], find=find_in_prefixes()) \
            if values['mcap_path'] else None
        self._log = JsonLines(values['log_path'] or None)
        status = qos.profile_for(DataClass.STATUS, {'depth': 100})
        key = qos.profile_for(DataClass.KEY, {'depth': values['key_depth']})
        for robot in values['robots']:
            for topic in values['received_topics']:
                profile = key if topic == 'telemetry' else qos.MISSION_CRITICAL
                self._record(String, f'{robot}/{topic}', profile)
            self._record(BufferStatus, f'/{robot}/buffer_status', status,
                         lambda m, r=robot: self._log.write(buffer_row(
                             self._now_s(), r, m.total_bytes,
                             [(t.data_class, t.queued_bytes) for t in m.topics])))
            self._record(BehaviorState, f'/{robot}/behavior/state', status,
                         lambda m, r=robot: self._log.write(behavior_row(
                             self._now_s(), r, behavior_name(m), m.reason)))
            self._record(NcdsStatus, f'/{robot}/ncds/status', status,
                         lambda m, r=robot: self._log.write(ncds_row(
                             self._now_s(), r, m.remaining)))
            self._record(PoseStamped, f'/{robot}/pose', qos.TIME_SENSITIVE)
        self._record(IrmDelta, 'irm/delta_in', qos.KEY)
        self.create_timer(1.0, self._log.flush)

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds / 1e9

    def _record(self, msg_type: Any, topic: str, profile: Any, also: Any = None) -> None:
        type_name = f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'
        name = self.resolve_topic_name(topic)

        def on_message(msg: Any) -> None:
            if self._bag is not None:
                self._bag.write(name, type_name, serialize_message(msg),
                                log_time_ns=self.get_clock().now().nanoseconds)
            if also is not None:
                also(msg)
        self.create_subscription(msg_type, topic, on_message, profile)

    def destroy_node(self) -> None:
        """Close the bag (its summary holds the counts per topic) and the log."""
        if getattr(self, '_bag', None) is not None:
            self._bag.close()
            counts = ', '.join(f'{t} {n}' for t, n in sorted(self._bag.counts.items()))
            self.get_logger().info(f'bag {self._bag.path}: {counts}')
        if hasattr(self, '_log'):
            self._log.close()
        super().destroy_node()


def main(args=None) -> int:
    """Run the mission recorder."""
    return run_node(MissionRecorder, args)


if __name__ == '__main__':
    sys.exit(main(sys.argv))
