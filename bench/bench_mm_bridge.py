#!/usr/bin/env python3
"""
MM bridge benchmarks; prints measured figures (not part of the test suite).

  loopback   goodput of 1 MB messages between two bridge transports on 127.0.0.1, each in
             its own process, authentication on, no compression; Mbit/s and CPU s per GB.
  shares     token-bucket share accuracy: saturated topics vs their allocations (simulated
             clock, exact).
  netns      (root) two network namespaces joined by a veth link shaped with tbf (rate on
             each sender's egress) and nft random drop (on each receiver's ingress), see
             test/netlab.py: bulk goodput at 2 and 20 Mbit/s with 5, 10, 20 % loss each way
             against 0.85 x (1 - loss) x rate; and a 20 s outage mid-stream: drain time of
             the backlog after the link returns against 1.25 x backlog / ((1 - loss) x rate).
             Bridge transports (no rclpy) run in each namespace.

Usage: python3 bench/bench_mm_bridge.py [loopback|shares|netns|all] [--messages N]
       [--size BYTES] [--datagram BYTES] [--window N] [--json]
('all' runs loopback and shares, plus netns when run as root.)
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

from achord_mm_bridge.aead import AeadSealer  # noqa: E402
from achord_mm_bridge.auth import Authenticator  # noqa: E402
from achord_mm_bridge.engine import Engine, SubmitResult  # noqa: E402
from achord_mm_bridge.engine_config import EngineConfig  # noqa: E402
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
    return Engine(config, table, _auth(getattr(args, 'security', 'hmac')), time.monotonic(),
                  resolve=resolve_udp)


def _auth(security: str):
    """Return the engine's datagram protection: hmac, none, or an AEAD cipher's name."""
    if security == 'hmac':
        return Authenticator(KEY)
    if security == 'none':
        return Authenticator(None)
    return AeadSealer(KEY, cipher=security)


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
        time.sleep(0.001)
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
    counters = tx.engine.counters  # read without the lock: a dict lookup, once per ms
    while sent < args.messages and time.monotonic() < deadline:
        if tx.send('rx', 'bulk', payload) is SubmitResult.QUEUED:
            sent += 1
        else:
            time.sleep(0.001)
    while time.monotonic() < deadline and counters['messages_acked'] < args.messages:
        time.sleep(0.001)
    elapsed = time.monotonic() - start
    tx_cpu = _cpu_s() - cpu0
    links, tx_counters = tx.stats()
    tx.stop()
    rx = parent.recv()
    proc.join(timeout=10)
    good_bytes = rx['bytes']
    gbytes = good_bytes / 1e9
    result = {
        'scenario': 'loopback', 'load_average': round(os.getloadavg()[0], 2),
        'messages': args.messages, 'message_bytes': args.size,
        'datagram_bytes': args.datagram, 'window': args.window,
        'security': getattr(args, 'security', 'hmac'),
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


# -- netns: a real emulated link -------------------------------------------------------------

NETNS_PORT = 47420
NETNS_MSG_BYTES = 65536


def _role(args) -> int:
    """Run one end inside a namespace: 'rx' reports progress, 'tx' sends as told on stdin."""
    me, peer = ('tx', 'rx') if args.role == 'tx' else ('rx', 'tx')
    table = PeerTable(me, [Peer(peer, args.peer_host, NETNS_PORT, args.link_bytes_per_s)],
                      default_rate_bytes_per_s=args.link_bytes_per_s, accept_announced=False)
    config = EngineConfig(robot_id=me, epoch=time.time_ns(), datagram_bytes=args.datagram,
                          window=args.window, dead_after_s=1.0, keepalive_s=0.25,
                          rto_min_s=0.05, max_queued_bytes=256 * 1024 * 1024,
                          max_message_bytes=1024 * 1024)
    engine = Engine(config, table, Authenticator(KEY), time.monotonic(), resolve=resolve_udp)
    transport = Transport(engine, bind_host=args.bind, bind_port=NETNS_PORT)
    transport.start()
    out = sys.stdout
    if args.role == 'rx':
        got = 0
        nbytes = 0
        last_report = 0.0
        while True:
            for delivery in transport.take_deliveries():
                got += 1
                nbytes += len(delivery.data)
            now = time.monotonic()
            if now - last_report >= 0.05:
                out.write(f'P {now:.4f} {got} {nbytes}\n')
                out.flush()
                last_report = now
            time.sleep(0.002)
    # tx: commands on stdin: 'bulk SECONDS' keeps the queue full; 'stream BYTES_PER_S' offers
    # a steady load until 'stop'; 'stats' prints counters.
    import select as _select
    payload = bytes(NETNS_MSG_BYTES)
    submitted = 0
    mode, rate, until = 'idle', 0.0, 0.0
    stream_start, stream_sent = 0.0, 0
    while True:
        readable, _, _ = _select.select([sys.stdin], [], [], 0.001)
        if readable:
            words = sys.stdin.readline().split()
            if not words:
                break
            if words[0] == 'bulk':
                mode, until = 'bulk', time.monotonic() + float(words[1])
            elif words[0] == 'stream':
                mode, rate = 'stream', float(words[1])
                stream_start, stream_sent = time.monotonic(), 0
            elif words[0] == 'stop':
                mode = 'idle'
                out.write(f'SUBMITTED {submitted}\n')
            elif words[0] == 'stats':
                links, counters = transport.stats()
                link = links[0]
                out.write('STATS ' + json.dumps({
                    'connected': link.connected, 'rtt_s': link.rtt_s, 'loss': link.loss,
                    'queued_bytes': link.queued_bytes,
                    'retransmitted': engine.links['rx'].sender.retransmitted,
                    'sent': engine.links['rx'].sender.sent_datagrams,
                    'link_down': counters.get('link_down', 0)}) + '\n')
            out.flush()
        now = time.monotonic()
        if mode == 'bulk':
            if now >= until:
                mode = 'idle'
                out.write(f'SUBMITTED {submitted}\n')
                out.flush()
            elif transport.queued_bytes('rx') < 4 * 1024 * 1024:
                if transport.send('rx', 'bulk', payload) is SubmitResult.QUEUED:
                    submitted += 1
        elif mode == 'stream':
            while stream_sent + NETNS_MSG_BYTES <= (now - stream_start) * rate:
                if transport.send('rx', 'stream', payload) is SubmitResult.QUEUED:
                    submitted += 1
                stream_sent += NETNS_MSG_BYTES
    transport.stop()
    return 0


class _Progress:
    """Receiver progress lines: (time, messages, bytes)."""

    def __init__(self, proc) -> None:  # a netlab.LineProcess
        self.proc = proc
        self.points: list[tuple[float, int, int]] = []

    def pump(self) -> None:
        while not self.proc.lines.empty():
            line = self.proc.lines.get()
            if line.startswith('P '):
                _, t, n, b = line.split()
                self.points.append((float(t), int(n), int(b)))

    def latest(self) -> tuple[float, int, int]:
        self.pump()
        return self.points[-1] if self.points else (0.0, 0, 0)

    def wait_count(self, count: int, timeout: float) -> float | None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.pump()
            for t, n, _ in self.points:
                if n >= count:
                    return t
            time.sleep(0.02)
        return None


def _netns_pair(lab, rate_bit_s: float, loss: float, args):
    import subprocess

    import netlab
    a, b = lab.add_host('tx'), lab.add_host('rx')
    link = lab.connect(a, b, rate_bit_s=rate_bit_s, loss=loss)
    # Our buckets count IP+UDP bytes; tbf also counts the 14-byte Ethernet header.
    link_bytes = rate_bit_s / 8 * 0.975
    base = [sys.executable, str(Path(__file__).resolve()), 'netns', '--datagram',
            str(args.datagram), '--window', str(args.window), '--link-bytes-per-s',
            str(link_bytes)]
    popen = dict(stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                 text=True, env=dict(os.environ, PYTHONUNBUFFERED='1'))
    rx = netlab.LineProcess(b.popen(base + ['--role', 'rx', '--bind', link.addr_b,
                                            '--peer-host', link.addr_a], **popen))
    tx = netlab.LineProcess(a.popen(base + ['--role', 'tx', '--bind', link.addr_a,
                                            '--peer-host', link.addr_b], **popen))
    return link, tx, rx


def bench_netns_goodput(args, rate_bit_s: float, loss: float, seconds: float) -> dict:
    """Keep the sender's queue full for `seconds`; goodput over the steady part."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
    import netlab
    with netlab.NetLab() as lab:
        link, tx, rx = _netns_pair(lab, rate_bit_s, loss, args)
        progress = _Progress(rx)
        time.sleep(1.0)
        tx.send(f'bulk {seconds}')
        submitted = int(tx.wait_for('SUBMITTED', seconds + 30).split()[1])
        progress.wait_count(submitted, 60)
        tx.send('stats')
        stats = json.loads(tx.wait_for('STATS', 10)[6:])
        # Completion instants (the first report of each new count), steady part only.
        steps = []
        for t, n, b in progress.points:
            if n > 0 and (not steps or n > steps[-1][1]):
                steps.append((t, n, b))
        t0 = steps[0][0] + 1.0
        window = [p for p in steps if t0 <= p[0] <= steps[0][0] + seconds]
        (ta, _, ba), (tb, _, bb) = window[0], window[-1]
        goodput = (bb - ba) / (tb - ta)
        points = steps
        target = 0.85 * (1 - loss) * rate_bit_s / 8
        return {'scenario': 'netns_goodput', 'rate_mbit_s': rate_bit_s / 1e6, 'loss': loss,
                'goodput_mbit_s': round(goodput * 8 / 1e6, 3),
                'fraction_of_1_minus_loss_rate': round(goodput / ((1 - loss) * rate_bit_s / 8),
                                                       3),
                'target_mbit_s': round(target * 8 / 1e6, 3), 'pass': goodput >= target,
                'delivered_messages': points[-1][1], 'submitted_messages': submitted,
                'retransmitted': stats['retransmitted'], 'sent_datagrams': stats['sent'],
                'rtt_ms': round(stats['rtt_s'] * 1000, 1)}


