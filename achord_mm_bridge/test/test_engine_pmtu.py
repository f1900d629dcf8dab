"""
Path MTU discovery end to end.

Two engines over a simulated path with an MTU (exact, no sleeps), and two transports on
real UDP sockets on loopback (DF set by the socket).
"""

import random
import socket
import sys
import time

from achord_mm_bridge.framing import (
    DATA_HEADER_BYTES, decode, FrameType, implicit, segment_header_bytes)
from achord_mm_bridge.pmtu import State
from achord_mm_bridge.transport import IP_MTU_DISCOVER, IP_PMTUDISC_PROBE
import pytest
from simnet import make_pair, SimNet
from test_transport import _bound, _collect, _linked


def _pair(*, loss=0.0, seed=1, max_bytes=1472, aead=None, **kw):
    a, b = make_pair(rate=2e6, max_datagram_bytes=max_bytes, path_rate_control=False,
                     aead=aead, **kw)
    for engine in (a, b):
        assert engine.enable_path_mtu_discovery(0.0)
    return a, b, SimNet({'a': a, 'b': b}, loss=loss, seed=seed)


def _data_sizes(net, addr, since=0):
    """Return the sizes of DATA datagrams sent to addr (tap entries from `since`)."""
    return [len(d) for a, d in net.tap[since:] if a == addr and d[3] & 3 == FrameType.DATA]


def _messages(seed, count, max_size):
    rng = random.Random(seed)
    return [rng.randbytes(rng.randint(1, max_size)) for _ in range(count)]


def _delivered_once(b, msgs):
    got = [d.data for d in b.delivered]
    assert sorted(got) == sorted(msgs), f'{len(got)} delivered of {len(msgs)}'


def test_discovery_settles_on_the_path_mtu_and_fills_datagrams_to_it():
    a, b, net = _pair()
    net.mtu = 1372  # a 1400-byte IP MTU on the path, silently dropping more
    assert net.run_until(lambda: a.links['b'].pmtu.state is State.SEARCH_COMPLETE,
                         limit_s=30)
    assert a.links['b'].pmtu.size == 1372
    start = len(net.tap)
    msgs = _messages(1, 30, 20000)
    for m in msgs:
        a.submit('b', 't', m)
    assert net.run_until(lambda: len(b.delivered) == len(msgs), limit_s=60)
    _delivered_once(b, msgs)
    sizes = _data_sizes(net, 'b', start)
    assert max(sizes) == 1372 and sizes.count(1372) > len(sizes) // 2
    assert a.counters['pmtu_probes_acked'] >= 2
    stats = {s.peer: s for s in a.stats(net.now)}
    assert stats['b'].datagram_bytes == 1372 and stats['b'].pmtu_state == 'search_complete'


def test_link_status_efficiency_follows_the_discovered_size():
    a, b, net = _pair()
    before = a.stats(net.now)[0]
    assert before.datagram_bytes == 1200
    assert net.run_until(lambda: a.links['b'].pmtu.size == 1472, limit_s=30)
    net.run_until(lambda: False, limit_s=1.0)
    after = a.stats(net.now)[0]
    assert after.datagram_bytes == 1472
    # same budget and loss: the larger datagram carries more per wire byte
    room = 1472 - DATA_HEADER_BYTES - 16
    expected = (room - segment_header_bytes(1 << 16, 1 << 16, room)) / (1472 + 28)
    assert after.loss == before.loss == 0.0
    assert after.send_rate_bytes_per_s == pytest.approx(2e6 * expected, rel=1e-9)
    assert after.send_rate_bytes_per_s > before.send_rate_bytes_per_s * 1.01


def test_without_discovery_nothing_is_probed_and_datagrams_stay_at_the_base():
    a, b = make_pair(max_datagram_bytes=1472)  # no enable: the socket sets no DF
    net = SimNet({'a': a, 'b': b})
    msgs = _messages(2, 10, 20000)
    for m in msgs:
        a.submit('b', 't', m)
    assert net.run_until(lambda: len(b.delivered) == len(msgs), limit_s=30)
    assert max(_data_sizes(net, 'b')) == 1200
    assert a.counters['pmtu_probes_sent'] == 0 and a.links['b'].pmtu.state is State.DISABLED


