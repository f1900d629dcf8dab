"""Tunnel worlds load from YAML, refuse bad files clearly, route along tunnels, and fade links."""

import math
import pathlib

from achord_sim.radio_channel import ChannelModel
from achord_sim.tunnel_world import load_world, world_from_dict, WorldFileError
import pytest

WORLDS = pathlib.Path(__file__).resolve().parents[2] / 'config' / 'worlds'

# A T: the main tunnel east to a junction at 40 m, on to 100 m; a 100 m branch north there.
T = {'name': 't', 'base': [0.0, 1.0], 'tunnel_width_m': 4.0, 'start': 'portal',
     'nodes': {'portal': [0, 0], 'j': [40, 0], 'east': [100, 0], 'north': [40, 100]},
     'edges': [['portal', 'j'], ['j', 'east'], ['j', 'north']]}


def _t(**changes):
    doc = {**T, **changes}
    return world_from_dict(doc, source='t.yaml')


def _write(tmp_path, text):
    path = tmp_path / 'w.yaml'
    path.write_text(text)
    return path


@pytest.mark.parametrize('name', ['compact', 'multi_branch'])
def test_shipped_worlds_load_and_are_sized_as_documented(name):
    world = load_world(WORLDS / f'{name}.yaml')
    junctions = [n for n in world.nodes if world.degree(n) >= 3]
    dead_ends = [n for n in world.nodes if world.degree(n) == 1 and n != world.start_node]
    assert world.name == name
    if name == 'compact':
        assert 300 < world.length_m < 400 and len(junctions) == 3 and len(dead_ends) == 4
    else:
        assert 400 < world.length_m < 480 and len(dead_ends) >= 6
        assert len(world.edges) >= len(world.nodes)  # a loop: more tunnels than a tree has


def test_compact_world_forces_relays_beyond_the_bend():
    world = load_world(WORLDS / 'compact.yaml')
    assert world.snr_db(world.base, world.nodes['j1']) > 10.0        # 40 m, line of sight
    assert 0.0 < world.snr_db(world.base, world.nodes['bend']) < 20.0
    assert not world.line_of_sight(world.base, world.nodes['j2'])   # behind the bend
    assert world.snr_db(world.base, world.nodes['j2']) < 0.0
    assert world.snr_db(world.nodes['j1'], world.nodes['a1']) > 0.0  # a radio at j1 helps


def test_edges_are_subdivided_at_most_frontier_step_apart():
    world = world_from_dict(T, frontier_step_m=15.0)
    assert world.edges[0].stations_m == pytest.approx((0.0, 13.333333, 26.666667, 40.0))
    assert world.edges[1].stations_m == pytest.approx((0, 15, 30, 45, 60))
    assert len(world.waypoints()) == 4 + 4 + 7  # the junction is counted once
    assert world.start == (0.0, 0.0)


def test_project_snaps_to_the_nearest_tunnel():
    world = _t()
    place = world.project((20.0, 3.0))
    assert (place.edge, place.point, place.along_m, place.offset_m) == (0, (20.0, 0.0), 20.0,
                                                                        3.0)
    assert world.project((45.0, 30.0)).point == (40.0, 30.0)
    assert world.project((200.0, 0.0)).point == (100.0, 0.0)


def test_path_turns_at_the_junction():
    world = _t()
    assert world.path((10.0, 0.0), (40.0, 30.0)) == [(10.0, 0.0), (40.0, 0.0), (40.0, 30.0)]
    assert world.path((70.0, 0.0), (40.0, 20.0)) == [(70.0, 0.0), (40.0, 0.0), (40.0, 20.0)]
    assert world.path((10.0, 0.0), (30.0, 0.0)) == [(10.0, 0.0), (30.0, 0.0)]
    assert world.path((30.0, 0.0), (10.0, 0.5)) == [(30.0, 0.0), (10.0, 0.0)]
    assert world.path((5.0, 0.0), (5.0, 0.0)) == [(5.0, 0.0)]


def test_path_takes_the_shorter_way_round_a_loop():
    world = world_from_dict({
        'base': [0, 0], 'tunnel_width_m': 2.0, 'start': 'a',
        'nodes': {'a': [0, 0], 'b': [10, 0], 'c': [10, 10], 'd': [0, 10]},
        'edges': [['a', 'b'], ['b', 'c'], ['c', 'd'], ['d', 'a']]})
    assert world.path((2.0, 0.0), (0.0, 8.0)) == [(2.0, 0.0), (0.0, 0.0), (0.0, 8.0)]
    assert world.path((8.0, 0.0), (10.0, 8.0)) == [(8.0, 0.0), (10.0, 0.0), (10.0, 8.0)]


