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

Case `ros2` carries the same load as plain ROS 2 reliable QoS instead, in the same lab: in
each robot a probe publisher (test/netlab.py's probe, as bench_vs_dds.py's `ros2` system:
UInt8MultiArray, reliable + transient local + keep all, Fast DDS forced onto UDPv4, no shared
memory, discovery by multicast across the switch, domain 61) publishes its messages while its
port is cut; the base's probe subscriber counts them per robot. DDS has no retransmission
counter the bench can read: `wire_per_payload` (bytes every robot sent after the heal over
the payload delivered) stands in; the cases of the bridge print it too.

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
       [--cases own,fair,ros2]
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
sys.path.insert(0, str(ROOT / 'achord_common'))  # the bridge imports it
sys.path.insert(0, str(ROOT / 'test'))

PORT = 47430
DOMAIN_ROS2 = 61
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
                'timeouts': link.timeouts,
                'resync': counters.get('resync_retransmissions', 0),
                'send_errors': sum(v for k, v in counters.items()
                                   if k.startswith('send_error_')),
                'paused': {k: v for k, v in counters.items() if k.startswith('send_paused')},
            }) + '\n')
        out.flush()
    transport.stop()
    return 0


def _star(lab, args) -> tuple:
    """Build the star: base and robots on one switch; return base, its port, robots, ports."""
    switch = lab.add_switch('sw')
    base = lab.add_host('base')
    base_port = lab.attach(base, switch, loss=args.loss)
    # The bottleneck: the switch's port towards the base.
    base_port.set_rate(args.bottleneck_mbit * 1e6, towards_host=True, from_host=False)
    robots, ports = [], []
    for i in range(args.robots):
        host = lab.add_host(f'r{i}')
        ports.append(lab.attach(host, switch, rate_bit_s=args.robot_mbit * 1e6,
                                loss=args.loss))
        robots.append(host)
    return base, base_port, robots, ports


def _sent_bytes(ports) -> int:
    """Bytes the robots have sent into the switch (tx of each robot's own end)."""
    import netlab
    return sum(netlab.dev_bytes(p.host, p.dev_host)[1] for p in ports)


def _jain(goodputs: list[float]) -> float:
    return sum(goodputs) ** 2 / (len(goodputs) * sum(g * g for g in goodputs) or 1.0)


def run_case(args, *, budget: float, path_rate: bool) -> dict:
    """One star run: cut, queue, heal all, drain; return the figures."""
    import netlab
    n = args.robots
    bottleneck = args.bottleneck_mbit * 1e6 / 8
    count = args.per_robot_bytes // args.size
    with netlab.NetLab() as lab:
        base, base_port, robots, ports = _star(lab, args)

        def port_drops() -> int:
            return netlab.qdisc_drops(base_port.switch.host, base_port.dev_switch)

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
        sent0 = _sent_bytes(ports)
        drops0 = port_drops()
        for port in ports:
            port.heal()
        healed = time.monotonic()
        got: dict[tuple[str, int], int] = {}
        last: dict[str, float] = {}
        end = healed + args.timeout
        want = n * count
        ideal = want * _wire_per_message(args.size) / ((1 - args.loss) * bottleneck)
        middle: list[dict] = []
        drops_by_s: list[int] = []
        while time.monotonic() < end and len(got) < want:
            if time.monotonic() >= healed + len(drops_by_s) + 1:
                drops_by_s.append(port_drops() - drops0 - sum(drops_by_s))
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
        sent1 = _sent_bytes(ports)
        drops1 = port_drops()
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
    jain = _jain(goodputs)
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
        'wire_per_payload': round((sent1 - sent0) / max(1, len(got) * args.size), 3),
        'mid_drain_path_rate_over_fair_share': [round(s['path_rate'] / fair, 2)
                                                for s in middle],
        'spurious': sum(s['spurious'] for s in stats),
        'rto_backoffs': sum(s['backoffs'] for s in stats),
        'rate_decreases': sum(s['decreases'] for s in stats),
        'send_errors': sum(s['send_errors'] for s in stats),
        # Where the retransmissions come from: RTO expiries, and the resync after the heal
        # (everything unacknowledged when the cut was found goes again at the first ACK).
        'rto_expiries': sum(s['timeouts'] for s in stats),
        'resync_retransmissions': sum(s['resync'] for s in stats),
        'new_datagrams': new,
        # Tail drops at the shared port (towards the base) during the drain.
        'bottleneck_drops': drops1 - drops0,
        'bottleneck_drops_by_s': drops_by_s,
    }


