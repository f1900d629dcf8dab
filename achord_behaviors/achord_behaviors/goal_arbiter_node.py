"""
goal_arbiter node: one navigation goal out of the behaviours' proposals.

In: goals/proposals (GoalProposal from explorer, return_to_comms, ncds_driver; reliable,
volatile, keep last 10). Out: goal (PoseStamped, STATUS) when the choice changes and every
republish_period_s; nothing chosen, nothing published (the robot keeps its last goal);
/diagnostics: which source won and what was suppressed or stale.

Ages are measured from the LOCAL receipt time, never from the proposer's stamp: the proposer
may run on another clock (sim time, or a clock that jumped).
"""

from __future__ import annotations

from typing import Any, Sequence

from achord_common.entrypoint import run_node
from achord_common.params import declare_all
from achord_common.qos import GOAL_PROPOSALS, overriding_options, STATUS
from achord_msgs.msg import GoalProposal
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from achord_behaviors import convert
from achord_behaviors.config import ARBITER_SPECS, build_arbiter_config
from achord_behaviors.goal_arbitration import Arbitration, Goal, GoalBoard, GoalSource


class GoalArbiterNode(Node):
    """Keeps the newest proposal per source and publishes the winner."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('goal_arbiter', **kwargs)
        self._config = build_arbiter_config(declare_all(self, ARBITER_SPECS),
                                            self.get_namespace())
        self._board = GoalBoard(self._config.arbitration)
        self._proposals: dict[GoalSource, GoalProposal] = {}
        self._rejected = 0
        self._published = 0
        self._last: Arbitration | None = None
        self._goal_pub = self.create_publisher(PoseStamped, 'goal', STATUS,
                                               qos_overriding_options=overriding_options())
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', STATUS)
        self.create_subscription(GoalProposal, 'goals/proposals', self._on_proposal,
                                 GOAL_PROPOSALS)
        self.create_timer(self._config.republish_period_s, self._on_timer)

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_proposal(self, msg: GoalProposal) -> None:
        try:
            if msg.active:
                goal = convert.goal_from_proposal(msg, self._now_s())
                self._board.propose(goal)
                self._proposals[goal.source] = msg
            else:
                source = convert.source_of(msg)
                self._board.withdraw(source)
                self._proposals.pop(source, None)
        except ValueError as error:
            self._rejected += 1
            self.get_logger().warning(f'goal proposal rejected: {error}',
                                      throttle_duration_sec=5.0)
            return
        self._decide(always=False)

    def _on_timer(self) -> None:
        self._decide(always=True)
        self._publish_diagnostics()

    def _decide(self, *, always: bool) -> None:
        decision = self._board.decide(self._now_s())
        self._last = decision.arbitration
        chosen = decision.arbitration.chosen
        if chosen is None:
            return
        if decision.changed:
            self.get_logger().info(f'goal from {chosen.source.value}: {chosen.label} '
                                   f'({chosen.x_m:.1f}, {chosen.y_m:.1f})')
        if decision.changed or always:
            self._published += 1
            self._goal_pub.publish(convert.goal_message(
                self._proposals[chosen.source], stamp=self.get_clock().now().to_msg(),
                default_frame_id=self._config.frame_id))

    def _publish_diagnostics(self) -> None:
        now = self._now_s()
        result = self._last

        def describe(goals: Sequence[Goal]) -> str:
            return ', '.join(f'{g.source.value}({g.label}, {now - g.stamp_s:.1f} s old)'
                             for g in goals) or '-'
        chosen = result.chosen if result is not None else None
        if chosen is None:
            level = DiagnosticStatus.OK
            message = 'no goal proposed' if not self._board.goals() else \
                'every proposal is stale: keeping the last goal'
            if self._board.goals():
                level = DiagnosticStatus.WARN
        else:
            level, message = DiagnosticStatus.OK, (
                f'{chosen.source.value} wins ({chosen.label}): highest priority fresh '
                'proposal')
        values: dict[str, object] = {
            'chosen_source': chosen.source.value if chosen else '',
            'chosen_label': chosen.label if chosen else '',
            'chosen_x_m': round(chosen.x_m, 3) if chosen else '',
            'chosen_y_m': round(chosen.y_m, 3) if chosen else '',
            'suppressed': describe(result.suppressed) if result else '-',
            'stale': describe(result.stale) if result else '-',
            'priority': ','.join(s.value for s in self._config.arbitration.priority),
            'max_age_s': self._config.arbitration.max_age_s,
            'goals_published': self._published,
            'rejected_proposals': self._rejected,
            **self._board.counters,
        }
        self._diag_pub.publish(convert.diagnostics(
            stamp=self.get_clock().now().to_msg(),
            name=f'{self.get_fully_qualified_name()}: goal arbiter',
            hardware_id=self.get_namespace(), level=level, message=message, values=values))


def main(args: Sequence[str] | None = None) -> int:
    """Run the goal_arbiter node."""
    return run_node(GoalArbiterNode, args)
