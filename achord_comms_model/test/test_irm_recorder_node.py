"""
The irm_server's recorder, teammate radios and relay with real rclpy.

A probe plays the robot around the server: poses along a line, its bottleneck SNR, a local
topology with an opening at a junction, the NCDS's drop claims, and deltas from a teammate.
"""

import math

from achord_common import qos
from achord_common.param_spec import ParameterError
from achord_common.testing import fresh_context
from achord_comms_model.convert import ns_to_time
from achord_comms_model.irm_server_node import IrmServerNode
from achord_msgs.msg import (BottleneckSnr, BottleneckSnrArray, DropIntent, IrmDelta, IrmNode,
                             LocalTopology, MeshNodeState)
from achord_msgs.srv import IrmGetGraph, IrmUpdate
from geometry_msgs.msg import Point, PoseStamped
from node_harness import call, namespace, spin_until
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


@pytest.fixture
def context():
    with fresh_context() as ctx:
        yield ctx


class Robot:
    """One irm_server with the recorder on, and a probe in its namespace."""

    def __init__(self, ctx, name, params=()):
        self.namespace = namespace(name)
        args = ['--ros-args', '-r', f'__ns:={self.namespace}']
        for param in ('robot_id:=spot1', 'delta_period_s:=0.1', 'recorder.enabled:=true',
                      'refresh.enabled:=false') + tuple(params):
            args += ['-p', param]
        self.node = IrmServerNode(context=ctx, cli_args=args)
        self.probe = Node('probe', namespace=self.namespace, context=ctx)
        p = self.probe
        self.pose = p.create_publisher(PoseStamped, 'pose', qos.TIME_SENSITIVE)
        self.snr = p.create_publisher(BottleneckSnrArray, 'comms/bottleneck_snr', qos.STATUS)
        self.topology = p.create_publisher(LocalTopology, 'perception/topology', qos.STATUS)
        self.claims = p.create_publisher(DropIntent, 'ncds/drop_claims', qos.MISSION_CRITICAL)
        self.delta_in = p.create_publisher(IrmDelta, 'irm/delta_in', qos.KEY)
        self.deltas, self.mesh = [], []
        p.create_subscription(IrmDelta, 'irm/delta', self.deltas.append, qos.KEY)
        p.create_subscription(MeshNodeState, 'mesh/nodes', self.mesh.append, qos.KEY)
        self.get_graph = p.create_client(IrmGetGraph, 'irm/get_graph')
        self.update = p.create_client(IrmUpdate, 'irm/update')
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(p)

    def wait_for(self, predicate, deadline_s=15.0):
        return spin_until(self.executor, predicate, deadline_s)

    def matched(self):
        return all(pub.get_subscription_count() > 0 for pub in (
            self.pose, self.snr, self.topology, self.claims, self.delta_in))

    def drive_to(self, x, y=0.0, frame='map'):
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.pose.position = Point(x=float(x), y=float(y))
        msg.pose.orientation.w = 1.0
        rec = self.node.recorder
        # Best-effort poses: resend until taken (a real robot sends them continuously).
        assert self.wait_for(lambda: (self.pose.publish(msg), rec.position == (x, y, 0.0))[1],
                             5.0), f'pose {x} not taken'

    def graph(self):
        delta = call(self.executor, self.get_graph, IrmGetGraph.Request(since_version=0)).delta
        return {n.id: n for n in delta.nodes}, {(e.a, e.b): e for e in delta.edges}

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()


@pytest.fixture
def robot(context):
    r = Robot(context, 'recorder')
    assert r.wait_for(r.matched), 'probe publishers never matched the server'
    yield r
    r.close()


def _claim(kind, x, slot=DropIntent.SLOT_NONE, robot='spot1'):
    msg = DropIntent(robot=robot, kind=kind, position=Point(x=float(x)), slot=slot)
    msg.header.frame_id = 'map'
    return msg


