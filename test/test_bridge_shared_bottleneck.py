"""
Real bridge nodes on a shared channel: three robots through one bottleneck into the base.

A star lab (netlab switch): the switch's port towards the base is shaped to BOTTLENECK_BIT_S
with tbf; every robot's budget is its own port's rate, eight times its fair share of the
bottleneck, and nobody is told the bottleneck; 10 % of what arrives at every host is dropped.
Each namespace runs one process with a real `mm_bridge` node and a driver node (this file,
run with --robot ...). The robots' link_status must report a path rate near their share of
the bottleneck, not their budget, and the base must get every message exactly once.
"""

from __future__ import annotations

import argparse
from collections import Counter
import os
from pathlib import Path
import queue
import statistics
import subprocess
import sys
import threading
import time

HERE = Path(__file__).resolve().parent
ROBOTS = 3
COUNT = 150
SIZE = 6000
BOTTLENECK_BIT_S = 2e6
ROBOT_BIT_S = 16e6
LOSS = 0.1
DEADLINE_S = 40.0
PORT = 47440


def _payload(robot: int, seq: int) -> bytes:
    return (robot * 100000 + seq).to_bytes(4, 'big') * (SIZE // 4)


def _reader(name: str, stream, lines: queue.Queue) -> None:
    for line in stream:
        lines.put((name, line.rstrip('\n')))


def _env() -> dict:
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '41'),
                FASTDDS_BUILTIN_TRANSPORTS='UDPv4', PYTHONUNBUFFERED='1')


def _start(host, name: str, bind: str, key, rate: float, *extra: str) -> subprocess.Popen:
    return host.popen([sys.executable, __file__, '--robot', name, '--bind', bind, '--key',
                       str(key), '--rate', str(rate), *extra],
                      env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_robots_converge_to_a_bottleneck_they_were_not_told(tmp_path):
    import netlab
    netlab.require_root()
    key = tmp_path / 'key'
    key.write_text('5a' * 32)
    budget = ROBOT_BIT_S / 8 * 0.975
    fair = BOTTLENECK_BIT_S / 8 / ROBOTS
    lines: queue.Queue = queue.Queue()
    with netlab.NetLab() as lab:
        switch = lab.add_switch('sw')
        base = lab.add_host('base')
        base_port = lab.attach(base, switch, loss=LOSS)
        base_port.set_rate(BOTTLENECK_BIT_S, towards_host=True, from_host=False)
        ports = [lab.attach(lab.add_host(f'r{i}'), switch, rate_bit_s=ROBOT_BIT_S, loss=LOSS)
                 for i in range(ROBOTS)]
        peers = [arg for i, p in enumerate(ports) for arg in ('--peer', f'r{i}={p.addr}')]
        procs = {'base': _start(base, 'base', base_port.addr, key, budget, '--receive',
                                *peers)}
        for i, port in enumerate(ports):
            procs[f'r{i}'] = _start(port.host, f'r{i}', port.addr, key, budget,
                                    '--peer', f'base={base_port.addr}', '--send-to', 'base')
        for name, proc in procs.items():
            threading.Thread(target=_reader, args=(name, proc.stdout, lines),
                             daemon=True).start()
        got: Counter = Counter()
        bad: list[str] = []
        rates: dict[str, list[float]] = {f'r{i}': [] for i in range(ROBOTS)}
        log: list[str] = []
        end = time.monotonic() + DEADLINE_S
        while time.monotonic() < end and len(got) < ROBOTS * COUNT:
            try:
                name, line = lines.get(timeout=0.1)
            except queue.Empty:
                continue
            log.append(f'{name}: {line}')
            if line.startswith('GOT '):
                got[int(line.split()[1])] += 1
            elif line.startswith('BAD '):
                bad.append(line)
            elif line.startswith('STATUS peer=base') and 'queued=0 ' not in line:
                fields = dict(item.split('=') for item in line.split()[1:])
                if fields['connected'] == 'True':
                    rates[name].append(float(fields['path_rate']))
        context = '\n' + '\n'.join(log[-30:])
        assert not bad, bad
        assert len(got) == ROBOTS * COUNT, f'{len(got)} of {ROBOTS * COUNT} arrived' + context
        assert all(n == 1 for n in got.values()), 'delivered twice' + context
        for name, seen in rates.items():
            # Reports while the robot had a backlog: its estimate, against its share of the
            # bottleneck (generous: the share moves as the others finish) and the budget.
            assert len(seen) >= 2, f'{name} reported no rate while sending' + context
            typical = statistics.median(seen)
            assert typical < 0.35 * budget, (name, typical, budget, seen)
            assert 0.3 * fair < typical < 3.0 * fair, (name, typical, fair, seen)


def _role_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('--robot', required=True)
    parser.add_argument('--bind', required=True)
    parser.add_argument('--peer', action='append', default=[], help='NAME=HOST')
    parser.add_argument('--send-to', default='')
    parser.add_argument('--receive', action='store_true')
    parser.add_argument('--key', required=True)
    parser.add_argument('--rate', type=float, required=True)
    args = parser.parse_args(argv)
    sys.path.insert(0, str(HERE.parent / 'achord_mm_bridge'))
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from achord_common import qos
    from achord_mm_bridge.node import BridgeNode
    from achord_msgs.msg import Envelope, LinkStatus

    me = args.robot
    params = {'robot_id': me, 'bind_host': args.bind, 'bind_port': PORT, 'key_file': args.key,
              'announce_period_s': 0.0, 'default_codec': 'none', 'status_period_s': 0.5,
              'path_rate_control': True, 'peer_ids': []}
    for item in args.peer:
        name, host = item.split('=')
        params['peer_ids'].append(name)
        params.update({f'peers.{name}.host': host, f'peers.{name}.port': PORT,
                       f'peers.{name}.rate_bytes_per_s': args.rate})
    context = rclpy.Context()
    rclpy.init(context=context)
    bridge = BridgeNode(context=context, namespace='/' + me,
                        parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    driver = rclpy.create_node('driver', namespace='/' + me, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(bridge)
    executor.add_node(driver)

    def on_status(msg: LinkStatus) -> None:
        for p in msg.peers:
            print(f'STATUS peer={p.peer} connected={p.connected} queued={p.queued_bytes} '
                  f'path_rate={p.path_rate_bytes_per_s:.0f} budget={p.budget_bytes_per_s:.0f} '
                  f'min_rtt={p.min_rtt_s:.4f} loss={p.loss:.3f}', flush=True)

    driver.create_subscription(LinkStatus, 'link_status', on_status, qos.STATUS)
    if args.receive:
        def on_envelope(env: Envelope) -> None:
            robot = int(env.source[1:])
            ok = bytes(env.payload) == _payload(robot, env.seq)
            print(f'GOT {robot * 100000 + env.seq}' if ok else f'BAD {env.seq}', flush=True)
        driver.create_subscription(Envelope, 'achord/inbox', on_envelope, qos.TRANSPORT)
    if args.send_to:
        robot = int(me[1:])
        outbox = driver.create_publisher(Envelope, 'achord/outbox', qos.TRANSPORT)
        end = time.monotonic() + 20
        while outbox.get_subscription_count() == 0 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        for seq in range(1, COUNT + 1):
            outbox.publish(Envelope(source=me, destination=args.send_to, topic='artifacts',
                                    type_name='std_msgs/msg/String', data_class=2, seq=seq,
                                    codec=0, raw_size=SIZE, payload=_payload(robot, seq)))
        print('SENT all', flush=True)
    try:
        while context.ok():
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        bridge.destroy_node()
        driver.destroy_node()
        context.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(_role_main(sys.argv[1:]))
