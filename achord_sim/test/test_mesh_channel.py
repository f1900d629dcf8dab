import itertools
import math
import random
import time

from achord_sim.mesh_channel import build_snapshot, Hop, SUM_CLIP_DB
from achord_sim.radio_channel import ChannelModel
import pytest

CHANNEL = ChannelModel()


def _table(links, default=-10.0):
    """Return members on distinct points and an SNR function reading a link table by name."""
    names = sorted({name for pair in links for name in pair})
    members = {name: (float(i), 0.0) for i, name in enumerate(names)}
    by_point = {point: name for name, point in members.items()}
    table = {frozenset(pair): snr for pair, snr in links.items()}

    def snr_db(a, b):
        return table.get(frozenset((by_point[a], by_point[b])), default)
    return members, snr_db


def _snapshot(links, **kwargs):
    members, snr_db = _table(links)
    return build_snapshot(members, channel=CHANNEL, snr_db=snr_db, **kwargs)


def test_the_widest_capped_bottleneck_wins():
    mesh = _snapshot({('base', 'robot'): 10.0, ('base', 'r1'): 25.0, ('r1', 'robot'): 30.0})
    assert mesh.route('robot', 'base') == ('robot', 'r1', 'base')
    assert mesh.route('base', 'robot') == ('base', 'r1', 'robot')
    assert mesh.bottleneck_snr_db('robot', 'base') == 25.0  # the real SNR, not the capped one
    assert mesh.next_hop('robot', 'base') == 'r1' and mesh.next_hop('r1', 'base') == 'base'


def test_above_saturation_links_are_equal_so_fewer_hops_win():
    mesh = _snapshot({('base', 'robot'): 22.0, ('base', 'r1'): 40.0, ('r1', 'robot'): 40.0})
    assert mesh.route('robot', 'base') == ('robot', 'base')
    wide = _snapshot({('base', 'robot'): 22.0, ('base', 'r1'): 40.0, ('r1', 'robot'): 40.0},
                     saturation_snr_db=30.0)
    assert wide.route('robot', 'base') == ('robot', 'r1', 'base')


def test_equal_bottlenecks_take_fewest_hops_then_the_larger_sum():
    mesh = _snapshot({('base', 'a'): 15.0, ('a', 'robot'): 15.0, ('base', 'b'): 15.0,
                      ('b', 'c'): 18.0, ('c', 'robot'): 18.0})
    assert mesh.route('robot', 'base') == ('robot', 'a', 'base')
    mesh = _snapshot({('base', 'a'): 15.0, ('a', 'robot'): 16.0, ('base', 'b'): 15.0,
                      ('b', 'robot'): 19.0})
    assert mesh.route('robot', 'base') == ('robot', 'b', 'base')


def test_a_leaf_never_forwards_for_others_but_is_reached_and_sends():
    # spot2 reaches the base only through spot1, which is a mesh client: no route; through
    # a dropped radio it has one. spot1 itself still sends and receives.
    links = {('base', 'spot1'): 25.0, ('spot1', 'spot2'): 25.0, ('base', 'radio'): 12.0,
             ('radio', 'spot3'): 30.0, ('spot1', 'radio'): 30.0}
    relayed = _snapshot(links)
    assert relayed.route('spot2', 'base') == ('spot2', 'spot1', 'base')
    leaves = _snapshot(links, leaves=frozenset({'spot1', 'spot2', 'spot3'}))
    assert leaves.route('spot2', 'base') == ()
    assert leaves.bottleneck_snr_db('spot2', 'base') == -math.inf
    assert leaves.route('spot1', 'base') == ('spot1', 'base')
    assert leaves.route('base', 'spot1') == ('base', 'spot1')
    assert leaves.route('spot3', 'base') == ('spot3', 'radio', 'base')
    assert leaves.route('spot3', 'spot1') == ('spot3', 'radio', 'spot1')
    # Randomized: no route of a leaf mesh passes through a leaf.
    rng = random.Random(7)
    names = ['base'] + [f'r{i}' for i in range(6)] + [f'spot{i}' for i in range(5)]
    for _ in range(20):
        table = {pair: rng.uniform(-5.0, 40.0) for pair in itertools.combinations(names, 2)}
        mesh = _snapshot(table, leaves=frozenset(n for n in names if n.startswith('spot')))
        for a, b in itertools.permutations(names, 2):
            assert not any(hop.startswith('spot') for hop in mesh.route(a, b)[1:-1])


