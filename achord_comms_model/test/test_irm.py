"""The IRM: typed LWW records, merges that converge, deltas, and checkpoint queries."""

import math

from achord_comms_model.comms_class import CommsClass
from achord_comms_model.errors import (CommsModelError, InvalidDistanceError,
                                       InvalidPositionError, UnknownNodeError,
                                       UnknownNodeTypeError)
from achord_comms_model.irm import (Irm, IrmConfig, IrmDelta, IrmEdge, IrmNode, IrmNodeType,
                                    split_delta)
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

S = 1_000_000_000


class Clock:
    def __init__(self, t_s=1000.0):
        self.t_ns = int(t_s * S)

    def __call__(self):
        return self.t_ns

    def advance(self, s=1.0):
        self.t_ns += int(s * S)


def _corridor(clock, origin='base'):
    """Build base - b1 - c1(strong) - b2 - c2(weak) - b3, 10 m apart along x."""
    irm = Irm(origin=origin, now_ns=clock)
    irm.upsert_node('base', 'base', (0, 0))
    irm.upsert_node('b1', IrmNodeType.BREADCRUMB, (10, 0))
    irm.upsert_node('c1', IrmNodeType.COMMS_CHECKPOINT, (20, 0), snr_db=25.0)
    irm.upsert_node('b2', IrmNodeType.BREADCRUMB, (30, 0))
    irm.upsert_node('c2', IrmNodeType.COMMS_CHECKPOINT, (40, 0), snr_db=8.0)
    irm.upsert_node('b3', IrmNodeType.BREADCRUMB, (50, 0))
    for a, b in [('base', 'b1'), ('b1', 'c1'), ('c1', 'b2'), ('b2', 'c2'), ('c2', 'b3')]:
        irm.upsert_edge(a, b)
    return irm


def test_checkpoints_are_classed_strong_weak_none_by_snr():
    irm = _corridor(Clock())
    assert irm.comms_class(irm.node('c1')) is CommsClass.STRONG
    assert irm.comms_class(irm.node('c2')) is CommsClass.WEAK
    irm.upsert_node('c3', 'comms_checkpoint', (0, 5), snr_db=-2.0)
    assert irm.comms_class(irm.node('c3')) is CommsClass.NONE
    irm.upsert_node('c4', 'comms_checkpoint', (0, 6))
    assert irm.comms_class(irm.node('c4')) is CommsClass.NONE


def test_nearest_strong_checkpoint_by_travel_distance_with_path():
    irm = _corridor(Clock())
    found = irm.nearest_strong_checkpoint(position=(52, 1))
    assert found.node.id == 'c1'
    assert found.path == ('b3', 'c2', 'b2', 'c1')
    assert found.distance_m == pytest.approx(math.hypot(2, 1) + 30.0)
    wide = Irm(origin='x', now_ns=Clock(), config=IrmConfig(attach_neighbours=3))
    wide.merge(irm.delta_since(0))
    # Joining at several nearby nodes takes the straight leg to the one that saves travel.
    found = wide.nearest_strong_checkpoint(position=(52, 1))
    assert found.path == ('c2', 'b2', 'c1')
    assert found.distance_m == pytest.approx(math.hypot(12, 1) + 20.0)


def test_travel_distance_not_straight_line_decides():
    clock = Clock()
    irm = _corridor(clock)
    # A strong checkpoint 3 m away through a wall: reachable only by a 200 m detour.
    irm.upsert_node('c9', 'comms_checkpoint', (50, 3), snr_db=30.0)
    irm.upsert_edge('base', 'c9', cost_m=200.0)
    found = irm.nearest_strong_checkpoint(from_node='b3')
    assert found.node.id == 'c1'


def test_blocked_or_deleted_edges_are_not_travelled():
    irm = _corridor(Clock())
    irm.upsert_edge('c1', 'b2', traversable=False)
    found = irm.nearest_strong_checkpoint(from_node='b3')
    assert found is None
    assert irm.counters['query_not_found'] == 1
    irm.upsert_edge('c1', 'b2')
    assert irm.nearest_strong_checkpoint(from_node='b3').node.id == 'c1'
    irm.remove_edge('c1', 'b2')
    assert irm.nearest_strong_checkpoint(from_node='b3') is None


def test_strong_checkpoint_closer_to_base_than_a_given_one():
    irm = _corridor(Clock())
    irm.upsert_node('c5', 'comms_checkpoint', (60, 0), snr_db=30.0)
    irm.upsert_edge('b3', 'c5')
    # From c5 the nearest strong one is itself; closer to base it is c1.
    assert irm.nearest_strong_checkpoint(from_node='c5').node.id == 'c5'
    closer = irm.strong_checkpoint_closer_to_base('c5')
    assert closer.node.id == 'c1' and closer.path[0] == 'c5'
    assert irm.distance_to_base('c1') == pytest.approx(20.0)
    # From c1 only the base is closer.
    assert irm.strong_checkpoint_closer_to_base('c1').node.id == 'base'
    no_base = Irm(origin='x', now_ns=Clock(), config=IrmConfig(base_is_strong=False))
    no_base.merge(irm.delta_since(0))
    assert no_base.strong_checkpoint_closer_to_base('c1') is None


