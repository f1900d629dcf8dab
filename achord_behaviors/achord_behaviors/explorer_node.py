"""
explorer node: frontier exploration that spreads the team out (core: exploration.py).

In: pose, irm/delta (the replica the frontiers and claims come from). Out: goals/proposals
(SOURCE_EXPLORATION, every period_s and at once when the goal changes), irm/update calls (the
claim: the frontier re-written with label = robot_id; asynchronous, never waited for in a
callback), /diagnostics.
"""

from __future__ import annotations

from typing import Any, Sequence

from achord_common.entrypoint import run_node
from achord_common.params import declare_all
from achord_common.qos import GOAL_PROPOSALS, overriding_options, STATUS, TIME_SENSITIVE
from achord_comms_model.errors import CommsModelError
from achord_msgs.msg import GoalProposal
from achord_msgs.srv import IrmUpdate
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.task import Future

from achord_behaviors import convert
from achord_behaviors.config import build_explorer_config, EXPLORER_SPECS
from achord_behaviors.exploration import Claim, Explorer, Step
from achord_behaviors.replica import IrmReplica


class ExplorerNode(Node):
    """Decides on the replica every period_s, claims through irm/update, proposes the goal."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('explorer', **kwargs)
        self._config = build_explorer_config(declare_all(self, EXPLORER_SPECS),
                                             self.get_namespace())
        cfg = self._config
        self._replica = IrmReplica(self, origin=f'{cfg.robot_id}/explorer-replica',
                                   config=cfg.irm, on_change=self._on_irm_change)
        self._explorer = Explorer(cfg.core, now=self._now_s, irm=self._replica.irm)
        self._counters = {'rejected_pose': 0, 'claims_sent': 0, 'claims_accepted': 0,
                          'claims_rejected': 0, 'claims_waiting_for_server': 0,
                          'proposals_sent': 0}
        self._pending_claim: Claim | None = None
        self._unsent_claim: Claim | None = None
        self._last_step: Step | None = None
        self._last_rejection = ''
        self._proposal_pub = self.create_publisher(GoalProposal, 'goals/proposals', GOAL_PROPOSALS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', STATUS)
        self.create_subscription(PoseStamped, 'pose', self._on_pose, TIME_SENSITIVE,
                                 qos_overriding_options=overriding_options())
        self._update = self.create_client(IrmUpdate, 'irm/update')
        self.create_timer(cfg.period_s, self._on_timer)

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_pose(self, msg: PoseStamped) -> None:
        try:
            self._explorer.observe_pose(convert.position_of(msg, self._config.frame_id))
        except CommsModelError as error:
            self._counters['rejected_pose'] += 1
            self.get_logger().warning(f'pose rejected: {error}', throttle_duration_sec=5.0)

    def _on_irm_change(self) -> None:
        self._explorer.irm_changed()
        step = self._explorer.step()
        self._act(step, publish=step.changed)

    def _on_timer(self) -> None:
        self._replica.bootstrap()
        self._act(self._explorer.step(), publish=True)
        self._publish_diagnostics()

    def _act(self, step: Step, *, publish: bool) -> None:
        self._last_step = step
        if step.changed and step.goal is not None:
            self.get_logger().info(f'exploration goal: {step.goal.label} '
                                   f'(cost {step.goal.cost_m:.1f} m, {step.reason})')
        if step.claim is not None:
            self._unsent_claim = step.claim
        unsent = self._unsent_claim
        if unsent is not None and (step.goal is None or step.goal.id != unsent.frontier_id):
            self._unsent_claim = None  # the goal moved on: that claim is not wanted any more
        self._send_claim()
        if publish and step.goal is not None:
            self._counters['proposals_sent'] += 1
            self._proposal_pub.publish(convert.exploration_proposal(
                step.goal, stamp=self.get_clock().now().to_msg(),
                frame_id=self._config.frame_id))

    def _send_claim(self) -> None:
        claim = self._unsent_claim
        if claim is None or self._pending_claim is not None:
            return
        if not self._update.service_is_ready():
            self._counters['claims_waiting_for_server'] += 1
            return
        self._unsent_claim = None
        self._pending_claim = claim
        self._counters['claims_sent'] += 1
        future = self._update.call_async(convert.claim_request(claim, self._config.robot_id))
        future.add_done_callback(lambda f: self._on_claim_done(f, claim))

    def _on_claim_done(self, future: Future, claim: Claim) -> None:
        self._pending_claim = None
        response = future.result()
        if response is None or response.rejected:
            self._counters['claims_rejected'] += 1
            self._last_rejection = '; '.join(response.rejection_reasons) if response else \
                'no answer'
            self._explorer.claim_failed(claim.frontier_id)
        else:
            self._counters['claims_accepted'] += 1
        self._send_claim()

    def _publish_diagnostics(self) -> None:
        step = self._last_step
        goal = step.goal if step is not None else None
        claims = self._explorer.teammate_claims()
        if goal is None:
            level = DiagnosticStatus.OK
            message = f'no goal ({step.reason})' if step is not None else 'starting'
        else:
            level, message = DiagnosticStatus.OK, f'exploring {goal.label}'
        if self._counters['claims_rejected']:
            level = DiagnosticStatus.WARN
            message += f"; {self._counters['claims_rejected']} claims rejected"
        irm = self._replica.irm
        values: dict[str, object] = {
            'goal': goal.label if goal else '',
            'goal_cost_m': round(goal.cost_m, 2) if goal else '',
            'reason': step.reason if step else '',
            'teammate_claims': ', '.join(f'{f}:{r}' for f, r in sorted(claims.items())) or '-',
            'irm_version': irm.version, 'irm_nodes': len(irm.nodes()),
            'last_claim_rejection': self._last_rejection,
            **self._counters, **self._explorer.counters,
            **{f'replica.{k}': v for k, v in sorted(self._replica.counters.items())},
        }
        self._diag_pub.publish(convert.diagnostics(
            stamp=self.get_clock().now().to_msg(),
            name=f'{self.get_fully_qualified_name()}: explorer',
            hardware_id=self.get_namespace(), level=level, message=message, values=values))


def main(args: Sequence[str] | None = None) -> int:
    """Run the explorer node."""
    return run_node(ExplorerNode, args)
