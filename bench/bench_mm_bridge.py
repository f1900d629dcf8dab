#!/usr/bin/env python3
"""
MM bridge benchmarks; prints measured figures (not part of the test suite).

  loopback   goodput of 1 MB messages between two bridge transports on 127.0.0.1, each in
             its own process, authentication on, no compression; Mbit/s and CPU s per GB.
  shares     token-bucket share accuracy: saturated topics vs their allocations (simulated
             clock, exact).

Usage: python3 bench/bench_mm_bridge.py [loopback|shares|all] [--messages N] [--size BYTES]
       [--datagram BYTES] [--window N] [--json]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
from pathlib import Path
import resource
import socket
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'achord_mm_bridge'))

from achord_mm_bridge.auth import Authenticator  # noqa: E402
from achord_mm_bridge.engine import Engine, EngineConfig, SubmitResult  # noqa: E402
from achord_mm_bridge.peers import Peer, PeerTable  # noqa: E402
from achord_mm_bridge.token_bucket import Allocation, LinkScheduler, TokenBucket  # noqa: E402
from achord_mm_bridge.transport import resolve_udp, Transport  # noqa: E402

KEY = bytes(range(32))
LINK_RATE = 2e9  # bytes/s: far above loopback, so only the protocol limits goodput


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _engine(name: str, other: str, port: int, args) -> Engine:
    table = PeerTable(name, [Peer(other, '127.0.0.1', port, LINK_RATE)],
                      default_rate_bytes_per_s=LINK_RATE, accept_announced=False)
    config = EngineConfig(robot_id=name, epoch=time.time_ns(), datagram_bytes=args.datagram,
                          window=args.window, max_queued_bytes=64 * 1024 * 1024)
    return Engine(config, table, Authenticator(KEY), time.monotonic(), resolve=resolve_udp)


def _receiver(port_self: int, port_peer: int, args, expect: int, conn) -> None:
    transport = Transport(_engine('rx', 'tx', port_peer, args), bind_host='127.0.0.1',
                          bind_port=port_self, socket_buffer_bytes=8 * 1024 * 1024)
    transport.start()
    cpu0 = _cpu_s()
    conn.send('ready')
    got = 0
    nbytes = 0
    deadline = time.monotonic() + args.timeout
    while got < expect and time.monotonic() < deadline:
        for delivery in transport.take_deliveries():
            got += 1
            nbytes += len(delivery.data)
        time.sleep(0.0005)
    # Let the last ACKs out before closing.
    time.sleep(0.2)
    counters = transport.stats()[1]
    transport.stop()
    conn.send({'got': got, 'bytes': nbytes, 'cpu_s': _cpu_s() - cpu0, 'counters': counters})


def bench_loopback(args) -> dict:
    """Send args.messages messages of args.size bytes and time until the last hop ACK."""
    ports = []
    for _ in range(2):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(('127.0.0.1', 0))
            ports.append(s.getsockname()[1])
    tx_port, rx_port = ports
    parent, child = mp.Pipe()
    proc = mp.get_context('fork').Process(
        target=_receiver, args=(rx_port, tx_port, args, args.messages, child))
    proc.start()
    assert parent.recv() == 'ready'
    tx = Transport(_engine('tx', 'rx', rx_port, args), bind_host='127.0.0.1',
                   bind_port=tx_port, socket_buffer_bytes=8 * 1024 * 1024)
    tx.start()
    end = time.monotonic() + 10
    while not tx.engine.links['rx'].session_ok and time.monotonic() < end:
        time.sleep(0.001)
    payload = os.urandom(args.size)
    cpu0 = _cpu_s()
    start = time.monotonic()
    sent = 0
    deadline = start + args.timeout
    while sent < args.messages and time.monotonic() < deadline:
        if tx.send('rx', 'bulk', payload) is SubmitResult.QUEUED:
            sent += 1
        else:
            time.sleep(0.0005)
    while time.monotonic() < deadline:
        if tx.stats()[1].get('messages_acked', 0) >= args.messages:
            break
        time.sleep(0.0005)
    elapsed = time.monotonic() - start
    tx_cpu = _cpu_s() - cpu0
    links, tx_counters = tx.stats()
    tx.stop()
    rx = parent.recv()
    proc.join(timeout=10)
    good_bytes = rx['bytes']
    gbytes = good_bytes / 1e9
    result = {
        'scenario': 'loopback', 'messages': args.messages, 'message_bytes': args.size,
        'datagram_bytes': args.datagram, 'window': args.window, 'auth': True,
        'delivered': rx['got'], 'elapsed_s': round(elapsed, 3),
        'goodput_mbit_s': round(good_bytes * 8 / elapsed / 1e6, 1),
        'cpu_s_per_gb': round((tx_cpu + rx['cpu_s']) / gbytes, 2) if gbytes else None,
        'cpu_s_per_gb_sender': round(tx_cpu / gbytes, 2) if gbytes else None,
        'cpu_s_per_gb_receiver': round(rx['cpu_s'] / gbytes, 2) if gbytes else None,
        'retransmitted': tx.engine.links['rx'].sender.retransmitted,
        'rtt_ms': round(links[0].rtt_s * 1000, 2),
        'rx_drops': {k: v for k, v in rx['counters'].items() if k.startswith('drop_')},
        'tx_socket': {k: v for k, v in tx_counters.items() if k.startswith(('send_', 'socket'))},
    }
    return result


def bench_shares(args) -> dict:
    """Saturate three topics on one link for 120 simulated seconds; compare to allocations."""
    link = TokenBucket(250_000.0, 16_384.0, 0.0)  # 2 Mbit/s
    allocations = {'map': Allocation(125_000.0, 8192.0, 1),
                   'artifacts': Allocation(75_000.0, 8192.0, 0),
                   'telemetry': Allocation(50_000.0, 8192.0, 1)}
    scheduler = LinkScheduler(link, allocations, work_conserving=False)
    sent = {t: 0 for t in allocations}
    now, horizon, step, size = 0.0, 120.0, 0.0005, 1228
    while now < horizon:
        while (grant := scheduler.grant({t: 1 << 40 for t in allocations}, now)) is not None:
            cost = 0
            while cost < grant.max_bytes:
                cost += size
            scheduler.charge(grant, cost)
            sent[grant.topic] += cost
        now += step
    rows = {}
    for topic, alloc in allocations.items():
        rate = sent[topic] / horizon
        rows[topic] = {'allocation_bytes_per_s': alloc.rate_bytes_per_s,
                       'measured_bytes_per_s': round(rate, 1),
                       'error_pct': round(100 * (rate / alloc.rate_bytes_per_s - 1), 2)}
    return {'scenario': 'shares', 'link_bytes_per_s': link.rate, 'topics': rows}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('what', nargs='?', default='all', choices=['loopback', 'shares', 'all'])
    parser.add_argument('--messages', type=int, default=200)
    parser.add_argument('--size', type=int, default=1_000_000)
    parser.add_argument('--datagram', type=int, default=1200)
    parser.add_argument('--window', type=int, default=4096)
    parser.add_argument('--timeout', type=float, default=120.0)
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    results = []
    if args.what in ('loopback', 'all'):
        results.append(bench_loopback(args))
    if args.what in ('shares', 'all'):
        results.append(bench_shares(args))
    for result in results:
        if args.json:
            print(json.dumps(result))
            continue
        if result['scenario'] == 'loopback':
            print(f"loopback: {result['delivered']}/{result['messages']} x "
                  f"{result['message_bytes']} B, datagram {result['datagram_bytes']} B, auth on: "
                  f"{result['goodput_mbit_s']} Mbit/s goodput, "
                  f"{result['cpu_s_per_gb']} CPU s/GB (tx {result['cpu_s_per_gb_sender']}, "
                  f"rx {result['cpu_s_per_gb_receiver']}), rtt {result['rtt_ms']} ms, "
                  f"retransmitted {result['retransmitted']}, rx drops {result['rx_drops']}, "
                  f"tx socket {result['tx_socket']}")
        else:
            print(f"shares on a {result['link_bytes_per_s']:.0f} B/s link:")
            for topic, row in result['topics'].items():
                print(f"  {topic:10s} allocation {row['allocation_bytes_per_s']:9.0f} B/s  "
                      f"measured {row['measured_bytes_per_s']:9.0f} B/s  "
                      f"error {row['error_pct']:+.2f} %")
    return 0


if __name__ == '__main__':
    sys.exit(main())