def test_radio_added_refreshes_checkpoint_snr_from_the_model():
    irm = _corridor(Clock())
    version = irm.version
    # The model now predicts 22 dB at x = 40 (a radio was dropped there) and less elsewhere.
    changed = irm.refresh_checkpoints(lambda p: np.where(p[:, 0] > 30, 22.0, 10.0))
    assert changed == 1
    assert irm.node('c2').snr_db == 22.0 and irm.node('c1').snr_db == 25.0
    assert {n.id for n in irm.delta_since(version).nodes} == {'c2'}
    assert irm.nearest_strong_checkpoint(from_node='b3').node.id == 'c2'
    assert irm.refresh_checkpoints(lambda p: np.full(len(p), 22.2)) == 0


def test_delta_since_a_version_holds_only_later_changes():
    clock = Clock()
    irm = _corridor(clock)
    v = irm.version
    clock.advance()
    irm.upsert_node('f1', 'frontier', (70, 0))
    irm.upsert_node('b3', 'breadcrumb', (50, 0))   # unchanged: no write
    delta = irm.delta_since(v)
    assert [n.id for n in delta.nodes] == ['f1'] and delta.edges == ()
    assert (delta.from_version, delta.to_version) == (v, irm.version)
    assert len(irm.delta_since(0).nodes) == 7


def test_tombstones_win_over_older_records_and_travel_in_deltas():
    clock = Clock()
    robot = _corridor(clock, origin='spot1')
    base = Irm(origin='base', now_ns=clock)
    base.merge(robot.delta_since(0))
    old = robot.delta_since(0)
    clock.advance()
    v = robot.version
    robot.remove_node('c1')
    base.merge(robot.delta_since(v))
    base.merge(old)          # a late copy of the old record does not resurrect it
    with pytest.raises(UnknownNodeError):
        base.node('c1')
    # c1 was the only way back: its edges went with it.
    assert base.nearest_strong_checkpoint(from_node='b3') is None
    assert base.neighbours('b1') == {'base': 10.0}


def test_a_split_delta_merges_to_the_same_graph_in_any_order():
    clock = Clock()
    source = _corridor(clock)
    parts = split_delta(source.delta_since(0), 4)
    assert [len(p.nodes) + len(p.edges) for p in parts] == [4, 4, 3]
    target = Irm(origin='x', now_ns=clock)
    for part in reversed(parts):
        target.merge(part)
    assert target.state() == source.state()
    assert target.nearest_strong_checkpoint(from_node='b3').node.id == 'c1'
    assert split_delta(IrmDelta('x', 0, 0), 10) == []


def test_future_stamped_records_are_rejected_and_counted():
    clock = Clock()
    irm = Irm(origin='base', now_ns=clock, config=IrmConfig(max_future_skew_s=5.0))
    ok = IrmNode('f1', IrmNodeType.FRONTIER, (0.0, 0.0, 0.0), clock() + 4 * S, 'spot1')
    skewed = IrmNode('f2', IrmNodeType.FRONTIER, (0.0, 0.0, 0.0), clock() + 60 * S, 'spot2')
    edge = IrmEdge('f1', 'f2', 1.0, clock() + 3600 * S, 'spot2')
    result = irm.merge_records([ok, skewed], [edge])
    assert result.nodes_applied == 1 and result.rejected['future_stamp'] == 2
    assert irm.counters['merge_rejected_future_stamp'] == 2


def test_bad_records_raise_specific_errors():
    clock = Clock()
    irm = _corridor(clock)
    with pytest.raises(UnknownNodeTypeError):
        irm.upsert_node('x', 'wormhole', (0, 0))
    with pytest.raises(UnknownNodeTypeError):
        IrmNodeType.parse(42)
    with pytest.raises(InvalidPositionError):
        irm.upsert_node('x', 'frontier', (math.nan, 0))
    with pytest.raises(InvalidPositionError):
        IrmNode('x', IrmNodeType.FRONTIER, (0.0, math.inf, 0.0), 1, 'a')
    with pytest.raises(InvalidDistanceError):
        irm.upsert_edge('b1', 'b2', cost_m=-3.0)
    with pytest.raises(CommsModelError):
        IrmEdge('a', 'a', 1.0, 1, 'o')
    with pytest.raises(CommsModelError):
        IrmNode('x', IrmNodeType.FRONTIER, (0.0, 0.0, 0.0), -1, 'a')
    with pytest.raises(UnknownNodeError):
        irm.upsert_edge('b1', 'ghost')
    with pytest.raises(CommsModelError, match='exactly one'):
        irm.nearest_strong_checkpoint()
    with pytest.raises(InvalidPositionError):
        irm.nearest_strong_checkpoint(position=(math.nan, 0))


