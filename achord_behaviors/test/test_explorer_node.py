"""The explorer node with a real irm_server: it claims a frontier and proposes it."""

import math

from achord_behaviors.explorer_node import ExplorerNode
from achord_common.qos import GOAL_PROPOSALS as PROPOSALS, STATUS, TIME_SENSITIVE
from achord_common.testing import fresh_context, spin_until
from achord_comms_model.irm import IrmNodeType
from achord_comms_model.irm_server_node import IrmServerNode
from achord_msgs.msg import GoalProposal, IrmEdge, IrmNode
from achord_msgs.srv import IrmUpdate
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point, PoseStamped
from node_testing import namespace, pose_msg, publish_until
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

ME = 'spot2'


@pytest.fixture
def context():
    with fresh_context() as ctx:
        yield ctx


def node(node_id, node_type, x, y, label=''):
    return IrmNode(id=node_id, type=int(node_type), position=Point(x=float(x), y=float(y)),
                   snr_db=math.nan, label=label)


def edge(a, b):
    return IrmEdge(a=a, b=b, cost_m=-1.0, traversable=True)


# A T junction: north frontier 14 m from the junction, south one 15 m.
T_NODES = [node('base', IrmNodeType.BASE, 0, 0), node('bc/j', IrmNodeType.BREADCRUMB, 20, 0),
           node('bc/n', IrmNodeType.BREADCRUMB, 20, 10),
           node('bc/s', IrmNodeType.BREADCRUMB, 20, -10),
           node('frontier/20_14', IrmNodeType.FRONTIER, 20, 14),
           node('frontier/20_-15', IrmNodeType.FRONTIER, 20, -15)]
T_EDGES = [edge('base', 'bc/j'), edge('bc/j', 'bc/n'), edge('bc/j', 'bc/s'),
           edge('bc/n', 'frontier/20_14'), edge('bc/s', 'frontier/20_-15')]


class Harness:
    def __init__(self, ctx, name, params=()):
        self.namespace = namespace(f'exp_{name}')
        ns = ['--ros-args', '-r', f'__ns:={self.namespace}']
        self.server = IrmServerNode(context=ctx, cli_args=ns + [
            '-p', f'robot_id:={ME}', '-p', 'delta_period_s:=0.1'])
        args = list(ns)
        for param in (f'robot_id:={ME}', 'period_s:=0.1') + tuple(params):
            args += ['-p', param]
        self.node = ExplorerNode(context=ctx, cli_args=args)
        self.probe = Node('probe', namespace=self.namespace, context=ctx)
        self.proposals, self.diagnostics = [], []
        self.probe.create_subscription(GoalProposal, 'goals/proposals', self.proposals.append,
                                       PROPOSALS)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, STATUS)
        self.pose_pub = self.probe.create_publisher(PoseStamped, 'pose', TIME_SENSITIVE)
        self.update = self.probe.create_client(IrmUpdate, 'irm/update')
        self.executor = SingleThreadedExecutor(context=ctx)
        for n in (self.server, self.node, self.probe):
            self.executor.add_node(n)

    def _on_diag(self, msg):
        self.diagnostics.extend(s for s in msg.status if s.hardware_id == self.namespace
                                and s.name.endswith('explorer'))

    def write(self, nodes, edges=()):
        assert spin_until(self.executor, self.update.service_is_ready)
        future = self.update.call_async(IrmUpdate.Request(nodes=nodes, edges=list(edges)))
        assert spin_until(self.executor, future.done)
        assert future.result().rejected == 0, future.result().rejection_reasons

    def proposes(self, label):
        return lambda: bool(self.proposals) and self.proposals[-1].label == label

    def close(self):
        self.executor.shutdown()
        for n in (self.node, self.server, self.probe):
            n.destroy_node()


def test_claims_the_nearest_frontier_through_the_irm_server_and_proposes_it(context):
    harness = Harness(context, 'claim')
    try:
        harness.write(T_NODES, T_EDGES)
        assert publish_until(harness.executor,
                             lambda: harness.pose_pub.publish(pose_msg(20.0, 0.0)),
                             harness.proposes('frontier/20_14'))
        last = harness.proposals[-1]
        assert (last.source, last.active, last.header.frame_id) == (
            GoalProposal.SOURCE_EXPLORATION, True, 'map')
        assert (last.pose.position.x, last.pose.position.y) == (20.0, 14.0)
        # The claim reached the server's IRM: the frontier's label is our robot id.
        assert spin_until(harness.executor,
                          lambda: harness.server.irm.node('frontier/20_14').label == ME)
        # Proposed again every period.
        count = len(harness.proposals)
        assert spin_until(harness.executor, lambda: len(harness.proposals) >= count + 2)
    finally:
        harness.close()


def test_yields_to_a_smaller_robot_id_and_goes_to_the_base_when_all_is_explored(context):
    harness = Harness(context, 'yield', ['base_position:=[1.0, 2.0]'])
    try:
        harness.write(T_NODES, T_EDGES)

        def pose():
            harness.pose_pub.publish(pose_msg(20.0, 0.0))
        assert publish_until(harness.executor, pose, harness.proposes('frontier/20_14'))
        assert spin_until(harness.executor,
                          lambda: harness.server.irm.node('frontier/20_14').label == ME)
        # spot1 claimed the same frontier at the same time (its delta merged in the server).
        harness.write([node('frontier/20_14', IrmNodeType.FRONTIER, 20, 14, label='spot1')])
        assert publish_until(harness.executor, pose, harness.proposes('frontier/20_-15'))
        # Both frontiers visited: nothing left; once it stands where its goal was, the base.
        harness.write([IrmNode(id='frontier/20_14', deleted=True),
                       IrmNode(id='frontier/20_-15', deleted=True)])

        def at_the_last_goal():
            harness.pose_pub.publish(pose_msg(20.0, -15.0))
        assert publish_until(harness.executor, at_the_last_goal, harness.proposes('explored'))
        assert (harness.proposals[-1].pose.position.x,
                harness.proposals[-1].pose.position.y) == (1.0, 2.0)
        assert spin_until(harness.executor, lambda: any(
            kv.key == 'yielded_tie' and kv.value == '1'
            for s in harness.diagnostics[-1:] for kv in s.values))
    finally:
        harness.close()


def test_a_pose_in_another_frame_is_rejected_and_counted(context):
    # Poses are map-frame positions: one in 'odom' was used as if it were one.
    harness = Harness(context, 'odom')
    try:
        harness.write(T_NODES, T_EDGES)
        odom = pose_msg(20.0, 0.0)
        odom.header.frame_id = 'odom'

        def values():
            return {kv.key: kv.value for kv in harness.diagnostics[-1].values} \
                if harness.diagnostics else {}
        assert publish_until(harness.executor, lambda: harness.pose_pub.publish(odom),
                             lambda: int(values().get('rejected_pose', 0)) > 0)
        assert values()['pose_samples'] == '0'
        assert not harness.proposals
    finally:
        harness.close()
