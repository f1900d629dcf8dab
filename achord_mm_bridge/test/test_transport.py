"""Two transports on real UDP sockets (127.0.0.1), directly and through a lossy relay."""

import random
import time

from achord_mm_bridge.auth import Authenticator
from achord_mm_bridge.engine import Engine, SubmitResult
from achord_mm_bridge.engine_config import EngineConfig
from achord_mm_bridge.framing import Channel
from achord_mm_bridge.peers import Peer, PeerTable
from achord_mm_bridge.transport import resolve_udp, Transport
import pytest
from udp_relay import LossyRelay

KEY = b'0123456789abcdef0123456789abcdef'
DEADLINE_S = 60.0


def _engine(name, other, port, *, rate=5e6, key=KEY, epoch=1, **kw):
    table = PeerTable(name, [Peer(other, '127.0.0.1', port, rate)],
                      default_rate_bytes_per_s=rate, accept_announced=True)
    return Engine(EngineConfig(robot_id=name, epoch=epoch, **kw), table, Authenticator(key),
                  time.monotonic(), resolve=resolve_udp)


def _bound(name, other, peer_port, **kw):
    """Return a transport on a port of its own (port 0: the kernel picks one nobody holds)."""
    return Transport(_engine(name, other, peer_port, **kw), bind_host='127.0.0.1', bind_port=0)


def _port(transport):
    return transport.address[1]


def _linked(*, rate=5e6, **kw):
    """Return transports A and B that send to each other directly."""
    a = _bound('a', 'b', 9, rate=rate, **kw)  # told B's port once B has one
    b = _bound('b', 'a', _port(a), rate=rate, **kw)
    a.update_peer(Peer('b', '127.0.0.1', _port(b), rate))
    return a, b


def _through_relay(relay, **kw):
    """Return transports A and B that reach each other through `relay`."""
    a = _bound('a', 'b', relay.port_for_a, **kw)
    b = _bound('b', 'a', relay.port_for_b, **kw)
    relay.addr_a, relay.addr_b = a.address, b.address
    return a, b


def _collect(transport, want, deadline_s=DEADLINE_S):
    got = []
    end = time.monotonic() + deadline_s
    while len(got) < want and time.monotonic() < end:
        got += transport.take_deliveries()
        time.sleep(0.005)
    return got


def _all_acked_then_stopped(a, b, relay, count):
    """Wait (bounded) until A holds every ack, then stop all: B has taken in all it will."""
    end = time.monotonic() + DEADLINE_S
    while a.stats()[1].get('messages_acked', 0) < count and time.monotonic() < end:
        time.sleep(0.01)
    acked = a.stats()[1].get('messages_acked', 0)
    a.stop()  # nothing is sent again once every message is acked: no late duplicate
    relay.close()  # what it still forwards has reached B's socket
    b.stop()  # B's thread has read its socket for the last time
    return acked


@pytest.fixture
def pair():
    a, b = _linked()
    a.start()
    b.start()
    yield a, b
    a.stop()
    b.stop()


def test_messages_cross_real_sockets_both_ways(pair):
    a, b = pair
    rng = random.Random(11)
    to_b = [rng.randbytes(rng.randint(0, 50000)) for _ in range(40)]
    to_a = [rng.randbytes(rng.randint(0, 3000)) for _ in range(40)]
    for m in to_b:
        assert a.send('b', 'map', m) is SubmitResult.QUEUED
    for m in to_a:
        assert b.send('a', 'acks', m, channel=Channel.ACK) is SubmitResult.QUEUED
    got_b = _collect(b, len(to_b))
    got_a = _collect(a, len(to_a))
    assert sorted(d.data for d in got_b) == sorted(to_b)
    assert sorted(d.data for d in got_a) == sorted(to_a)
    assert {d.channel for d in got_a} == {Channel.ACK}
    links, counters = a.stats()
    assert links[0].connected and counters['datagrams_sent'] > 0
    assert a.error is None and b.error is None


@pytest.mark.parametrize('loss', [0.1, 0.3])
def test_exactly_once_through_a_lossy_relay(loss):
    seed = int(loss * 100) + 5
    print('seed', seed)
    relay = LossyRelay(loss=loss, seed=seed)
    a, b = _through_relay(relay, rate=3e6)
    a.start()
    b.start()
    try:
        rng = random.Random(seed)
        msgs = [b'%06d' % i + rng.randbytes(rng.randint(0, 30000)) for i in range(120)]
        for m in msgs:
            assert a.send('b', 'map', m) is SubmitResult.QUEUED
        got = _collect(b, len(msgs))
        assert _all_acked_then_stopped(a, b, relay, len(msgs)) == len(msgs)
        got += b.take_deliveries()  # a duplicate delivered late would be here
        assert sorted(d.data for d in got) == sorted(msgs)
        assert relay.dropped > 0
        assert a.stats()[0][0].queued_bytes == 0
    finally:
        a.stop()
        b.stop()
        relay.close()


def test_cut_and_heal_through_the_relay_delivers_everything_once():
    relay = LossyRelay(loss=0.05, seed=3)
    a, b = _through_relay(relay, rate=2e6, dead_after_s=0.5, keepalive_s=0.1)
    a.start()
    b.start()
    try:
        msgs = [b'%06d' % i + bytes(20000) for i in range(100)]
        for m in msgs[:50]:
            a.send('b', 'map', m)
        got = _collect(b, 10)
        relay.cut = True
        end = time.monotonic() + 10
        while a.stats()[0][0].connected and time.monotonic() < end:
            time.sleep(0.02)
        assert not a.stats()[0][0].connected
        for m in msgs[50:]:
            a.send('b', 'map', m)
        relay.cut = False
        got += _collect(b, 100 - len(got))
        assert _all_acked_then_stopped(a, b, relay, len(msgs)) == len(msgs)
        got += b.take_deliveries()  # a duplicate delivered late would be here
        assert sorted(d.data for d in got) == sorted(msgs)
        assert a.stats()[1]['link_down'] >= 1
    finally:
        a.stop()
        b.stop()
        relay.close()


def test_full_peer_queue_refuses_and_counts():
    a = _bound('a', 'b', 9, max_queued_bytes=100000)  # never started: nothing is sent
    try:
        assert a.send('b', 't', bytes(90000)) is SubmitResult.QUEUED
        assert a.send('b', 't', bytes(20000)) is SubmitResult.FULL
        assert a.stats()[1]['submit_full'] == 1
    finally:
        a.stop()
