import math
import random
import socket
import threading
import time

from achord_sim.airtime import Airtime, Outcome, Transmission
from achord_sim.mesh_channel import build_snapshot
from achord_sim.mesh_relay import Endpoint, MeshRelay
from achord_sim.radio_channel import ChannelModel
import pytest

CHANNEL = ChannelModel()
# SNR at which the default channel loses 20 % of the datagrams: 3 + 1.5 ln 4 dB.
SNR_LOSS_20 = 3.0 + 1.5 * math.log(4.0)


def test_one_transmitter_takes_rate_and_loss_per_datagram_and_shares_its_airtime():
    air = Airtime(random.Random(3), max_queue_s=0.25, latency_s=0.002)
    assert air.transmit(0.0, 100, loss=0.0, rate_bytes_per_s=1000.0) == \
        Transmission(Outcome.DELIVERED, pytest.approx(0.102))
    # A second neighbour at another rate still waits for the first frame's airtime.
    assert air.transmit(0.0, 100, loss=0.0, rate_bytes_per_s=500.0).arrive_s == \
        pytest.approx(0.302)
    assert air.transmit(0.1, 100, loss=1.0, rate_bytes_per_s=10_000.0).outcome is Outcome.LOST
    assert air.transmit(0.05, 10, loss=0.0, rate_bytes_per_s=1000.0).outcome is \
        Outcome.QUEUE_DROP  # would wait 0.26 s > 0.25 s
    assert air.transmit(1.0, 10, loss=0.0, rate_bytes_per_s=0.0).outcome is Outcome.LINK_DOWN
    c = air.counters
    assert (c.sent, c.delivered, c.lost, c.queue_drops, c.link_down_drops) == (3, 2, 1, 1, 1)
    assert c.busy_s == pytest.approx(0.31) and c.delivered_bytes == 200


def _snapshot(links, channel=CHANNEL):
    names = sorted({name for pair in links for name in pair})
    members = {name: (float(i), 0.0) for i, name in enumerate(names)}
    by_point = {point: name for name, point in members.items()}
    table = {frozenset(pair): snr for pair, snr in links.items()}

    def snr_db(a, b):
        return table.get(frozenset((by_point[a], by_point[b])), -10.0)
    return build_snapshot(members, channel=channel, snr_db=snr_db)


def _bridges(*names, timeout_s=5.0):
    socks = {}
    for name in names:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        sock.bind(('127.0.0.1', 0))
        sock.settimeout(timeout_s)
        socks[name] = sock
    return socks


def _relay(bridges, **kwargs):
    endpoints = {name: Endpoint(mesh_port=0, bridge_port=sock.getsockname()[1])
                 for name, sock in bridges.items()}
    return MeshRelay(endpoints, **kwargs)