def test_exact_ties_are_deterministic():
    links = {('base', 'b'): 12.0, ('b', 'robot'): 12.0, ('base', 'a'): 12.0, ('a', 'robot'): 12.0}
    routes = {_snapshot(links).route('robot', 'base') for _ in range(5)}
    assert routes == {('robot', 'a', 'base')}


def test_unreachable_members_and_zero_db_links():
    mesh = _snapshot({('base', 'r1'): 12.0, ('robot', 'far'): 0.0, ('r1', 'robot'): -3.0})
    assert mesh.route('robot', 'base') == ()
    assert mesh.next_hop('robot', 'base') is None
    assert mesh.bottleneck_snr_db('robot', 'base') == -math.inf
    assert mesh.hop('robot', 'far') is None  # 0 dB is no link
    assert mesh.neighbours('robot') == {}
    assert mesh.route('base', 'nobody') == () and mesh.hop('nobody', 'base') is None
    assert mesh.neighbours('nobody') == {} and mesh.next_hop('base', 'nobody') is None
    assert mesh.route('base', 'base') == ('base',)
    assert mesh.bottleneck_snr_db('base', 'base') == math.inf


def test_base_radio_radio_robot_chain_by_distance():
    members = {'base': (0.0, 0.0), 'r1/radio0': (80.0, 0.0), 'r1/radio1': (160.0, 0.0),
               'r1': (240.0, 0.0)}

    def snr_db(a, b):
        return CHANNEL.snr_db(math.dist(a, b))
    mesh = build_snapshot(members, channel=CHANNEL, snr_db=snr_db)
    assert mesh.route('r1', 'base') == ('r1', 'r1/radio1', 'r1/radio0', 'base')
    assert mesh.route('base', 'r1') == ('base', 'r1/radio0', 'r1/radio1', 'r1')
    assert mesh.bottleneck_snr_db('r1', 'base') == pytest.approx(CHANNEL.snr_db(80.0))
    snr = CHANNEL.snr_db(80.0)
    assert mesh.hop('r1/radio0', 'r1/radio1') == Hop(
        snr, CHANNEL.loss(snr), CHANNEL.rate_bytes_per_s(snr))
    assert set(mesh.neighbours('r1/radio0')) == {'base', 'r1/radio1'}
    assert mesh.neighbours('r1/radio0')['base'] == mesh.hop('r1/radio0', 'base')
    assert dict(mesh.members) == members
    with pytest.raises(TypeError):
        mesh.members['x'] = (0.0, 0.0)


def test_the_route_changes_when_a_member_moves():
    def snr_db(a, b):
        return CHANNEL.snr_db(math.dist(a, b))
    members = {'base': (0.0, 0.0), 'north': (0.0, 80.0), 'east': (80.0, 0.0),
               'robot': (20.0, 150.0)}
    before = build_snapshot(members, channel=CHANNEL, snr_db=snr_db)
    assert before.route('robot', 'base') == ('robot', 'north', 'base')
    members['robot'] = (150.0, 20.0)
    after = build_snapshot(members, channel=CHANNEL, snr_db=snr_db, previous=before)
    assert after.route('robot', 'base') == ('robot', 'east', 'base')
    assert before.route('robot', 'base') == ('robot', 'north', 'base')  # snapshots never change


