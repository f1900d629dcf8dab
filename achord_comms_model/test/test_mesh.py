"""Bottleneck SNR to base: widest path on measured-else-predicted links."""

import math

from achord_comms_model.errors import (CommsModelError, InvalidPositionError, UnknownNodeError,
                                       UnknownNodeTypeError)
from achord_comms_model.mesh import (HYPOTHETICAL_ID, Mesh, MeshConfig, MeshNodeKind,
                                     widest_path_tree)
from hypothesis import given, settings, strategies as st
import networkx as nx
import numpy as np
import pytest


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def _far_apart_mesh(clock):
    """Nodes 10 km apart: predictions are hopeless, so measured links decide."""
    mesh = Mesh(now=clock)
    for k, (node_id, kind) in enumerate([('B', 'base'), ('R1', 'radio'), ('R2', 'radio'),
                                         ('X', 'robot')]):
        mesh.set_node(node_id, kind, (10_000.0 * k, 0.0))
    return mesh


def test_design_example_bottleneck_of_x_is_12_db_via_r2():
    clock = Clock()
    mesh = _far_apart_mesh(clock)
    for a, b, snr in [('B', 'R1', 25), ('R1', 'X', 8), ('B', 'R2', 12), ('R2', 'X', 15),
                      ('B', 'X', 3)]:
        mesh.report_link(a, b, snr, clock.t)
    route = mesh.route('X')
    assert route.snr_db == pytest.approx(12.0)
    assert route.path == ('X', 'R2', 'B')
    assert route.link_snr_db == (15.0, 12.0)
    assert route.link_measured == (True, True)


def test_design_example_on_the_bare_matrix():
    w = np.full((4, 4), -np.inf)
    for i, j, snr in [(0, 1, 25), (1, 3, 8), (0, 2, 12), (2, 3, 15), (0, 3, 3)]:
        w[i, j] = w[j, i] = snr
    best, parent = widest_path_tree(w, 0)
    assert best[3] == 12.0 and parent[3] == 2 and parent[2] == 0


def test_stale_measurements_fall_back_to_the_prediction():
    clock = Clock()
    mesh = Mesh(MeshConfig(fresh_for_s=5.0), now=clock)
    mesh.set_node('base', 'base', (0, 0))
    mesh.set_node('spot1', 'robot', (10, 0))
    predicted = mesh.route('spot1').snr_db
    assert predicted == pytest.approx(20 + 90 - 72.3)
    mesh.report_link('spot1', 'base', 5.0, clock.t)
    assert mesh.route('spot1').snr_db == 5.0
    assert mesh.link_snr('base', 'spot1') == (5.0, True)
    clock.t += 5.1
    assert mesh.route('spot1').snr_db == pytest.approx(predicted)
    assert mesh.link_snr('base', 'spot1')[1] is False


def test_a_neighbour_table_that_omits_a_predicted_link_means_no_link():
    # A radio 15 m away around a corner: the model predicts a strong link, the robot's radio
    # does not list it. Its route is then the one it measured, through the weaker radio.
    clock = Clock()
    mesh = Mesh(MeshConfig(fresh_for_s=5.0), now=clock)
    mesh.set_node('base', 'base', (0, 0))
    mesh.set_node('r1', 'radio', (25, 0))
    mesh.set_node('r2', 'radio', (25, -20))
    mesh.set_node('spot1', 'robot', (30, -12))
    assert mesh.route('spot1').snr_db > 20.0  # predicted, through either radio
    mesh.report_link('spot1', 'r1', 3.0, clock.t)
    assert mesh.report_no_link('spot1', {'r1'}, clock.t) == 2  # base and r2
    route = mesh.route('spot1')
    assert route.path == ('spot1', 'r1', 'base') and route.snr_db == 3.0
    assert mesh.link_snr('spot1', 'r2') == (-math.inf, True)
    # The other radios' links are not this robot's to judge: r1-base stays predicted.
    assert mesh.link_snr('r1', 'base')[1] is False
    # Old news: the prediction is back once the table is stale.
    clock.t += 5.1
    assert mesh.link_snr('spot1', 'r2')[1] is False
    with pytest.raises(UnknownNodeError):
        mesh.report_no_link('ghost', set(), clock.t)


def test_robot_moving_away_loses_snr_and_a_radio_between_restores_it():
    mesh = Mesh(now=Clock())
    mesh.set_node('base', 'base', (0, 0))
    seen = []
    for x in (10.0, 40.0, 80.0, 120.0):
        mesh.set_node('spot1', 'robot', (x, 0))
        seen.append(mesh.route('spot1').snr_db)
    assert seen == sorted(seen, reverse=True)
    assert seen[-1] < 0
    version = mesh.infrastructure_version
    mesh.set_node('r1', MeshNodeKind.RADIO, (60, 0))
    assert mesh.infrastructure_version > version
    route = mesh.route('spot1')
    assert route.snr_db > seen[-1] + 10
    assert route.path == ('spot1', 'r1', 'base')


def test_robot_moves_do_not_change_the_infrastructure_version():
    mesh = Mesh(now=Clock())
    mesh.set_node('base', 'base', (0, 0))
    mesh.set_node('spot1', 'robot', (1, 0))
    version = mesh.infrastructure_version
    mesh.set_node('spot1', 'robot', (2, 0))
    assert mesh.infrastructure_version == version


