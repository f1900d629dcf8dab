"""The irm_server node with real rclpy: services, deltas between two servers, markers, refresh."""

import math

from achord_common import qos
from achord_common.param_spec import ParameterError
from achord_common.testing import fresh_context
from achord_comms_model.comms_model_node import CommsModelNode
from achord_comms_model.convert import marker_namespace, ns_to_time
from achord_comms_model.irm import IrmNodeType
from achord_comms_model.irm_server_node import IrmServerNode
from achord_msgs.msg import IrmDelta, IrmEdge, IrmNode, MeshNodeState
from achord_msgs.srv import IrmGetGraph, IrmNearestCheckpoint, IrmUpdate
from geometry_msgs.msg import Point
from node_harness import call, namespace, spin_until
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from visualization_msgs.msg import Marker, MarkerArray


@pytest.fixture
def context():
    with fresh_context() as ctx:
        yield ctx


def _node(node_id, node_type, x, y=0.0, snr=math.nan, **extra):
    return IrmNode(id=node_id, type=int(node_type), position=Point(x=float(x), y=float(y)),
                   snr_db=snr, **extra)


def _edge(a, b, cost=-1.0, **extra):
    return IrmEdge(a=a, b=b, cost_m=cost, traversable=True, **extra)


CORRIDOR = (
    [_node('base', IrmNodeType.BASE, 0), _node('b1', IrmNodeType.BREADCRUMB, 10),
     _node('c1', IrmNodeType.COMMS_CHECKPOINT, 20, snr=25.0),
     _node('b2', IrmNodeType.BREADCRUMB, 30),
     _node('c2', IrmNodeType.COMMS_CHECKPOINT, 50, snr=10.0)],
    [_edge('base', 'b1'), _edge('b1', 'c1'), _edge('c1', 'b2'), _edge('b2', 'c2')])


class Harness:
    def __init__(self, ctx, name, params=(), remaps=(), robot='spot1'):
        self.namespace = namespace(name)
        args = ['--ros-args', '-r', f'__ns:={self.namespace}']
        for remap in remaps:
            args += ['-r', remap]
        for param in (f'robot_id:={robot}', 'delta_period_s:=0.1',
                      'markers_period_s:=0.1') + tuple(params):
            args += ['-p', param]
        self.node = IrmServerNode(context=ctx, cli_args=args)
        self.probe = Node('probe', namespace=self.namespace, context=ctx)
        self.deltas, self.markers = [], []
        self.probe.create_subscription(IrmDelta, 'irm/delta', self.deltas.append, qos.KEY)
        self.probe.create_subscription(MarkerArray, 'irm/markers', self.markers.append,
                                       qos.STATUS)
        self.delta_in = self.probe.create_publisher(IrmDelta, 'irm/delta_in', qos.KEY)
        self.update = self.probe.create_client(IrmUpdate, 'irm/update')
        self.get_graph = self.probe.create_client(IrmGetGraph, 'irm/get_graph')
        self.nearest = self.probe.create_client(IrmNearestCheckpoint, 'irm/nearest_checkpoint')
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)

    def call(self, client, request):
        return call(self.executor, client, request)

    def wait_for(self, predicate, deadline_s=15.0):
        return spin_until(self.executor, predicate, deadline_s)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()


def test_update_query_and_get_graph_through_the_services(context):
    h = Harness(context, 'services')
    try:
        nodes, edges = CORRIDOR
        bad = [_node('x', 42, 0), _node('y', IrmNodeType.FRONTIER, math.inf)]
        bad_edge = _edge('b1', 'b2', -7.0, origin='z', stamp=ns_to_time(1))
        response = h.call(h.update, IrmUpdate.Request(nodes=nodes + bad, edges=edges + [bad_edge]))
        # The server wrote the base from base.position_m at start: the same base is no change.
        assert response.accepted == 8
        assert response.rejected == 3
        assert any('UnknownNodeTypeError' in r for r in response.rejection_reasons)
        assert any('InvalidPositionError' in r for r in response.rejection_reasons)
        found = h.call(h.nearest, IrmNearestCheckpoint.Request(position=Point(x=52.0, y=1.0)))
        assert found.found
        assert found.checkpoint.id == 'c1'
        assert found.checkpoint.comms_class == IrmNode.COMMS_STRONG
        assert list(found.path) == ['c2', 'b2', 'c1']
        assert found.distance_m == pytest.approx(math.hypot(2, 1) + 30.0)
        closer = h.call(h.nearest, IrmNearestCheckpoint.Request(from_node='c1',
                                                                closer_to_base=True))
        assert closer.found and closer.checkpoint.id == 'base'
        refused = h.call(h.nearest, IrmNearestCheckpoint.Request(closer_to_base=True))
        assert not refused.found and 'from_node' in refused.message
        graph = h.call(h.get_graph, IrmGetGraph.Request(since_version=0)).delta
        assert len(graph.nodes) == 5 and len(graph.edges) == 4
        assert {n.origin for n in graph.nodes} == {'spot1'}
        version = graph.to_version
        h.call(h.update, IrmUpdate.Request(nodes=[_node('f1', IrmNodeType.FRONTIER, 60)]))
        later = h.call(h.get_graph, IrmGetGraph.Request(since_version=version)).delta
        assert [n.id for n in later.nodes] == ['f1']
    finally:
        h.close()