@pytest.mark.parametrize('loss', [0.0, 0.1])
def test_a_black_hole_mid_transfer_falls_back_reconverges_and_loses_nothing(loss):
    a, b, net = _pair(loss=loss, seed=7)
    net.mtu = 1372
    assert net.run_until(lambda: a.links['b'].pmtu.size == 1372, limit_s=60)
    msgs = _messages(3, 120, 30000)
    for m in msgs:
        a.submit('b', 't', m)
    assert net.run_until(lambda: len(b.delivered) >= 20, limit_s=60)
    net.mtu = 1252  # the path shrinks (a 1280-byte MTU): every full datagram vanishes
    shrunk = len(net.tap)
    assert net.run_until(lambda: len(b.delivered) == len(msgs), limit_s=300), \
        f'{len(b.delivered)} of {len(msgs)}; {dict(a.counters)}'
    link = a.links['b']
    assert net.run_until(lambda: link.queued_bytes == 0 and
                         link.pmtu.state is State.SEARCH_COMPLETE, limit_s=60)
    _delivered_once(b, msgs)
    assert link.pmtu.counters['black_holes'] == 1
    if loss:
        # Random loss may take 3 probes of a size that fits (about 0.7 % per size at 10 %
        # each way): the search then ends a few bytes low, never above the path.
        assert 1252 - 16 <= link.pmtu.size <= 1252
    else:
        assert link.pmtu.size == 1252
    assert a.counters['pmtu_rebuilt_datagrams'] > 0
    assert a.counters['messages_acked'] == len(msgs) and link.queued_bytes == 0
    assert not link.leftover and not link.sender.inflight
    assert b.counters['drop_chunk_contradictory'] == 0
    assert b.counters['drop_bad_segment'] == 0
    # after the fallback, new DATA datagrams fit the smaller path
    later = _data_sizes(net, 'b', shrunk)
    settled = later[-50:]
    assert max(settled) <= 1252


def test_emsgsize_of_data_falls_back_at_once_and_rebuilds_what_is_in_flight():
    a, b, net = _pair(aead='chacha20-poly1305')
    assert net.run_until(lambda: a.links['b'].pmtu.state is State.SEARCH_COMPLETE,
                         limit_s=30)
    assert a.links['b'].pmtu.size == 1472
    msgs = _messages(4, 60, 40000)
    for m in msgs:
        a.submit('b', 't', m)
    assert net.run_until(lambda: len(b.delivered) >= 10, limit_s=60)
    net.local_mtu = 1372  # the local interface's MTU drops: sendto says EMSGSIZE
    assert net.run_until(lambda: len(b.delivered) == len(msgs), limit_s=120)
    net.run_until(lambda: a.links['b'].queued_bytes == 0, limit_s=30)
    _delivered_once(b, msgs)
    link = a.links['b']
    assert net.too_big > 0 and a.counters['pmtu_too_big'] > 0
    assert link.pmtu.counters['black_holes'] == 1 and link.pmtu.size == 1372
    assert a.counters['messages_acked'] == len(msgs)
    assert b.counters['drop_bad_segment'] == 0 and b.counters['drop_chunk_contradictory'] == 0


def test_a_rebuilt_datagram_whose_original_arrived_delivers_nothing_twice():
    a, b, net = _pair()
    assert net.run_until(lambda: a.links['b'].pmtu.size == 1472, limit_s=30)
    msgs = _messages(5, 4, 6000)
    for m in msgs:
        a.submit('b', 't', m)
    # every DATA datagram arrives, but no ACK comes back
    out: list = []
    a.poll(net.now, out)
    data = [d for d, addr in out if addr == 'b' and d[3] & 3 == FrameType.DATA]
    assert data and max(map(len, data)) == 1472
    for d in data[:-1]:
        b.receive(d, net.now)
    inflight = len(a.links['b'].sender.inflight)
    a.send_too_big('b', 1472, net.now)  # the path shrank before any ACK
    link = a.links['b']
    assert link.pmtu.size == 1200 and len(link.sender.inflight) == inflight
    assert all(len(f.datagram) <= 1200 for f in link.sender.inflight.values())
    assert link.leftover
    assert net.run_until(lambda: link.queued_bytes == 0, limit_s=60)
    _delivered_once(b, msgs)
    assert b.counters['drop_chunk_contradictory'] == 0
    assert b.counters['drop_chunk_duplicate_chunk'] + \
        b.counters['drop_chunk_duplicate_message'] > 0
    assert a.counters['messages_acked'] == len(msgs)