@pytest.mark.parametrize('cost_m', [None, 5.0])
def test_a_local_edge_to_a_missing_or_deleted_node_is_refused_whatever_its_cost(cost_m):
    clock = Clock()
    irm = _corridor(clock)
    irm.remove_node('c2')
    before, edges = irm.version, irm.state()[1]
    for missing in ('ghost', 'c2'):
        with pytest.raises(UnknownNodeError, match=missing):
            irm.upsert_edge('b1', missing, cost_m=cost_m)
    assert irm.version == before and irm.state()[1] == edges


def test_edges_to_nodes_not_heard_yet_start_working_when_the_node_arrives():
    clock = Clock()
    irm = Irm(origin='base', now_ns=clock)
    irm.upsert_node('base', 'base', (0, 0))
    irm.merge_records([], [IrmEdge('base', 'c1', 5.0, clock(), 'spot1')])
    assert irm.neighbours('base') == {}
    irm.merge_records([IrmNode('c1', IrmNodeType.COMMS_CHECKPOINT, (5.0, 0.0, 0.0), clock(),
                               'spot1', 30.0)], [])
    assert irm.neighbours('base') == {'c1': 5.0}


# ----------------------------------------------------------------- merge laws (randomized)
IDS = ['n0', 'n1', 'n2', 'n3', 'n4', 'n5']
ORIGINS = ['base', 'spot1', 'spot2']
stamps = st.integers(0, 8)
node_records = st.builds(
    IrmNode, id=st.sampled_from(IDS), type=st.sampled_from(list(IrmNodeType)),
    position=st.tuples(*[st.sampled_from([0.0, 1.0, 2.5])] * 3), stamp_ns=stamps,
    origin=st.sampled_from(ORIGINS), snr_db=st.sampled_from([math.nan, -3.0, 10.0, 25.0]),
    label=st.sampled_from(['', 'r1']), deleted=st.booleans())
edge_records = st.tuples(
    st.sampled_from(IDS), st.sampled_from(IDS), st.sampled_from([1.0, 7.5]), stamps,
    st.sampled_from(ORIGINS), st.booleans(), st.booleans()).filter(
    lambda t: t[0] != t[1]).map(lambda t: IrmEdge(*t))
graphs = st.tuples(st.lists(node_records, max_size=12), st.lists(edge_records, max_size=12))


def _irm(records, origin='m'):
    irm = Irm(origin=origin, now_ns=lambda: 100)
    irm.merge_records(*records)
    return irm


def _merged(*irms):
    out = Irm(origin='m', now_ns=lambda: 100)
    for irm in irms:
        out.merge(irm.delta_since(0))
    return out


def _view(irm):
    """State plus what the queries see, so equal state implies equal answers."""
    nodes, edges = irm.state()
    adjacency = {k: irm.neighbours(k) for k in nodes if irm.neighbours(k)}
    return (sorted((k, v.order_key()) for k, v in nodes.items()),
            sorted((k, v.order_key()) for k, v in edges.items()), adjacency)


@settings(max_examples=150, deadline=None)
@given(a=graphs, b=graphs)
def test_merge_is_commutative(a, b):
    x, y = _irm(a), _irm(b)
    assert _view(_merged(x, y)) == _view(_merged(y, x))


@settings(max_examples=150, deadline=None)
@given(a=graphs, b=graphs, c=graphs)
def test_merge_is_associative(a, b, c):
    x, y, z = _irm(a), _irm(b), _irm(c)
    assert _view(_merged(_merged(x, y), z)) == _view(_merged(x, _merged(y, z)))


@settings(max_examples=150, deadline=None)
@given(a=graphs, b=graphs)
def test_merge_is_idempotent(a, b):
    x = _merged(_irm(a), _irm(b))
    before = _view(x)
    version = x.version
    result = x.merge(x.delta_since(0))
    assert result.applied == 0 and x.version == version
    assert _view(x) == before


@settings(max_examples=100, deadline=None)
@given(a=graphs, order=st.randoms(use_true_random=False))
def test_any_delivery_order_gives_the_same_graph(a, order):
    nodes, edges = list(a[0]), list(a[1])
    order.shuffle(nodes)
    order.shuffle(edges)
    one_by_one = Irm(origin='m', now_ns=lambda: 100)
    for node in nodes:
        one_by_one.merge_records([node], [])
    for edge in edges:
        one_by_one.merge(IrmDelta('x', 0, 1, (), (edge,)))
    assert _view(one_by_one) == _view(_irm(a))