def test_an_update_edge_to_a_missing_node_is_refused_with_or_without_a_cost(context):
    h = Harness(context, 'ghost_edges')
    try:
        h.call(h.update, IrmUpdate.Request(nodes=[_node('b1', IrmNodeType.BREADCRUMB, 10)]))
        response = h.call(h.update, IrmUpdate.Request(
            edges=[_edge('b1', 'ghost'), _edge('b1', 'ghost', 5.0)]))
        assert (response.accepted, response.rejected) == (0, 2), response
        reasons = list(response.rejection_reasons)
        assert all("'b1'-'ghost'" in r and 'UnknownNodeError' in r for r in reasons), reasons
        assert h.node.counters['update_rejected'] == 2
        graph = h.call(h.get_graph, IrmGetGraph.Request(since_version=0)).delta
        assert list(graph.edges) == []
    finally:
        h.close()


def test_deltas_flow_from_one_server_to_another_and_merge(context):
    a = Harness(context, 'robot_a', robot='spot1', params=('delta_max_records:=3',))
    b = Harness(context, 'robot_b', robot='spot2',
                remaps=[f'irm/delta_in:={namespace("robot_a")}/irm/delta'])
    b.executor.remove_node(b.node)
    a.executor.add_node(b.node)
    a.executor.add_node(b.probe)
    try:
        nodes, edges = CORRIDOR
        a.call(a.update, IrmUpdate.Request(nodes=nodes, edges=edges))
        assert a.wait_for(lambda: len(b.node.irm.nodes()) == 5 and len(b.node.irm.edges()) == 4)
        # The 9 records leave in deltas of at most delta_max_records (3) each; a later
        # delta (a checkpoint refresh) may follow, so count records, not messages.
        assert a.wait_for(lambda: sum(len(d.nodes) + len(d.edges) for d in a.deltas) >= 9)
        assert {d.origin for d in a.deltas} == {'spot1'}
        assert max(len(d.nodes) + len(d.edges) for d in a.deltas) == 3
        # b deletes c1; a does not hear b, so a keeps it; b's own answer changes.
        b_found = a.call(b.nearest, IrmNearestCheckpoint.Request(from_node='c2'))
        assert b_found.checkpoint.id == 'c1'
        a.call(b.update, IrmUpdate.Request(nodes=[_node('c1', IrmNodeType.COMMS_CHECKPOINT, 20,
                                                        deleted=True)]))
        assert not a.call(b.nearest, IrmNearestCheckpoint.Request(from_node='c2')).found
        assert 'c1' in {n.id for n in a.node.irm.nodes()}
    finally:
        b.close()
        a.close()


def test_received_deltas_with_skewed_or_bad_records_are_counted(context):
    h = Harness(context, 'skew')
    try:
        now_ns = h.node.get_clock().now().nanoseconds
        future = ns_to_time(now_ns + 3600 * 10**9)
        ok = ns_to_time(now_ns)
        delta = IrmDelta(origin='spot9', from_version=0, to_version=3, nodes=[
            _node('f1', IrmNodeType.FRONTIER, 1, origin='spot9', stamp=ok),
            _node('f2', IrmNodeType.FRONTIER, 2, origin='spot9', stamp=future),
            _node('f3', 99, 3, origin='spot9', stamp=ok)],
            edges=[_edge('f1', 'f2', -5.0, origin='spot9', stamp=ok)])
        h.delta_in.publish(delta)
        assert h.wait_for(lambda: h.node.counters['deltas_merged'] == 1)
        assert {n.id for n in h.node.irm.nodes()} == {'base', 'f1'}  # base: written at start
        assert h.node.counters['delta_rejected_future_stamp'] == 1
        assert h.node.counters['delta_rejected_UnknownNodeTypeError'] == 1
        assert h.node.counters['delta_rejected_InvalidDistanceError'] == 1
    finally:
        h.close()


def test_received_records_without_an_origin_are_counted_and_dropped(context):
    h = Harness(context, 'no_origin')
    try:
        ok = ns_to_time(h.node.get_clock().now().nanoseconds)
        delta = IrmDelta(origin='spot9', from_version=0, to_version=3, nodes=[
            _node('f1', IrmNodeType.FRONTIER, 1, origin='spot9', stamp=ok),
            _node('f2', IrmNodeType.FRONTIER, 2, origin='', stamp=ok)],
            edges=[_edge('base', 'f1', 1.0, origin='spot9', stamp=ok),
                   _edge('f1', 'f2', 1.0, origin='', stamp=ok)])
        h.delta_in.publish(delta)
        assert h.wait_for(lambda: h.node.counters['deltas_merged'] == 1)
        assert {n.id for n in h.node.irm.nodes()} == {'base', 'f1'}
        assert set(h.node.irm.neighbours('f1')) == {'base'}
        assert h.node.counters['delta_rejected_MissingOriginError'] == 2
    finally:
        h.close()