def test_poses_snr_topology_and_claims_become_irm_records(robot):
    r, rec = robot, robot.node.recorder
    r.snr.publish(BottleneckSnrArray(robots=[BottleneckSnr(node_id='spot2', snr_db=1.0),
                                             BottleneckSnr(node_id='spot1', snr_db=30.0)]))
    assert r.wait_for(lambda: not math.isnan(rec.current_snr_db()))
    for k in range(13):
        r.drive_to(0.5 * k)
    topology = LocalTopology(robot='spot1', openings=[Point(x=30.4, y=2.2)], at_junction=True,
                             branches=3)
    topology.header.frame_id = 'map'
    r.topology.publish(topology)
    assert r.wait_for(lambda: rec.counters['frontiers_recorded'] == 1)
    for k in range(13, 25):
        r.drive_to(0.5 * k)
    r.claims.publish(_claim(DropIntent.KIND_INTENT, 12.0))
    assert r.wait_for(lambda: rec.counters['intents_recorded'] == 1)
    r.claims.publish(_claim(DropIntent.KIND_DROPPED, 12.5, slot=0))
    assert r.wait_for(lambda: rec.counters['radios_recorded'] == 1)
    nodes, edges = r.graph()
    live = {i: n for i, n in nodes.items() if not n.deleted}
    crumbs = sorted((n.position.x, i) for i, n in live.items()
                    if n.type == IrmNode.TYPE_BREADCRUMB)
    assert crumbs == [(0.0, 'spot1/bc/0'), (5.0, 'spot1/bc/1'), (10.0, 'spot1/bc/2')]
    assert live['spot1/bc/1'].snr_db == 30.0
    assert live['spot1/bc/2'].label == 'junction'
    assert ('spot1/bc/0', 'spot1/bc/1') in edges and ('spot1/bc/1', 'spot1/bc/2') in edges
    assert live['spot1/cp/0'].position.x == 0.0 and live['spot1/cp/0'].comms_class == \
        IrmNode.COMMS_STRONG
    junction = live['spot1/cp/1']
    assert junction.label == 'junction' and junction.position.x == 6.0
    assert ('spot1/bc/1', 'spot1/cp/1') in edges
    frontier = live['frontier/30_2']
    assert frontier.type == IrmNode.TYPE_FRONTIER and frontier.label == ''
    assert ('frontier/30_2', 'spot1/bc/1') in edges
    assert nodes['spot1/intent'].deleted and nodes['spot1/intent'].label == 'spot1'
    radio = live['radio:spot1/radio0']
    assert radio.type == IrmNode.TYPE_DROPPED_RADIO and radio.label == 'spot1/radio0'
    assert {n.origin for n in nodes.values()} == {'spot1'}
    # Our own radio is not announced on mesh/nodes (the NCDS did that).
    r.wait_for(lambda: False, 0.3)
    assert r.mesh == []


def test_withdrawn_intents_and_bad_inputs_are_counted_not_fatal(robot):
    r, rec = robot, robot.node.recorder
    r.drive_to(0.0)
    r.claims.publish(_claim(DropIntent.KIND_INTENT, 3.0))
    assert r.wait_for(lambda: 'spot1/intent' in {n.id for n in r.node.irm.nodes()})
    r.claims.publish(_claim(DropIntent.KIND_WITHDRAWN, 3.0))
    assert r.wait_for(lambda: r.node.irm.record('spot1/intent').deleted)
    r.claims.publish(_claim(DropIntent.KIND_INTENT, 3.0, robot='spot2'))
    r.claims.publish(_claim(9, 3.0))
    bad = PoseStamped()
    bad.header.frame_id = 'odom'
    r.pose.publish(bad)
    assert r.wait_for(lambda: r.node.counters['recorder_rejected_ncds_drop_claims'] == 2 and
                      r.node.counters['recorder_rejected_pose'] >= 1)
    r.drive_to(1.0)  # still running
    assert rec.counters['intents_withdrawn'] == 1


def _teammate_radio(stamp_ns, x, deleted=False):
    return IrmNode(id='radio:spot2/radio1', type=IrmNode.TYPE_DROPPED_RADIO,
                   position=Point(x=float(x)), snr_db=math.nan, label='spot2/radio1',
                   origin='spot2', stamp=ns_to_time(stamp_ns), deleted=deleted)


