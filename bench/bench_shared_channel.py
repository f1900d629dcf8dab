#!/usr/bin/env python3
"""
The MM bridge on a shared channel: N robots through one bottleneck into the base (root).

A star lab (test/netlab.py): N robots and the base on one Linux bridge; tbf on the switch
port towards the base is the shared bottleneck (`--bottleneck-mbit`), each robot's own port
runs at `--robot-mbit` both ways, and nft drops `--loss` of what arrives at every host (a
lost frame used its airtime). The senders are not told the bottleneck. Every robot's port is
cut, each robot queues `--per-robot-bytes` for the base, then all ports heal at once; the
run ends when the base has every message. Bridge transports (engine + UDP socket, no rclpy),
HMAC on, one process per host.

Printed per case (budgets at each robot's own rate and at the fair share; with
`path_rate_control` on, and off as the previous behaviour):
  exactly_once   every message delivered, none twice
  drain_ratio    drain time / ideal, ideal = all bytes on the wire / ((1 - loss) x bottleneck)
  retx_per_new   retransmitted datagrams per new datagram, beside loss / (1 - loss)
  jain           Jain fairness of per-robot goodput (bytes / time to its last message)
  mid_drain_path_rate_over_fair_share
                 each robot's path-rate estimate halfway through the ideal drain time,
                 over its fair share of the bottleneck (wire bytes)

Usage: sudo python3 bench/bench_shared_channel.py [--robots 4] [--loss 0.1] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import queue
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'achord_mm_bridge'))
sys.path.insert(0, str(ROOT / 'test'))

PORT = 47430
KEY = bytes(range(32))
ETH = 14  # tbf counts the Ethernet header, our buckets IP + UDP
DATAGRAM = 1200  # default datagram_bytes


def _wire_per_message(size: int) -> float:
    """Return the wire bytes one message costs at best: its segment, packed datagrams."""
    from achord_mm_bridge.framing import DATA_HEADER_BYTES, segment_header_bytes, TAG_BYTES
    room = DATAGRAM - DATA_HEADER_BYTES - TAG_BYTES  # segment bytes per full datagram
    segment = size + segment_header_bytes(size, 0, size)
    return segment * DATAGRAM / room + segment / room * (28 + ETH)


def _role(args) -> int:
    """Run one host: 'base' prints GOT robot seq; a robot queues and reports on stdin."""
    from achord_mm_bridge.auth import Authenticator
    from achord_mm_bridge.engine import Engine, SubmitResult
    from achord_mm_bridge.engine_config import EngineConfig
    from achord_mm_bridge.peers import Peer, PeerTable
    from achord_mm_bridge.transport import resolve_udp, Transport

    peers = []
    for item in args.peer:
        name, host = item.split('=')
        peers.append(Peer(name, host, PORT, args.budget))
    table = PeerTable(args.name, peers, default_rate_bytes_per_s=args.budget,
                      accept_announced=False)
    config = EngineConfig(robot_id=args.name, epoch=time.time_ns(), dead_after_s=2.0,
                          keepalive_s=0.25, max_queued_bytes=64 * 1024 * 1024,
                          path_rate_control=not args.no_path_rate)
    engine = Engine(config, table, Authenticator(KEY), time.monotonic(), resolve=resolve_udp)
    transport = Transport(engine, bind_host=args.bind, bind_port=PORT)
    transport.start()
    out = sys.stdout
    if args.name == 'base':
        while True:
            for d in transport.take_deliveries():
                robot, seq = d.data[:8].decode().strip(), int.from_bytes(d.data[8:12], 'big')
                out.write(f'GOT {robot} {seq} {len(d.data)}\n')
            out.flush()
            time.sleep(0.005)
    for line in sys.stdin:
        words = line.split()
        if not words:
            break
        if words[0] == 'load':
            count, size = int(words[1]), int(words[2])
            for seq in range(count):
                data = args.name.encode().ljust(8) + seq.to_bytes(4, 'big')
                data += bytes(size - len(data))
                assert transport.send('base', 'bulk', data) is SubmitResult.QUEUED
            out.write('LOADED\n')
        elif words[0] == 'stats':
            links, counters = transport.stats()
            link = links[0]
            out.write('STATS ' + json.dumps({
                'sent': link.sent_datagrams, 'retransmitted': link.retransmitted,
                'path_rate': link.path_rate_bytes_per_s, 'budget': link.budget_bytes_per_s,
                'min_rtt_s': link.min_rtt_s, 'rtt_s': link.rtt_s,
                'spurious': link.spurious_retransmissions, 'backoffs': link.rto_backoffs,
                'decreases': link.rate_decreases, 'loss': link.loss,
                'send_errors': sum(v for k, v in counters.items()
                                   if k.startswith('send_error_')),
                'paused': {k: v for k, v in counters.items() if k.startswith('send_paused')},
            }) + '\n')
        out.flush()
    transport.stop()
    return 0


def run_case(args, *, budget: float, path_rate: bool) -> dict:
    """One star run: cut, queue, heal all, drain; return the figures."""
    import netlab
    n = args.robots
    bottleneck = args.bottleneck_mbit * 1e6 / 8
    count = args.per_robot_bytes // args.size
    with netlab.NetLab() as lab:
        switch = lab.add_switch('sw')
        base = lab.add_host('base')
        base_port = lab.attach(base, switch, loss=args.loss)
        # The bottleneck: the switch's port towards the base.
        base_port.set_rate(args.bottleneck_mbit * 1e6, towards_host=True, from_host=False)
        robots, ports = [], []
        for i in range(n):
            host = lab.add_host(f'r{i}')
            ports.append(lab.attach(host, switch, rate_bit_s=args.robot_mbit * 1e6,
                                    loss=args.loss))
            robots.append(host)
        common = [sys.executable, str(Path(__file__).resolve()), '--budget', str(budget)]
        if not path_rate:
            common.append('--no-path-rate')
        popen = dict(stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                     text=True, env=dict(os.environ, PYTHONUNBUFFERED='1'))
        base_proc = netlab.LineProcess(base.popen(
            common + ['--role', '--name', 'base', '--bind', base_port.addr]
            + [arg for i, p in enumerate(ports) for arg in ('--peer', f'r{i}={p.addr}')],
            **popen))
        procs = [netlab.LineProcess(h.popen(
                     common + ['--role', '--name', f'r{i}', '--bind', ports[i].addr,
                               '--peer', f'base={base_port.addr}'], **popen))
                 for i, h in enumerate(robots)]
        time.sleep(1.5)
        for port in ports:
            port.cut()
        for proc in procs:
            proc.send(f'load {count} {args.size}')
        for proc in procs:
            proc.wait_for('LOADED', 30)
        time.sleep(1.0)
        for port in ports:
            port.heal()
        healed = time.monotonic()
        got: dict[tuple[str, int], int] = {}
        last: dict[str, float] = {}
        end = healed + args.timeout
        want = n * count
        ideal = want * _wire_per_message(args.size) / ((1 - args.loss) * bottleneck)
        middle: list[dict] = []
        while time.monotonic() < end and len(got) < want:
            if not middle and time.monotonic() >= healed + ideal / 2:
                for proc in procs:
                    proc.send('stats')
                middle = [json.loads(proc.wait_for('STATS', 10)[6:]) for proc in procs]
            try:
                line = base_proc.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            if line.startswith('GOT '):
                _, robot, seq, _size = line.split()
                key = (robot, int(seq))
                got[key] = got.get(key, 0) + 1
                last[robot] = time.monotonic()
        drained = time.monotonic() - healed
        time.sleep(1.0)
        while not base_proc.lines.empty():
            line = base_proc.lines.get()
            if line.startswith('GOT '):
                _, robot, seq, _size = line.split()
                got[(robot, int(seq))] = got.get((robot, int(seq)), 0) + 1
        stats = []
        for proc in procs:
            proc.send('stats')
            stats.append(json.loads(proc.wait_for('STATS', 10)[6:]))
    new = sum(s['sent'] for s in stats)
    retx = sum(s['retransmitted'] for s in stats)
    goodputs = [args.per_robot_bytes / max(1e-9, last.get(f'r{i}', healed + drained) - healed)
                for i in range(n)]
    jain = sum(goodputs) ** 2 / (n * sum(g * g for g in goodputs))
    fair = bottleneck / n
    return {
        'budget': 'own rate' if budget > 1.5 * fair else 'fair share',
        'path_rate_control': path_rate, 'budget_bytes_per_s': round(budget),
        'delivered': len(got), 'expected': want,
        'exactly_once': len(got) == want and all(v == 1 for v in got.values()),
        'duplicates': sum(v - 1 for v in got.values()),
        'drain_s': round(drained, 2), 'ideal_s': round(ideal, 2),
        'drain_ratio': round(drained / ideal, 3),
        'retx_per_new': round(retx / max(1, new), 3),
        'loss_over_1_minus_loss': round(args.loss / (1 - args.loss), 3),
        'jain': round(jain, 3),
        'mid_drain_path_rate_over_fair_share': [round(s['path_rate'] / fair, 2)
                                                for s in middle],
        'spurious': sum(s['spurious'] for s in stats),
        'rto_backoffs': sum(s['backoffs'] for s in stats),
        'rate_decreases': sum(s['decreases'] for s in stats),
        'send_errors': sum(s['send_errors'] for s in stats),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--robots', type=int, default=4)
    parser.add_argument('--loss', type=float, default=0.1)
    parser.add_argument('--bottleneck-mbit', type=float, default=2.0)
    parser.add_argument('--robot-mbit', type=float, default=8.0)
    parser.add_argument('--per-robot-bytes', type=int, default=400_000)
    parser.add_argument('--size', type=int, default=4000)
    parser.add_argument('--timeout', type=float, default=120.0)
    parser.add_argument('--cases', default='own,fair,own-off,fair-off',
                        help='comma list of own|fair[-off] (-off: path_rate_control false)')
    parser.add_argument('--json', action='store_true')
    parser.add_argument('--role', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--name', help=argparse.SUPPRESS)
    parser.add_argument('--bind', help=argparse.SUPPRESS)
    parser.add_argument('--peer', action='append', default=[], help=argparse.SUPPRESS)
    parser.add_argument('--budget', type=float, default=1e6, help=argparse.SUPPRESS)
    parser.add_argument('--no-path-rate', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role:
        return _role(args)
    import netlab
    netlab.require_root()
    own = args.robot_mbit * 1e6 / 8 * 0.975
    fair = args.bottleneck_mbit * 1e6 / 8 * 0.975 / args.robots
    print(f'# {args.robots} robots, bottleneck {args.bottleneck_mbit} Mbit/s at the base port, '
          f'robot ports {args.robot_mbit} Mbit/s, loss {args.loss} on arrival everywhere, '
          f'{args.per_robot_bytes} B per robot in {args.size} B messages')
    for case in args.cases.split(','):
        name, _, off = case.partition('-')
        result = run_case(args, budget=own if name == 'own' else fair, path_rate=not off)
        if args.json:
            print(json.dumps(result), flush=True)
        else:
            print(' '.join(f'{k}={v}' for k, v in result.items()), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