def test_markers_keep_their_namespace_and_id_and_deleted_nodes_are_removed(context):
    h = Harness(context, 'markers')
    try:
        nodes, edges = CORRIDOR
        h.call(h.update, IrmUpdate.Request(nodes=nodes, edges=edges))
        assert h.wait_for(lambda: h.markers and len(h.markers[-1].markers) >= 7)
        first = {(m.ns, m.id) for m in h.markers[-1].markers if m.action == Marker.ADD}
        assert (marker_namespace(IrmNodeType.COMMS_CHECKPOINT), 2) in first
        count = len(h.markers)
        h.call(h.update, IrmUpdate.Request(nodes=[_node('f1', IrmNodeType.FRONTIER, 70),
                                                  _node('b2', IrmNodeType.BREADCRUMB, 30,
                                                        deleted=True)]))
        assert h.wait_for(lambda: len(h.markers) > count)
        last = h.markers[-1].markers
        added = {(m.ns, m.id) for m in last if m.action == Marker.ADD}
        deleted = {(m.ns, m.id) for m in last if m.action == Marker.DELETE}
        assert first - {(marker_namespace(IrmNodeType.BREADCRUMB), 3)} <= added
        assert deleted == {(marker_namespace(IrmNodeType.BREADCRUMB), 3)}
        assert (marker_namespace(IrmNodeType.FRONTIER), 5) in added
    finally:
        h.close()


def test_a_dropped_radio_refreshes_checkpoint_snr_from_the_comms_model(context):
    h = Harness(context, 'refresh')
    model = CommsModelNode(context=context, cli_args=[
        '--ros-args', '-r', f'__ns:={h.namespace}', '-p', 'publish_period_s:=0.1',
        '-p', 'map.enabled:=false'])
    h.executor.add_node(model)
    mesh_pub = h.probe.create_publisher(MeshNodeState, 'mesh/nodes', qos.KEY)
    try:
        # 50 m from base: 76 - 38.3 * log10(50) = 10.9 dB, weak.
        h.call(h.update, IrmUpdate.Request(nodes=[
            _node('base', IrmNodeType.BASE, 0),
            _node('c1', IrmNodeType.COMMS_CHECKPOINT, 50, snr=10.9)],
            edges=[_edge('base', 'c1')]))
        assert h.call(h.nearest, IrmNearestCheckpoint.Request(from_node='c1')).checkpoint.id \
            == 'base'
        mesh_pub.publish(MeshNodeState(id='r1', kind=MeshNodeState.KIND_RADIO,
                                       position=Point(x=25.0), tx_power_dbm=math.nan,
                                       noise_dbm=math.nan))
        expected = 76.0 - 38.3 * math.log10(25.0)
        assert h.wait_for(lambda: abs(h.node.irm.node('c1').snr_db - expected) < 1e-6)
        found = h.call(h.nearest, IrmNearestCheckpoint.Request(from_node='c1'))
        assert found.checkpoint.id == 'c1'
        assert found.checkpoint.comms_class == IrmNode.COMMS_STRONG
        radio = h.node.irm.node('radio:r1')
        assert radio.type is IrmNodeType.DROPPED_RADIO and radio.label == 'r1'
        assert radio.position == (25.0, 0.0, 0.0)
        mesh_pub.publish(MeshNodeState(id='r1', kind=MeshNodeState.KIND_RADIO, removed=True))
        assert h.wait_for(lambda: 'radio:r1' not in {n.id for n in h.node.irm.nodes()})
    finally:
        h.executor.remove_node(model)
        model.destroy_node()
        h.close()


def test_wrong_irm_parameters_name_the_parameter(context):
    with pytest.raises(ParameterError, match="'attach_neighbours'"):
        IrmServerNode(context=context, cli_args=['--ros-args', '-p', 'attach_neighbours:=0'])
    with pytest.raises(ParameterError, match="'robot_id'"):
        IrmServerNode(context=context, cli_args=['--ros-args', '-p', 'robot_id:=""'])
    for blank in ('""', "' '"):
        # Markers, deltas and radio announcements in no frame; poses could not be checked.
        with pytest.raises(ParameterError, match="'frame_id' must not be empty"):
            IrmServerNode(context=context, cli_args=['--ros-args', '-p', f'frame_id:={blank}'])
        # The base node is written at start-up under this id.
        with pytest.raises(ParameterError, match="'base.id' must not be empty"):
            IrmServerNode(context=context, cli_args=['--ros-args', '-p', f'base.id:={blank}'])
