"""
Real bridge nodes on a shared channel: three robots through one bottleneck into the base.

A star lab (netlab switch): the switch's port towards the base is shaped to BOTTLENECK_BIT_S
with tbf; every robot's budget is its own port's rate, eight times its fair share of the
bottleneck, and nobody is told the bottleneck; 10 % of what arrives at every host is dropped.
Each namespace runs one process with a real `mm_bridge` node and a driver node
(`bridge_role.py`). The robots' link_status must report a path rate near their share of
the bottleneck, not their budget, and the base must get every message exactly once.
"""

from __future__ import annotations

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


def _reader(name: str, stream, lines: queue.Queue) -> None:
    for line in stream:
        lines.put((name, line.rstrip('\n')))


def _env() -> dict:
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '41'),
                FASTDDS_BUILTIN_TRANSPORTS='UDPv4', PYTHONUNBUFFERED='1')


def _start(host, name: str, bind: str, key, rate: float, *extra: str) -> subprocess.Popen:
    return host.popen([sys.executable, str(HERE / 'bridge_role.py'), '--robot', name,
                       '--bind', bind, '--port', str(PORT), '--key', str(key),
                       '--rate', str(rate), '--count', str(COUNT), '--size', str(SIZE),
                       '--param', 'status_period_s=0.5',  # path_rate_control: the default
                       *extra],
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
                _, source, seq = line.split()
                got[(source, int(seq))] += 1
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
