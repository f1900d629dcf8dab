"""rclpy shell of the return-to-comms state machine: buffer_status in, behavior/state out."""

from __future__ import annotations

from typing import Any, Sequence

from achord_data_reporter.entrypoint import run_node
from achord_data_reporter.params import declare_all
from achord_data_reporter.qos import overriding_options, STATUS
from achord_msgs.msg import BufferStatus
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from std_msgs.msg import String

from achord_behaviors import convert
from achord_behaviors.config import build_config, SPECS
from achord_behaviors.return_to_comms import ReturnToComms, Transition


class ReturnToCommsNode(Node):
    """Feeds the reliable backlog to the state machine and publishes its state."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('return_to_comms', **kwargs)
        self._config = build_config(declare_all(self, SPECS))
        self._machine = ReturnToComms(self._config.machine, now=self._now_s)
        self._last_status_s: float | None = None
        self._rejected_status = 0
        self._state_pub = self.create_publisher(
            String, 'behavior/state', STATUS, qos_overriding_options=overriding_options())
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', STATUS)
        self.create_subscription(BufferStatus, 'buffer_status', self._on_buffer_status, STATUS,
                                 qos_overriding_options=overriding_options())
        self.create_timer(self._config.period_s, self._on_timer)
        self._publish_state()

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_buffer_status(self, msg: BufferStatus) -> None:
        try:
            change = self._machine.observe_backlog(convert.backlog_bytes(msg))
        except ValueError as error:
            self._rejected_status += 1
            self.get_logger().warning(f'buffer_status rejected: {error}',
                                      throttle_duration_sec=5.0)
            return
        self._last_status_s = self._now_s()
        self._report(change)

    def _on_timer(self) -> None:
        self._report(self._machine.tick())
        self._publish_state()
        self._publish_diagnostics()

    def _report(self, change: Transition | None) -> None:
        if change is None:
            return
        target = change.target.name if change.target is not None else '-'
        self.get_logger().info(
            f'{change.previous.value} -> {change.state.value} ({change.reason.value}), '
            f'target {target}, backlog {change.backlog_bytes} B', throttle_duration_sec=1.0)
        self._publish_state()

    def _publish_state(self) -> None:
        self._state_pub.publish(convert.state_message(self._machine.state))

    def _publish_diagnostics(self) -> None:
        now = self._now_s()
        age = None if self._last_status_s is None else now - self._last_status_s
        if age is None:
            level, message = DiagnosticStatus.WARN, 'no buffer_status received yet'
        elif age > self._config.stale_after_s:
            level, message = DiagnosticStatus.WARN, f'buffer_status is {age:.1f} s old'
        else:
            level, message = DiagnosticStatus.OK, self._machine.state.value
        target = self._machine.target
        values: dict[str, object] = {
            'state': self._machine.state.value,
            'target': target.name if target is not None else '',
            'backlog_bytes': self._machine.backlog_bytes,
            'seconds_without_progress': round(self._machine.seconds_without_progress(), 3),
            'buffer_status_age_s': '' if age is None else round(age, 3),
            'rejected_status': self._rejected_status,
            **self._machine.counters,
        }
        self._diag_pub.publish(convert.diagnostics(
            stamp=self.get_clock().now().to_msg(),
            name=f'{self.get_fully_qualified_name()}: return to comms',
            hardware_id=self.get_namespace(), level=level, message=message, values=values))


def main(args: Sequence[str] | None = None) -> int:
    """Run the return_to_comms node."""
    return run_node(ReturnToCommsNode, args)
