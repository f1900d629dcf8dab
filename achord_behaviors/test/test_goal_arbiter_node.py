"""The goal_arbiter node, real rclpy: proposals in, one goal out, diagnostics say why."""

import math

from achord_behaviors.goal_arbiter_node import GoalArbiterNode, main
from achord_common.qos import GOAL_PROPOSALS as PROPOSALS, STATUS
from achord_common.testing import fresh_context, spin_until
from achord_msgs.msg import GoalProposal
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from node_testing import namespace, pose_msg, publish_until
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

EXPLORE, RETURN = GoalProposal.SOURCE_EXPLORATION, GoalProposal.SOURCE_RETURN_TO_COMMS


@pytest.fixture
def context():
    with fresh_context() as ctx:
        yield ctx


def proposal(source, x, y, label, active=True, frame_id='map'):
    msg = GoalProposal(source=source, active=active, label=label,
                       pose=pose_msg(x, y).pose)
    msg.header.frame_id = frame_id
    # A proposer far in the past by its own clock: ages are measured on receipt.
    msg.header.stamp.sec = 5
    return msg


class Harness:
    def __init__(self, ctx, name, params=()):
        self.namespace = namespace(f'arb_{name}')
        args = ['--ros-args', '-r', f'__ns:={self.namespace}']
        for param in ('republish_period_s:=0.1',) + tuple(params):
            args += ['-p', param]
        self.node = GoalArbiterNode(context=ctx, cli_args=args)
        self.probe = Node('probe', namespace=self.namespace, context=ctx)
        self.goals, self.diagnostics = [], []
        self.probe.create_subscription(PoseStamped, 'goal', self.goals.append, STATUS)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, STATUS)
        self.pub = self.probe.create_publisher(GoalProposal, 'goals/proposals', PROPOSALS)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)

    def _on_diag(self, msg):
        self.diagnostics.extend(s for s in msg.status if s.hardware_id == self.namespace)

    def goal_at(self, x, y):
        return bool(self.goals) and (self.goals[-1].pose.position.x,
                                     self.goals[-1].pose.position.y) == (x, y)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()


def test_return_to_comms_beats_exploration_and_a_withdrawal_falls_back(context):
    harness = Harness(context, 'rtc')
    try:
        explore = proposal(EXPLORE, 20.0, 14.0, 'frontier/20_14')
        assert publish_until(harness.executor, lambda: harness.pub.publish(explore),
                             lambda: harness.goal_at(20.0, 14.0))
        assert harness.goals[-1].header.frame_id == 'map'
        back = proposal(RETURN, 120.0, 0.0, 'far')

        def both():
            harness.pub.publish(explore)
            harness.pub.publish(back)
        assert publish_until(harness.executor, both, lambda: harness.goal_at(120.0, 0.0))
        assert spin_until(harness.executor, lambda: any(
            s.message.startswith('return_to_comms wins (far)') for s in harness.diagnostics))
        status = [s for s in harness.diagnostics
                  if s.message.startswith('return_to_comms wins')][-1]
        values = {kv.key: kv.value for kv in status.values}
        assert values['chosen_source'] == 'return_to_comms'
        assert values['suppressed'].startswith('exploration(frontier/20_14, ')

        def withdraw():
            harness.pub.publish(explore)
            harness.pub.publish(proposal(RETURN, 0.0, 0.0, '', active=False))
        assert publish_until(harness.executor, withdraw, lambda: harness.goal_at(20.0, 14.0))
    finally:
        harness.close()


def test_goal_is_republished_and_stale_proposals_publish_nothing(context):
    harness = Harness(context, 'stale', ['max_age_s:=0.5'])
    try:
        explore = proposal(EXPLORE, 3.0, 4.0, 'frontier/3_4', frame_id='')
        assert publish_until(harness.executor, lambda: harness.pub.publish(explore),
                             lambda: harness.goal_at(3.0, 4.0))
        # No frame in the proposal: the frame_id parameter.
        assert harness.goals[-1].header.frame_id == 'map'
        count = len(harness.goals)
        assert spin_until(harness.executor, lambda: len(harness.goals) >= count + 2, 2.0)
        # The proposer stopped: once its proposal is 0.5 s old (received), nothing more.
        assert spin_until(harness.executor, lambda: any(
            s.message.startswith('every proposal is stale') for s in harness.diagnostics))
        # Three more arbitration ticks (each ends with its diagnostics): no goal from any.
        count, ticks = len(harness.goals), len(harness.diagnostics)
        assert spin_until(harness.executor, lambda: len(harness.diagnostics) >= ticks + 3)
        assert len(harness.goals) == count
        stale = [s for s in harness.diagnostics if s.message.startswith('every')][-1]
        assert {kv.key: kv.value for kv in stale.values}['stale'].startswith(
            'exploration(frontier/3_4, ')
    finally:
        harness.close()


def _finite(goal):
    p, q = goal.pose.position, goal.pose.orientation
    return all(math.isfinite(v) for v in (p.x, p.y, p.z, q.x, q.y, q.z, q.w))


@pytest.mark.parametrize('field', ['position.z', 'orientation.w'])
def test_a_proposal_with_a_non_finite_pose_is_rejected_not_sent_to_navigation(context, field):
    # Only x and y were checked: a NaN z or orientation won and went out on `goal`.
    harness = Harness(context, f'nan_{field.replace(".", "_")}')
    try:
        explore = proposal(EXPLORE, 3.0, 4.0, 'frontier/3_4')
        bad = proposal(RETURN, 5.0, 6.0, 'broken')
        part, name = field.split('.')
        setattr(getattr(bad.pose, part), name, math.nan)

        def rejected():
            return any(kv.key == 'rejected_proposals' and int(kv.value) > 0
                       for s in harness.diagnostics for kv in s.values)

        def both():
            harness.pub.publish(explore)
            harness.pub.publish(bad)
        assert publish_until(harness.executor, both,
                             lambda: rejected() and harness.goal_at(3.0, 4.0))
        assert all(_finite(goal) for goal in harness.goals)
    finally:
        harness.close()


def test_nothing_proposed_publishes_no_goal(context):
    harness = Harness(context, 'none')
    try:
        assert spin_until(harness.executor, lambda: any(
            s.message == 'no goal proposed' for s in harness.diagnostics))
        assert harness.goals == []
    finally:
        harness.close()


def test_entry_point_exits_2_on_a_bad_priority(capsys):
    code = main(['goal_arbiter', '--ros-args', '-r', '__ns:=/spot1',
                 '-p', 'priority:=[exploration]'])
    assert code == 2
    assert "parameter 'priority' = ['exploration']" in capsys.readouterr().err