def run_ros2(args) -> dict:
    """
    The same star and load as plain ROS 2 reliable QoS: probes of test/netlab.py as in
    bench_vs_dds.py's `ros2` system; partial figures (and drain None) on timeout.
    """
    import netlab
    n = args.robots
    bottleneck = args.bottleneck_mbit * 1e6 / 8
    count = args.per_robot_bytes // args.size
    want = n * count
    ideal = want * _wire_per_message(args.size) / ((1 - args.loss) * bottleneck)
    env = netlab.ros_env(DOMAIN_ROS2, across_hosts=True)
    # The probe's QoS profiles come from achord_common: from source, as the bridge above.
    env['PYTHONPATH'] = os.pathsep.join(
        [str(ROOT / 'achord_common'), *filter(None, [env.get('PYTHONPATH')])])
    topics = [f'/r{i}/bulk' for i in range(n)]
    with netlab.NetLab() as lab:
        base, base_port, robots, ports = _star(lab, args)
        for host, port in [(base, base_port), *zip(robots, ports)]:
            netlab.add_multicast_route(host, port.dev_host)
        sink = netlab.Probe(base, {'name': 'sink', 'namespace': '/base', 'subscribe': [
            {'topic': t, 'qos': 'reliable-keep-all'} for t in topics]}, env)
        # hold_at 0: matched, then wait for 'go' (sent once the ports are cut).
        sources = [netlab.Probe(host, {'name': 'source', 'namespace': f'/r{i}', 'publish': [
            {'topic': 'bulk', 'qos': 'reliable-keep-all', 'count': count, 'rate_hz': 1000.0,
             'size': args.size, 'match_timeout_s': 60.0, 'hold_at': 0}]}, env)
            for i, host in enumerate(robots)]
        try:
            if not netlab.wait_until(lambda: all(p.matched.get('bulk') and 'bulk' in p.held
                                                 for p in sources), 90.0):
                raise RuntimeError('ros2: publishers never matched: '
                                   + ' '.join(str(p.other[-3:]) for p in sources))
            time.sleep(1.5)
            for port in ports:
                port.cut()
            for probe in sources:
                probe.resume_publishing()
            if not netlab.wait_until(lambda: all('bulk' in p.done for p in sources), 30.0):
                raise RuntimeError('ros2: publishers did not finish while cut')
            published = sum(p.done['bulk'] for p in sources)
            time.sleep(1.0)
            sent0 = _sent_bytes(ports)
            for host, port in zip(robots, ports):
                port.heal()
                netlab.add_multicast_route(host, port.dev_host)
            healed_ns = time.time_ns()

            def unique() -> int:
                return sum(len(set(sink.seqs(t))) for t in topics)
            netlab.wait_until(lambda: unique() >= want, args.timeout, poll_s=0.05)
            sent1 = _sent_bytes(ports)
            time.sleep(1.0)  # late duplicates
            rows = {t: sink.rows(t) for t in topics}
        finally:
            sink.close()
            for probe in sources:
                probe.close()
    delivered = dupes = corrupt = 0
    goodputs, lasts = [], []
    for t in topics:
        first: dict[int, int] = {}
        for seq, _sent, recv, ok, _size in rows[t]:
            if seq in first:
                dupes += 1
            elif 1 <= seq <= count:
                first[seq] = recv
                corrupt += not ok
        delivered += len(first)
        last = max(first.values(), default=healed_ns)
        lasts.append(last)
        goodputs.append(len(first) * args.size / max(1e-9, (last - healed_ns) / 1e9))
    done = delivered == want
    drained = (max(lasts) - healed_ns) / 1e9 if done else None
    return {
        'budget': 'plain ROS 2 reliable (no budget)', 'path_rate_control': None,
        'delivered': delivered, 'expected': want, 'published': published,
        'exactly_once': done and dupes == 0, 'duplicates': dupes, 'corrupt': corrupt,
        'drain_s': None if drained is None else round(drained, 2), 'ideal_s': round(ideal, 2),
        'drain_ratio': None if drained is None else round(drained / ideal, 3),
        'timeout_s': None if done else args.timeout,
        'retx_per_new': None,  # DDS does not say; see wire_per_payload
        'loss_over_1_minus_loss': round(args.loss / (1 - args.loss), 3),
        'jain': round(_jain(goodputs), 3), 'jain_of_partial': not done,
        'delivered_per_robot': [len(set(s for s, *_ in rows[t])) for t in topics],
        'wire_per_payload': round((sent1 - sent0) / max(1, delivered * args.size), 3),
        'domain_id': DOMAIN_ROS2,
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
                        help='comma list of own|fair[-off] (-off: path_rate_control false) '
                             'and ros2 (plain ROS 2 reliable, the same load)')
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
        if name == 'ros2':
            try:
                result = run_ros2(args)
            except Exception as error:  # noqa: B902 - report it beside the other cases
                result = {'case': 'ros2', 'error': repr(error)}
        else:
            result = run_case(args, budget=own if name == 'own' else fair,
                              path_rate=not off)
        if args.json:
            print(json.dumps(result), flush=True)
        else:
            print(' '.join(f'{k}={v}' for k, v in result.items()), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