def test_a_receiver_restart_with_pieces_waiting_resends_their_messages_whole():
    a, b, net = _pair()
    assert net.run_until(lambda: a.links['b'].pmtu.size == 1472, limit_s=30)
    msgs = _messages(6, 6, 9000)
    for m in msgs:
        a.submit('b', 't', m)
    out: list = []
    a.poll(net.now, out)  # sent, never delivered
    a.send_too_big('b', 1472, net.now)
    assert a.links['b'].leftover
    _, b2 = make_pair(rate=2e6, epoch_b=2, max_datagram_bytes=1472, path_rate_control=False)
    b2.enable_path_mtu_discovery(net.now)
    net.engines['b'] = b2  # b restarted with a new epoch
    assert net.run_until(lambda: len(b2.delivered) == len(msgs), limit_s=60)
    _delivered_once(b2, msgs)
    assert not a.links['b'].leftover


def test_probes_are_authenticated_and_padded_to_their_size():
    a, b, net = _pair()
    net.mtu = 1300
    assert net.run_until(lambda: a.links['b'].pmtu.state is State.SEARCH_COMPLETE,
                         limit_s=30)
    probes = [d for addr, d in net.tap if addr == 'b' and d[3] & 3 == FrameType.PROBE]
    sizes = {len(d) for d in probes}
    assert {1200, 1472, 1300} <= sizes
    for d in probes:
        header, payload, tag = decode(d, tag_bytes=16)
        assert len(tag) == 16 and a.auth.verify(d, implicit(a.epoch, header.seq))
    # a forged probe acknowledgement (wrong tag) changes nothing
    acks = [d for addr, d in net.tap if addr == 'a' and d[3] & 3 == FrameType.PROBE]
    forged = bytearray(acks[-1])
    forged[-1] ^= 1
    a.receive(bytes(forged), net.now)
    assert a.counters['drop_bad_tag'] == 1 and a.links['b'].pmtu.size == 1300


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='IP_PMTUDISC_PROBE: Linux')
@pytest.mark.parametrize('max_bytes', [1472, 9000])
def test_real_sockets_on_loopback_stop_at_max_datagram_bytes(max_bytes):
    """Loopback's MTU is 65536: every probe crosses, discovery ends at max_datagram_bytes."""
    a, b = _linked(max_datagram_bytes=max_bytes)
    try:
        assert a.path_mtu_discovery and b.path_mtu_discovery, a.pmtu_note
        assert a.sock.getsockopt(socket.IPPROTO_IP, IP_MTU_DISCOVER) == IP_PMTUDISC_PROBE
        a.start()
        b.start()
        msgs = _messages(7, 20, 50000)
        for m in msgs:
            assert a.send('b', 't', m).value == 'queued'
        got = _collect(b, len(msgs))
        assert sorted(d.data for d in got) == sorted(msgs)
        end = time.monotonic() + 10
        while time.monotonic() < end:
            links, counters = a.stats()
            if links[0].pmtu_state == 'search_complete':
                break
            time.sleep(0.02)
        assert links[0].datagram_bytes == max_bytes, (links[0], counters)
        assert links[0].pmtu_state == 'search_complete'
        assert counters['pmtu_probes_acked'] >= 2 and not counters.get('pmtu_too_big')
        assert not any(k.startswith('send_error') for k in counters)
        assert a.error is None and b.error is None
    finally:
        a.stop()
        b.stop()


def test_a_socket_without_discovery_is_left_as_it_was():
    t = _bound('a', 'b', 9, max_datagram_bytes=1200)  # never started: nothing is sent
    try:
        assert not t.path_mtu_discovery and t.pmtu_note == ''
        assert t.sock.getsockopt(socket.IPPROTO_IP, IP_MTU_DISCOVER) != IP_PMTUDISC_PROBE
        assert t.engine.links['b'].pmtu.state is State.DISABLED
    finally:
        t.stop()


def test_off_linux_there_is_no_discovery_and_the_socket_is_left_alone(monkeypatch):
    from achord_mm_bridge import transport
    monkeypatch.setattr(transport.sys, 'platform', 'darwin')
    t = _bound('a', 'b', 9, max_datagram_bytes=1472)  # never started: nothing is sent
    try:
        assert not t.path_mtu_discovery and 'Linux only' in t.pmtu_note
        assert t.sock.getsockopt(socket.IPPROTO_IP, IP_MTU_DISCOVER) != IP_PMTUDISC_PROBE
        assert t.engine.links['b'].pmtu.state is State.DISABLED
    finally:
        t.stop()