def test_robots_that_do_not_relay_are_never_on_another_route():
    mesh = Mesh(MeshConfig(robots_relay=False), now=Clock())
    mesh.set_node('base', 'base', (0, 0))
    mesh.set_node('near', 'robot', (50, 0))
    mesh.set_node('far', 'robot', (100, 0))
    assert mesh.route('far').path == ('far', 'base')
    relaying = Mesh(now=Clock())
    for node in mesh.nodes():
        relaying.set_node(node.id, node.kind, node.position)
    assert relaying.route('far').path == ('far', 'near', 'base')


def test_hypothetical_position_gets_a_route_through_the_best_relay():
    mesh = Mesh(now=Clock())
    mesh.set_node('base', 'base', (0, 0))
    mesh.set_node('r1', 'radio', (60, 0))
    route = mesh.route_at((110, 0))
    assert route.path == (HYPOTHETICAL_ID, 'r1', 'base')
    assert route.snr_db == pytest.approx(min(route.link_snr_db))
    snr, via = mesh.bottleneck_at([[110, 0], [1, 0]])
    assert snr[0] == pytest.approx(route.snr_db)
    assert snr[1] > snr[0]


def test_no_base_means_no_route():
    mesh = Mesh(now=Clock())
    mesh.set_node('spot1', 'robot', (0, 0))
    route = mesh.route('spot1')
    assert not route.reachable and route.snr_db == -math.inf
    assert mesh.route_at((1, 1)).snr_db == -math.inf


def test_bad_input_is_rejected_with_specific_errors_and_counted():
    clock = Clock()
    mesh = Mesh(now=clock)
    mesh.set_node('base', 'base', (0, 0))
    with pytest.raises(InvalidPositionError):
        mesh.set_node('r1', 'radio', (math.nan, 0))
    with pytest.raises(InvalidPositionError):
        mesh.set_node('r1', 'radio', (math.inf, 0, 0))
    with pytest.raises(UnknownNodeTypeError):
        mesh.set_node('r1', 'satellite', (0, 0))
    with pytest.raises(UnknownNodeTypeError):
        mesh.set_node('r1', 9, (0, 0))
    with pytest.raises(CommsModelError, match='already has base'):
        mesh.set_node('base2', 'base', (0, 0))
    with pytest.raises(UnknownNodeError):
        mesh.report_link('base', 'ghost', 10.0, clock.t)
    with pytest.raises(CommsModelError):
        mesh.set_node('r1', 'radio', (1, 0))
        mesh.report_link('base', 'r1', math.nan, clock.t)
    with pytest.raises(InvalidPositionError):
        mesh.route_at((0, math.nan))
    assert mesh.counters['link_rejected_unknown_node'] == 1
    assert mesh.counters['link_rejected_not_finite'] == 1


def test_removing_a_radio_takes_its_route_away():
    mesh = Mesh(now=Clock())
    mesh.set_node('base', 'base', (0, 0))
    mesh.set_node('r1', 'radio', (60, 0))
    mesh.set_node('spot1', 'robot', (120, 0))
    assert 'r1' in mesh.route('spot1').path
    mesh.remove_node('r1')
    assert mesh.route('spot1').path == ('spot1', 'base')


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 14))
def test_widest_path_matches_networkx_maximum_spanning_tree(seed, n):
    print(f'seed={seed} n={n}')
    rng = np.random.default_rng(seed)
    clock = Clock()
    mesh = Mesh(now=clock)
    mesh.set_node('n0', 'base', (0, 0))
    for k in range(1, n):
        mesh.set_node(f'n{k}', 'radio' if k % 3 else 'robot', tuple(rng.uniform(0, 300, 2)))
    for _ in range(n):
        a, b = rng.choice(n, 2, replace=False)
        mesh.report_link(f'n{a}', f'n{b}', float(rng.uniform(-10, 40)), clock.t)
    graph = mesh.effective_graph()
    tree = nx.maximum_spanning_tree(graph, weight='snr_db')
    for node_id, route in mesh.routes([f'n{k}' for k in range(1, n)]).items():
        path = nx.shortest_path(tree, node_id, 'n0')
        expected = min(graph.edges[a, b]['snr_db'] for a, b in zip(path, path[1:]))
        assert route.snr_db == pytest.approx(expected)
        assert route.snr_db == pytest.approx(min(route.link_snr_db))


def test_moving_nodes_patches_the_matrix_like_a_rebuild():
    rng = np.random.default_rng(5)
    mesh = Mesh(now=Clock())
    mesh.set_node('base', 'base', (0, 0))
    for k in range(20):
        mesh.set_node(f'r{k}', 'radio', tuple(rng.uniform(0, 500, 2)))
    mesh.set_node('spot1', 'robot', (10, 10))
    mesh.routes()
    for k in range(0, 20, 3):
        mesh.set_node(f'r{k}', 'radio', tuple(rng.uniform(0, 500, 2)), tx_power_dbm=23.0)
    patched = mesh.routes(['spot1', 'r1', 'r19'])
    fresh = Mesh(now=Clock())
    for node in mesh.nodes():
        fresh.set_node(node.id, node.kind, node.position, tx_power_dbm=node.tx_power_dbm)
    assert fresh.routes(['spot1', 'r1', 'r19']) == patched
    assert mesh.counters['matrix_row_updates'] > 0
    mesh.set_node('r20', 'radio', (250, 250))
    mesh.set_node('r3', 'radio', (100, 100))
    mesh.remove_node('r5')
    mesh.remove_node('r20')
    fresh = Mesh(now=Clock())
    for node in mesh.nodes():
        fresh.set_node(node.id, node.kind, node.position, tx_power_dbm=node.tx_power_dbm)
    assert fresh.routes(['spot1', 'r1', 'r19']) == mesh.routes(['spot1', 'r1', 'r19'])
    assert mesh.counters['matrix_rebuilds'] == 1