def test_teammate_radios_go_to_mesh_nodes_once_and_merged_records_are_relayed_once(robot):
    r = robot
    now = r.node.get_clock().now().nanoseconds
    crumb = IrmNode(id='spot2/bc/0', type=IrmNode.TYPE_BREADCRUMB, position=Point(x=40.0),
                    snr_db=12.0, origin='spot2', stamp=ns_to_time(now))
    delta = IrmDelta(origin='spot2', from_version=0, to_version=2,
                     nodes=[crumb, _teammate_radio(now, 50.0)])
    r.delta_in.publish(delta)
    assert r.wait_for(lambda: len(r.mesh) == 1)
    assert r.mesh[0].id == 'spot2/radio1' and r.mesh[0].kind == MeshNodeState.KIND_RADIO
    assert r.mesh[0].position.x == 50.0 and not r.mesh[0].removed
    assert r.wait_for(lambda: r.node.counters['mesh_node_own_announcements'] == 1)
    # Relayed once, as the teammate wrote it (origin, stamp); our echo did not restamp it.

    def relayed_ids():
        # The base node, written by the server itself at start, is not a relayed record.
        return {n.id: n for d in r.deltas for n in d.nodes if n.id != 'base'}
    assert r.wait_for(lambda: len(relayed_ids()) == 2)
    relayed = relayed_ids()
    assert set(relayed) == {'spot2/bc/0', 'radio:spot2/radio1'}
    assert relayed['radio:spot2/radio1'].origin == 'spot2'
    assert r.node.irm.node('radio:spot2/radio1').stamp_ns == now
    # The same delta again (the base relays it too) changes nothing: nothing goes out.
    count = len(r.deltas)
    r.delta_in.publish(delta)
    assert r.wait_for(lambda: r.node.counters['deltas_merged'] == 2)
    r.wait_for(lambda: False, 0.5)
    assert len(r.deltas) == count and len(r.mesh) == 1
    assert r.node.counters['records_unchanged'] == 2
    # Moved, then lost: announced again, then removed.
    r.delta_in.publish(IrmDelta(origin='spot2', nodes=[_teammate_radio(now + 1, 55.0)]))
    assert r.wait_for(lambda: len(r.mesh) == 2 and r.mesh[1].position.x == 55.0)
    r.delta_in.publish(IrmDelta(origin='spot2', nodes=[_teammate_radio(now + 2, 55.0, True)]))
    assert r.wait_for(lambda: len(r.mesh) == 3 and r.mesh[2].removed)
    assert r.wait_for(lambda: r.node.counters['mesh_node_own_announcements'] == 3)
    assert r.node.irm.record('radio:spot2/radio1').origin == 'spot2'


def test_wrong_recorder_parameters_name_the_parameter(context):
    with pytest.raises(ParameterError, match="'recorder.checkpoint_spacing_m'"):
        IrmServerNode(context=context, cli_args=[
            '--ros-args', '-p', 'recorder.checkpoint_spacing_m:=2.0'])
    with pytest.raises(ParameterError, match="'recorder.visit_radius_m'"):
        IrmServerNode(context=context, cli_args=[
            '--ros-args', '-p', 'recorder.visit_radius_m:=0.0'])


def test_a_claim_on_an_explored_frontier_does_not_bring_it_back(robot):
    r = robot
    r.drive_to(0.0)
    topology = LocalTopology(robot='spot1', openings=[Point(x=8.0)])
    r.topology.publish(topology)
    assert r.wait_for(lambda: 'frontier/8_0' in {n.id for n in r.node.irm.nodes()})
    for k in range(1, 13):
        r.drive_to(0.5 * k)
    assert r.node.irm.record('frontier/8_0').deleted
    claim = IrmNode(id='frontier/8_0', type=IrmNode.TYPE_FRONTIER, position=Point(x=8.0),
                    snr_db=math.nan, label='spot2')
    response = call(r.executor, r.update, IrmUpdate.Request(nodes=[claim]))
    assert response.accepted == 0 and 'explored' in response.rejection_reasons[0]
    assert r.node.irm.record('frontier/8_0').deleted
