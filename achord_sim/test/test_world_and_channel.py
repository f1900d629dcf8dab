"""Robots follow their routes; the channel turns SNR into loss and rate; the relay obeys it."""

import random
import socket
import threading
import time

from achord_sim.airtime import Airtime
from achord_sim.radio_channel import ChannelModel
from achord_sim.udp_channel import UdpLinkRelay
from achord_sim.world import Route
import pytest


def test_route_goes_out_dwells_and_comes_back():
    route = Route(waypoints=((0.0, 0.0), (100.0, 0.0), (100.0, 50.0)), speed_m_s=10.0,
                  start_s=5.0, dwell_s=2.0)
    assert route.length_m == 150.0
    assert route.position(0.0) == (0.0, 0.0)
    assert route.position(10.0) == (50.0, 0.0)
    assert route.position(18.0) == (100.0, 30.0)
    assert route.position(21.0) == (100.0, 50.0)  # dwelling at the far end
    assert route.position(25.0) == (100.0, 20.0)  # on the way back
    assert route.duration_s == 37.0
    assert route.position(1000.0) == (0.0, 0.0)


@pytest.mark.parametrize('kwargs', [{'waypoints': ()}, {'speed_m_s': 0.0},
                                    {'waypoints': ((float('nan'), 0.0),)}, {'dwell_s': -1.0}])
def test_bad_routes_are_rejected(kwargs):
    args = {'waypoints': ((0.0, 0.0), (1.0, 0.0)), 'speed_m_s': 1.0}
    args.update(kwargs)
    with pytest.raises(ValueError):
        Route(**args)


def test_channel_follows_the_design_boundaries():
    channel = ChannelModel()
    assert channel.snr_db(28.98) == pytest.approx(20.0, abs=0.01)
    assert channel.snr_db(96.46) == pytest.approx(0.0, abs=0.01)
    assert channel.loss(20.0) < 1e-4
    assert channel.loss(3.0) == pytest.approx(0.5)
    assert channel.loss(0.0) == 1.0 and channel.rate_bytes_per_s(-1.0) == 0.0
    assert channel.rate_bytes_per_s(30.0) == channel.max_rate_bytes_per_s
    assert 0 < channel.rate_bytes_per_s(1.0) < channel.rate_bytes_per_s(5.0)


def test_airtime_spaces_datagrams_at_the_link_rate_and_tail_drops():
    air = Airtime(random.Random(1), max_queue_s=0.25, latency_s=0.0)
    air.set_quality(loss=0.0, rate_bytes_per_s=1000.0)
    arrivals = [air.admit(0.0, 100) for _ in range(3)]
    assert arrivals == pytest.approx([0.1, 0.2, 0.3])
    assert air.admit(0.0, 100) is None  # would wait 0.3 s > 0.25 s
    assert air.counters.queue_drops == 1
    air.set_quality(loss=0.0, rate_bytes_per_s=0.0)
    assert air.admit(10.0, 100) is None and air.counters.link_down_drops == 1


def test_lost_frames_still_use_airtime():
    air = Airtime(random.Random(7), latency_s=0.0)
    air.set_quality(loss=1.0, rate_bytes_per_s=1000.0)
    assert air.admit(0.0, 100) is None
    air.set_quality(loss=0.0, rate_bytes_per_s=1000.0)
    assert air.admit(0.0, 100) == pytest.approx(0.2)


def _udp():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(('127.0.0.1', 0))
    sock.settimeout(5.0)
    return sock


def test_relay_forwards_both_ways_and_drops_strangers():
    a, b, stranger = _udp(), _udp(), _udp()
    relay = UdpLinkRelay(a.getsockname(), b.getsockname(), seed=3).start()
    try:
        relay.set_quality(loss=0.0, rate_bytes_per_s=1e7)
        a.sendto(b'to b', relay.address)
        assert b.recvfrom(100) == (b'to b', relay.address)
        b.sendto(b'to a', relay.address)
        assert a.recvfrom(100)[0] == b'to a'
        stranger.sendto(b'hello?', relay.address)
        deadline = time.monotonic() + 5.0
        while relay.strangers == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert relay.strangers == 1
    finally:
        relay.stop()
        for s in (a, b, stranger):
            s.close()


def test_relay_loses_the_configured_fraction():
    a, b = _udp(), _udp()
    b.settimeout(0.5)
    relay = UdpLinkRelay(a.getsockname(), b.getsockname(), seed=11).start()
    try:
        relay.set_quality(loss=0.2, rate_bytes_per_s=1e8)
        got = []
        reader = threading.Thread(target=_drain, args=(b, got))
        reader.start()
        for i in range(2000):
            a.sendto(i.to_bytes(4, 'big'), relay.address)
            if i % 50 == 49:
                time.sleep(0.002)  # keep the relay's receive buffer from overflowing
        reader.join()
        counters = relay.directions[a.getsockname()].counters
        assert counters.delivered == len(got)
        assert counters.lost + counters.delivered == 2000
        assert 300 < counters.lost < 500  # 20 % of 2000, seeded
    finally:
        relay.stop()
        a.close()
        b.close()


def _drain(sock, got):
    try:
        while True:
            got.append(sock.recvfrom(100)[0])
    except socket.timeout:
        pass