def test_snr_is_path_loss_in_line_of_sight_and_penalised_through_rock():
    channel = ChannelModel()
    world = _t()
    los = world.snr_db((0.0, 0.0), (30.0, 0.0))
    assert los == pytest.approx(channel.snr_db(30.0))
    assert world.snr_db((0.0, 0.0), (96.46, 0.0)) == pytest.approx(0.0, abs=0.01)
    # Around the corner: 40 m east then 30 m north, 50 m in a straight line through rock.
    assert not world.line_of_sight((0.0, 0.0), (40.0, 30.0))
    assert world.snr_db((0.0, 0.0), (40.0, 30.0)) == pytest.approx(channel.snr_db(50.0) - 30.0)
    # Just inside the corner still sees a little way up the branch (4 m wide tunnels).
    assert world.line_of_sight((38.5, 0.0), (40.0, 10.0))
    penalised = world_from_dict(T, nlos_penalty_db=10.0)
    assert penalised.snr_db((0.0, 0.0), (40.0, 30.0)) == pytest.approx(
        channel.snr_db(50.0) - 10.0)
    assert world.snr_db((40.0, 30.0), (0.0, 0.0)) == world.snr_db((0.0, 0.0), (40.0, 30.0))
    # Beyond the line-of-sight range there is no link anyway: path loss alone, no LOS test.
    assert world.snr_db((0.0, 0.0), (40.0, 100.0)) == pytest.approx(
        channel.snr_db(math.hypot(40.0, 100.0)))


@pytest.mark.parametrize('changes, message', [
    ({'edges': [['portal', 'j'], ['j', 'nowhere']]},
     "edges[1] [j, nowhere]: unknown node 'nowhere'"),
    ({'edges': [['portal', 'j'], ['j', 'portal']]}, 'edges[1] [j, portal]: duplicate edge'),
    ({'nodes': {**T['nodes'], 'twin': [40, 0]}, 'edges': T['edges'] + [['j', 'twin']]},
     'edges[3] [j, twin]: zero-length edge'),
    ({'edges': [['portal', 'j'], ['j', 'east']]}, 'disconnected: east, j, portal | north'),
    ({'start': 'gate'}, "start: unknown node 'gate'"),
    ({'base': [0, 10]}, 'base [0.0, 10.0] is outside the tunnels'),
    ({'base': [0, 'x']}, "base = [0, 'x'] must be [x, y]"),
    ({'tunnel_width_m': 0}, 'tunnel_width_m = 0.0 must be > 0'),
    ({'edges': [['portal']]}, "edges[0] = ['portal'] must be [a, b]"),
    ({'tunnels': []}, "unknown key 'tunnels'"),
])
def test_bad_worlds_are_refused_naming_the_file_and_entry(changes, message):
    with pytest.raises(WorldFileError) as caught:
        _t(**changes)
    assert str(caught.value).startswith('t.yaml: ')
    assert message in str(caught.value)


def test_missing_keys_unreadable_files_bad_yaml_and_duplicate_nodes(tmp_path):
    with pytest.raises(WorldFileError, match="w.yaml: missing 'edges'"):
        load_world(_write(tmp_path, 'base: [0, 0]\ntunnel_width_m: 2\nnodes: {}\nstart: a\n'))
    with pytest.raises(WorldFileError, match='nope.yaml: cannot read'):
        load_world(tmp_path / 'nope.yaml')
    with pytest.raises(WorldFileError, match='w.yaml: not valid YAML'):
        load_world(_write(tmp_path, 'nodes: [unclosed\n'))
    text = ('base: [0, 0]\ntunnel_width_m: 2\nstart: a\nedges: [[a, b]]\n'
            'nodes:\n  a: [0, 0]\n  b: [5, 0]\n  a: [1, 1]\n')
    with pytest.raises(WorldFileError, match="w.yaml: not valid YAML.*duplicate key 'a'"):
        load_world(_write(tmp_path, text))


def test_a_file_round_trip(tmp_path):
    path = _write(tmp_path, 'name: line\nbase: [0, 0]\ntunnel_width_m: 3\nstart: a\n'
                            'nodes: {a: [0, 0], b: [25, 0]}\nedges: [[a, b]]\n')
    world = load_world(path, frontier_step_m=10.0)
    assert world.name == 'line' and math.isclose(world.length_m, 25.0)
    assert len(world.edges[0].stations_m) == 4
