"""
rclpy shell of the return-to-comms state machine.

In: buffer_status (backlog), pose (arrival, travel queries), irm/delta (the replica the targets
come from). Out: behavior/state (on every change and every period_s), goals/proposals (the
target while RETURNING or WAITING, every period_s; one withdrawal on resuming), /diagnostics.
"""

from __future__ import annotations

from typing import Any, Sequence

from achord_common.entrypoint import run_node
from achord_common.params import accept_tunable, declare_all
from achord_common.qos import GOAL_PROPOSALS, overriding_options, STATUS, TIME_SENSITIVE
from achord_comms_model.errors import CommsModelError
from achord_msgs.msg import BehaviorState, BufferStatus, GoalProposal
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from achord_behaviors import convert
from achord_behaviors.config import build_config, NodeConfig, SPECS
from achord_behaviors.replica import IrmReplica
from achord_behaviors.return_to_comms import BehaviorState as State, ReturnToComms, Transition


class ReturnToCommsNode(Node):
    """Feeds backlog, pose and IRM to the state machine; publishes its state and its goal."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('return_to_comms', **kwargs)
        self._config = build_config(declare_all(self, SPECS), self.get_namespace())
        cfg = self._config
        self._replica = IrmReplica(self, origin=f'{cfg.robot_id}/rtc-replica', config=cfg.irm,
                                   on_change=self._on_irm_change)
        self._machine = ReturnToComms(cfg.machine, now=self._now_s, irm=self._replica.irm)
        self._last_status_s: float | None = None
        self._last_pose_s: float | None = None
        self._rejected = {'buffer_status': 0, 'pose': 0}
        self._proposals_sent = 0
        opts = overriding_options()
        self._state_pub = self.create_publisher(BehaviorState, 'behavior/state', STATUS,
                                                qos_overriding_options=opts)
        self._proposal_pub = self.create_publisher(GoalProposal, 'goals/proposals', GOAL_PROPOSALS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', STATUS)
        self.create_subscription(BufferStatus, 'buffer_status', self._on_buffer_status, STATUS,
                                 qos_overriding_options=opts)
        self.create_subscription(PoseStamped, 'pose', self._on_pose, TIME_SENSITIVE,
                                 qos_overriding_options=opts)
        self.create_timer(cfg.period_s, self._on_timer)
        accept_tunable(self, SPECS, lambda values: build_config(values, self.get_namespace()),
                       self._retune)
        self._publish_state()

    def _retune(self, config: NodeConfig) -> None:
        """Take thresholds changed through the parameter services (no restart, no state lost)."""
        self._config = config
        self._machine.retune(config.machine)
        m = config.machine
        self.get_logger().info(
            f'retuned: upper_bytes {m.upper_bytes}, lower_bytes {m.lower_bytes}, timeout_s '
            f'{m.timeout_s}, arrival_radius_m {m.arrival_radius_m}, reresolve_margin_m '
            f'{m.reresolve_margin_m}')

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # ----------------------------------------------------------------- inputs
    def _on_buffer_status(self, msg: BufferStatus) -> None:
        try:
            change = self._machine.observe_backlog(
                convert.backlog_bytes(msg, self._config.backlog_destinations))
        except ValueError as error:
            self._reject('buffer_status', error)
            return
        self._last_status_s = self._now_s()
        self._report(change)

    def _on_pose(self, msg: PoseStamped) -> None:
        try:
            change = self._machine.observe_pose(convert.position_of(msg, self._config.frame_id))
        except CommsModelError as error:
            self._reject('pose', error)
            return
        self._last_pose_s = self._now_s()
        self._report(change)

    def _on_irm_change(self) -> None:
        self._report(self._machine.irm_changed())

    def _reject(self, what: str, error: Exception) -> None:
        self._rejected[what] += 1
        self.get_logger().warning(f'{what} rejected: {error}', throttle_duration_sec=5.0)

    def _on_timer(self) -> None:
        self._replica.bootstrap()
        self._report(self._machine.tick())
        self._publish_state()
        if self._machine.target is not None:
            self._publish_proposal()
        self._publish_diagnostics()

    # ----------------------------------------------------------------- outputs
    def _report(self, change: Transition | None) -> None:
        if change is None:
            return
        target = change.target.id if change.target is not None else '-'
        self.get_logger().info(
            f'{change.previous.value} -> {change.state.value} ({change.reason.value}), '
            f'target {target}, backlog {change.backlog_bytes} B', throttle_duration_sec=1.0)
        self._publish_state()
        # A new target at once; back to exploring: one withdrawal.
        self._publish_proposal()

    def _publish_state(self) -> None:
        self._state_pub.publish(convert.behavior_state(
            self._machine, robot=self._config.robot_id, stamp=self.get_clock().now().to_msg(),
            frame_id=self._config.frame_id))

    def _publish_proposal(self) -> None:
        self._proposals_sent += 1
        self._proposal_pub.publish(convert.return_proposal(
            self._machine.target, stamp=self.get_clock().now().to_msg(),
            frame_id=self._config.frame_id))

    def _publish_diagnostics(self) -> None:
        now = self._now_s()
        age = None if self._last_status_s is None else now - self._last_status_s
        if age is None:
            level, message = DiagnosticStatus.WARN, 'no buffer_status received yet'
        elif age > self._config.stale_after_s:
            level, message = DiagnosticStatus.WARN, f'buffer_status is {age:.1f} s old'
        elif self._machine.state is not State.EXPLORING and self._last_pose_s is None:
            level, message = DiagnosticStatus.WARN, 'returning without any pose received'
        else:
            level, message = DiagnosticStatus.OK, self._machine.state.value
        machine = self._machine
        target = machine.target
        irm = self._replica.irm
        values: dict[str, object] = {
            'state': machine.state.value,
            'reason': machine.reason.value if machine.reason else '',
            'episode': machine.episode,
            'target': target.id if target is not None else '',
            'target_checkpoint': target.checkpoint_id if target is not None else '',
            'target_distance_m': round(target.distance_m, 2) if target is not None else '',
            'backlog_bytes': machine.backlog_bytes,
            'backlog_destinations': ','.join(sorted(self._config.backlog_destinations)) or '*',
            'seconds_without_progress': round(machine.seconds_without_progress(), 3),
            'buffer_status_age_s': '' if age is None else round(age, 3),
            'pose_age_s': '' if self._last_pose_s is None else round(now - self._last_pose_s, 3),
            'irm_version': irm.version, 'irm_nodes': len(irm.nodes()),
            'rejected_status': self._rejected['buffer_status'],
            'rejected_pose': self._rejected['pose'],
            'proposals_sent': self._proposals_sent,
            **machine.counters,
            **{f'replica.{k}': v for k, v in sorted(self._replica.counters.items())},
        }
        self._diag_pub.publish(convert.diagnostics(
            stamp=self.get_clock().now().to_msg(),
            name=f'{self.get_fully_qualified_name()}: return to comms',
            hardware_id=self.get_namespace(), level=level, message=message, values=values))


def main(args: Sequence[str] | None = None) -> int:
    """Run the return_to_comms node."""
    return run_node(ReturnToCommsNode, args)