def test_previous_snapshot_saves_the_static_pairs():
    calls = []

    def snr_db(a, b):
        calls.append((a, b))
        return CHANNEL.snr_db(math.dist(a, b))
    members = {f'radio{i}': (30.0 * i, 0.0) for i in range(6)}
    members['robot'] = (10.0, 10.0)
    first = build_snapshot(members, channel=CHANNEL, snr_db=snr_db)
    assert len(calls) == 21
    calls.clear()
    members['robot'] = (40.0, 10.0)
    second = build_snapshot(members, channel=CHANNEL, snr_db=snr_db, previous=first)
    assert len(calls) == 6  # only the robot's pairs
    fresh = build_snapshot(members, channel=CHANNEL, snr_db=snr_db)
    for a, b in itertools.permutations(members, 2):
        assert second.hop(a, b) == fresh.hop(a, b)
        assert second.route(a, b) == fresh.route(a, b)


def _rank(snrs, saturation):
    """Return a path's ranking key (larger is better) from its link SNRs."""
    return (min(min(s, saturation) for s in snrs), -len(snrs),
            sum(min(s, SUM_CLIP_DB) for s in snrs))


def _ranks_above(x, y):
    """Return whether ranking key x is better than y (sums compared with a tolerance)."""
    return x[:2] > y[:2] or (x[:2] == y[:2] and x[2] > y[2] + 1e-9)


@pytest.mark.parametrize('seed', range(30))
def test_routes_are_widest_loop_free_and_locally_best(seed):
    rng = random.Random(seed)
    names = [f'm{i}' for i in range(rng.randint(2, 8))]
    links = {}
    for a, b in itertools.combinations(names, 2):
        links[(a, b)] = rng.choice([-5.0, 0.0, rng.uniform(0.5, 30.0), rng.uniform(0.5, 30.0),
                                    25.0, 12.0])
    members, snr_db = _table(links)
    saturation = 20.0
    mesh = build_snapshot(members, channel=CHANNEL, snr_db=snr_db, saturation_snr_db=saturation)

    def snr(a, b):
        return mesh.link_snr_db(a, b)

    # Widest capped bottleneck of every pair, by max-min Floyd-Warshall.
    widest = {(a, b): min(snr(a, b), saturation) if snr(a, b) > 0 else -math.inf
              for a, b in itertools.permutations(names, 2)}
    for k in names:
        for a, b in itertools.permutations(names, 2):
            if k not in (a, b):
                widest[a, b] = max(widest[a, b], min(widest[a, k], widest[k, b]))

    for src, dst in itertools.permutations(names, 2):
        route = mesh.route(src, dst)
        best = widest[src, dst]
        if best == -math.inf:
            assert route == () and mesh.next_hop(src, dst) is None
            continue
        assert route[0] == src and route[-1] == dst and len(set(route)) == len(route)
        hops = [snr(a, b) for a, b in zip(route, route[1:])]
        assert all(s > 0 for s in hops)
        assert min(min(s, saturation) for s in hops) == best
        assert mesh.bottleneck_snr_db(src, dst) == min(hops)
        # Locally best: no neighbour's route, extended by the link to it, ranks higher.
        mine = _rank(hops, saturation)
        for neighbour in mesh.neighbours(src):
            rest = mesh.route(neighbour, dst)
            if not rest or src in rest:
                continue
            other = [snr(src, neighbour)] + [snr(a, b) for a, b in zip(rest, rest[1:])]
            assert not _ranks_above(_rank(other, saturation), mine)


def test_build_snapshot_is_fast_for_25_members():
    rng = random.Random(4)
    members = {'base': (0.0, 0.0)}
    members.update({f'r{i % 4}/radio{i}': (25.0 * (i + 1), rng.uniform(-3.0, 3.0) + 20 * (i % 3))
                    for i in range(20)})
    members.update({f'r{i}': (rng.uniform(0, 500), rng.uniform(0, 40)) for i in range(4)})
    table = {}
    for a, b in itertools.combinations(members.values(), 2):
        table[a, b] = table[b, a] = CHANNEL.snr_db(math.dist(a, b))

    def snr_db(a, b):
        return table[a, b]
    times = []
    for _ in range(7):
        start = time.perf_counter()
        build_snapshot(members, channel=CHANNEL, snr_db=snr_db)
        times.append(time.perf_counter() - start)
    assert sorted(times)[3] < 0.05  # generous for a shared machine; measured ~2.5 ms