def bench_netns_outage(args, rate_bit_s: float, loss: float, outage_s: float) -> dict:
    """Stream at half the link; cut for outage_s; after heal stop the stream and time the drain."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
    import netlab
    with netlab.NetLab() as lab:
        link, tx, rx = _netns_pair(lab, rate_bit_s, loss, args)
        progress = _Progress(rx)
        time.sleep(1.0)
        offered = 0.5 * (1 - loss) * rate_bit_s / 8
        tx.send(f'stream {offered}')
        time.sleep(5.0)
        link.cut()
        time.sleep(outage_s)
        _, delivered_at_heal, bytes_at_heal = progress.latest()
        tx.send('stop')
        link.heal()
        healed = time.monotonic()
        submitted = int(tx.wait_for('SUBMITTED', 10).split()[1])
        backlog = (submitted - delivered_at_heal) * NETNS_MSG_BYTES
        done_at = progress.wait_count(submitted, 120)
        tx.send('stats')
        stats = json.loads(tx.wait_for('STATS', 10)[6:])
        drain = (done_at - healed) if done_at is not None else float('inf')
        ideal = backlog / ((1 - loss) * rate_bit_s / 8)
        return {'scenario': 'netns_outage', 'rate_mbit_s': rate_bit_s / 1e6, 'loss': loss,
                'outage_s': outage_s, 'backlog_bytes': backlog,
                'drain_s': round(drain, 2), 'ideal_s': round(ideal, 2),
                'ratio_to_ideal': round(drain / ideal, 3) if ideal else None,
                'pass': drain <= 1.25 * ideal, 'delivered': progress.latest()[1],
                'submitted': submitted, 'link_down_events': stats['link_down'],
                'retransmitted': stats['retransmitted']}


def bench_netns(args) -> list[dict]:
    """Every netns scenario of issue 4."""
    results = []
    for rate in (2e6, 20e6):
        for loss in (0.05, 0.10, 0.20):
            # At 2 Mbit/s a 64 KiB message takes ~0.3 s: run longer so the quantum is small.
            seconds = args.seconds * (2.5 if rate < 5e6 else 1.0)
            results.append(bench_netns_goodput(args, rate, loss, seconds))
    for rate, loss in ((2e6, 0.10), (20e6, 0.05)):
        results.append(bench_netns_outage(args, rate, loss, 20.0))
    return results


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('what', nargs='?', default='all',
                        choices=['loopback', 'shares', 'netns', 'all'])
    parser.add_argument('--messages', type=int, default=200)
    parser.add_argument('--size', type=int, default=1_000_000)
    parser.add_argument('--datagram', type=int, default=1200)
    parser.add_argument('--window', type=int, default=2048)
    parser.add_argument('--timeout', type=float, default=120.0)
    parser.add_argument('--json', action='store_true')
    parser.add_argument('--seconds', type=float, default=10.0,
                        help='netns bulk transfer duration per case')
    parser.add_argument('--role', choices=['tx', 'rx'], help=argparse.SUPPRESS)
    parser.add_argument('--bind', help=argparse.SUPPRESS)
    parser.add_argument('--peer-host', help=argparse.SUPPRESS)
    parser.add_argument('--link-bytes-per-s', type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role:
        return _role(args)
    results = []
    if args.what in ('loopback', 'all'):
        results.append(bench_loopback(args))
    if args.what in ('shares', 'all'):
        results.append(bench_shares(args))
    if args.what == 'netns' or (args.what == 'all' and os.geteuid() == 0):
        results += bench_netns(args)
    for result in results:
        if args.json:
            print(json.dumps(result))
            continue
        if result['scenario'] == 'loopback':
            print(f"loopback (load average {result['load_average']}): "
                  f"{result['delivered']}/{result['messages']} x "
                  f"{result['message_bytes']} B, datagram {result['datagram_bytes']} B, auth on: "
                  f"{result['goodput_mbit_s']} Mbit/s goodput, "
                  f"{result['cpu_s_per_gb']} CPU s/GB (tx {result['cpu_s_per_gb_sender']}, "
                  f"rx {result['cpu_s_per_gb_receiver']}), rtt {result['rtt_ms']} ms, "
                  f"retransmitted {result['retransmitted']}, rx drops {result['rx_drops']}, "
                  f"tx socket {result['tx_socket']}")
        elif result['scenario'] == 'netns_goodput':
            print(f"netns goodput {result['rate_mbit_s']:g} Mbit/s, loss {result['loss']:.0%} "
                  f"each way: {result['goodput_mbit_s']} Mbit/s = "
                  f"{result['fraction_of_1_minus_loss_rate']} x (1-loss) x rate (target 0.85): "
                  f"{'PASS' if result['pass'] else 'FAIL'}; rtt {result['rtt_ms']} ms, "
                  f"retransmitted {result['retransmitted']}/{result['sent_datagrams']}")
        elif result['scenario'] == 'netns_outage':
            print(f"netns outage {result['outage_s']:g} s at {result['rate_mbit_s']:g} Mbit/s, "
                  f"loss {result['loss']:.0%}: backlog {result['backlog_bytes']} B drained in "
                  f"{result['drain_s']} s, ideal {result['ideal_s']} s, ratio "
                  f"{result['ratio_to_ideal']} (limit 1.25): "
                  f"{'PASS' if result['pass'] else 'FAIL'}; delivered "
                  f"{result['delivered']}/{result['submitted']}")
        else:
            print(f"shares on a {result['link_bytes_per_s']:.0f} B/s link:")
            for topic, row in result['topics'].items():
                print(f"  {topic:10s} allocation {row['allocation_bytes_per_s']:9.0f} B/s  "
                      f"measured {row['measured_bytes_per_s']:9.0f} B/s  "
                      f"error {row['error_pct']:+.2f} %")
    return 0


if __name__ == '__main__':
    sys.exit(main())