def _wait(condition, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def _settled(relay, pair, count):
    """Return whether all count datagrams of pair were offered and met their fate."""
    stats = relay.stats()
    c = stats['pairs'].get(pair)
    return c is not None and c['offered'] == count and stats['in_flight'] == 0 and \
        c['delivered'] + c['lost'] + c['queue_drops'] + c['no_route'] == count


def test_a_three_hop_chain_delivers_from_the_sources_mesh_address():
    bridges = _bridges('base', 'r1')
    relay = _relay(bridges, seed=1).start()
    try:
        relay.set_snapshot(_snapshot({('base', 'a'): 25.0, ('a', 'b'): 25.0, ('b', 'r1'): 25.0}))
        bridges['base'].sendto(b'to r1', relay.mesh_address('r1'))
        assert bridges['r1'].recvfrom(100) == (b'to r1', relay.mesh_address('base'))
        bridges['r1'].sendto(b'reply', relay.mesh_address('base'))
        assert bridges['base'].recvfrom(100) == (b'reply', relay.mesh_address('r1'))
        stats = relay.stats()
        pair = stats['pairs']['base->r1']
        assert pair['delivered'] == 1 and pair['max_hops'] == 3 and pair['hops'] == {'3': 1}
        assert pair['delivered_bytes'] == 5 and pair['lost'] == 0
        assert stats['pairs']['r1->base']['max_hops'] == 3
        # Every member on the way transmitted: the base and r1 once, each radio twice.
        assert {m: t['sent'] for m, t in stats['transmitters'].items()} == {
            'base': 1, 'a': 2, 'b': 2, 'r1': 1}
        rate = CHANNEL.rate_bytes_per_s(25.0)
        assert stats['transmitters']['a']['busy_s'] == pytest.approx(10 / rate)
    finally:
        relay.stop()
        for sock in bridges.values():
            sock.close()


def test_strangers_self_addressed_and_unroutable_datagrams_are_counted():
    bridges = _bridges('base', 'r1', 'stranger')
    stranger = bridges.pop('stranger')
    relay = _relay(bridges, seed=1).start()
    try:
        bridges['base'].sendto(b'no mesh yet', relay.mesh_address('r1'))
        assert _wait(lambda: relay.stats()['pairs'].get('base->r1', {}).get('no_route') == 1)
        relay.set_snapshot(_snapshot({('base', 'a'): 25.0, ('r1', 'b'): 25.0}))
        bridges['base'].sendto(b'no route', relay.mesh_address('r1'))
        stranger.sendto(b'hello?', relay.mesh_address('base'))
        bridges['base'].sendto(b'to me', relay.mesh_address('base'))
        assert _wait(lambda: relay.stats()['strangers'] == 1)
        assert _wait(lambda: relay.stats()['self_addressed'] == 1)
        assert _wait(lambda: relay.stats()['pairs']['base->r1']['no_route'] == 2)
        pair = relay.stats()['pairs']['base->r1']
        assert pair['offered'] == 2 and pair['delivered'] == 0
    finally:
        relay.stop()
        for sock in (*bridges.values(), stranger):
            sock.close()


def _send_and_collect(relay, sender, receiver, count, size=100, burst=20, pause_s=0.02):
    """Send count numbered datagrams (paced) and return the numbers that arrived."""
    got = []

    def drain():
        try:
            while True:
                got.append(int.from_bytes(receiver.recvfrom(size)[0][:4], 'big'))
        except socket.timeout:
            pass
    reader = threading.Thread(target=drain)
    reader.start()
    for i in range(count):
        sender.sendto(i.to_bytes(4, 'big') + bytes(size - 4), relay.mesh_address('r1'))
        if i % burst == burst - 1:
            time.sleep(pause_s)
    reader.join()
    return got


def _lossy_chain_run(seed, count=400):
    bridges = _bridges('base', 'r1', timeout_s=1.0)
    relay = _relay(bridges, seed=seed).start()
    try:
        relay.set_snapshot(_snapshot({('base', 'a'): SNR_LOSS_20, ('a', 'b'): SNR_LOSS_20,
                                      ('b', 'r1'): SNR_LOSS_20}))
        got = _send_and_collect(relay, bridges['base'], bridges['r1'], count)
        assert _wait(lambda: _settled(relay, 'base->r1', count))
        return got, relay.stats()['pairs']['base->r1']
    finally:
        relay.stop()
        for sock in bridges.values():
            sock.close()


def test_loss_is_per_hop_and_repeatable_with_the_seed():
    count = 400
    got, pair = _lossy_chain_run(seed=5, count=count)
    assert pair['queue_drops'] == 0 and pair['delivered'] == len(got)
    lost = {int(k): v for k, v in pair['lost_at_hop'].items()}
    # 20 % of what reaches each hop: about 80, 64, 51 of 400; 0.8^3 = 51 % delivered.
    assert 50 < lost[1] < 110 and 35 < lost[2] < 95 and 25 < lost[3] < 80
    assert 0.40 < len(got) / count < 0.62
    assert pair['max_hops'] == 3 and pair['hops'] == {'3': len(got)}
    again, _ = _lossy_chain_run(seed=5, count=count)
    assert sorted(again) == sorted(got)
    other, _ = _lossy_chain_run(seed=6, count=count)
    assert sorted(other) != sorted(got)


def _paced(sender, target, stop_at, period_s, size, tag):
    """Offer datagrams at random (seeded) intervals of mean period_s until stop_at."""
    # Strictly periodic sources would phase-lock on the tail-drop queue: one wins every slot.
    rng = random.Random(tag)
    next_s = time.monotonic()
    i = 0
    while next_s < stop_at:
        sender.sendto(tag + i.to_bytes(4, 'big') + bytes(size - 5), target)
        i += 1
        next_s += rng.expovariate(1.0 / period_s)
        time.sleep(max(0.0, next_s - time.monotonic()))


def _shared_run(sources, duration_s=2.5):
    """Run sources that reach the base only through radio x; return what each got through."""
    # A loss-free channel whose x-base link (1 dB) is ~15 kB/s, the sources' links 8x faster.
    channel = ChannelModel(loss_midpoint_db=-20.0, bandwidth_hz=2e5, max_rate_bytes_per_s=1e6)
    slow = channel.rate_bytes_per_s(1.0)
    bridges = _bridges('base', 's1', 's2', timeout_s=1.0)
    relay = _relay(bridges, seed=2).start()
    try:
        relay.set_snapshot(_snapshot({('s1', 'x'): 30.0, ('s2', 'x'): 30.0, ('x', 'base'): 1.0},
                                     channel=channel))
        size = 250
        period_s = size / (1.25 * slow)  # each source alone offers 125 % of x's airtime
        stop_at = time.monotonic() + duration_s
        senders = [threading.Thread(target=_paced, args=(
            bridges[s], relay.mesh_address('base'), stop_at, period_s, size, s.encode()[1:]))
            for s in sources]
        for thread in senders:
            thread.start()
        for thread in senders:
            thread.join()
        assert _wait(lambda: relay.stats()['in_flight'] == 0)
        stats = relay.stats()
        delivered = {s: stats['pairs'][f'{s}->base']['delivered_bytes'] for s in sources}
        offered = {s: stats['pairs'][f'{s}->base']['offered'] for s in sources}
        return delivered, offered, stats['transmitters']['x']['busy_s'], slow
    finally:
        relay.stop()
        for sock in bridges.values():
            sock.close()


def test_a_shared_relay_splits_its_airtime_between_two_sources():
    alone, _, _, slow = _shared_run(['s1'])
    shared, offered, shared_busy_s, _ = _shared_run(['s1', 's2'])
    # Each source gets about the same share of what it offered (Poisson offers, tail drop).
    share = {s: shared[s] / offered[s] for s in shared}
    assert 0.6 < share['s1'] / share['s2'] < 1.67
    assert 0.3 < shared['s1'] / alone['s1'] < 0.7
    # x was the bottleneck both times: its airtime carried all bytes at its rate.
    assert shared_busy_s == pytest.approx((shared['s1'] + shared['s2']) / slow)
    assert 0.8 < (shared['s1'] + shared['s2']) / alone['s1'] < 1.25
