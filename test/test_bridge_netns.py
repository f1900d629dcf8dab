"""
Real bridge nodes in network namespaces: a cut mid-transfer loses nothing, twice nothing.

Links are shaped as DESIGN.md section 6 says (tbf rate on egress, nft random drop on
arrival). Each namespace runs one process holding a real `mm_bridge` node and a small driver
node (`bridge_role.py`); DDS stays on each namespace's loopback, so the
only way across is the bridges' UDP over the emulated links. Two hosts, then a chain of three
where the middle bridge relays.
"""

from __future__ import annotations

from collections import Counter
import os
from pathlib import Path
import queue
import subprocess
import sys
import threading
import time

HERE = Path(__file__).resolve().parent
COUNT = 200
SIZE = 30_000
RATE_BIT_S = 8e6
LOSS = 0.05
CUT_S = 3.0
DEADLINE_S = 55.0
PORT = 47410


# -- the test (root namespace) -------------------------------------------------------------

def _reader(stream, lines: queue.Queue) -> None:
    for line in stream:
        lines.put(line.rstrip('\n'))
    lines.put(None)


class _Watch:
    """Lines of the receiving and the sending process, collected as they come."""

    def __init__(self, receiver: subprocess.Popen, sender: subprocess.Popen) -> None:
        self.rx: queue.Queue = queue.Queue()
        self.tx: queue.Queue = queue.Queue()
        threading.Thread(target=_reader, args=(receiver.stdout, self.rx), daemon=True).start()
        threading.Thread(target=_reader, args=(sender.stdout, self.tx), daemon=True).start()
        self.got: Counter = Counter()
        self.bad: list[str] = []
        self.rx_log: list[str] = []
        self.tx_log: list[str] = []

    def pump(self, timeout: float = 0.05) -> bool:
        """Take what arrived; return False once the receiver's output ended."""
        while not self.tx.empty():
            line = self.tx.get()
            if line is not None:
                self.tx_log.append(line)
        try:
            line = self.rx.get(timeout=timeout)
        except queue.Empty:
            return True
        if line is None:
            return False
        if line.startswith('GOT '):
            self.got[int(line.split()[2])] += 1
        elif line.startswith('BAD '):
            self.bad.append(line)
        else:
            self.rx_log.append(line)
        return True

    def context(self) -> str:
        return ('\nreceiver said:\n' + '\n'.join(self.rx_log[-20:]) + '\nsender said:\n'
                + '\n'.join(self.tx_log[-20:]))

    def check_exactly_once(self) -> None:
        assert not self.bad, self.bad[:5]
        missing = sorted(set(range(1, COUNT + 1)) - set(self.got))
        assert not missing, f'{len(missing)} missing, e.g. {missing[:10]}' + self.context()
        twice = {seq: n for seq, n in self.got.items() if n > 1}
        assert not twice, f'delivered more than once: {twice}'


def _env() -> dict:
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '41'),
                FASTDDS_BUILTIN_TRANSPORTS='UDPv4', PYTHONUNBUFFERED='1')


def _start(host, robot: str, bind: str, key, *extra: str) -> subprocess.Popen:
    return host.popen([sys.executable, str(HERE / 'bridge_role.py'), '--robot', robot,
                       '--bind', bind, '--port', str(PORT), '--key', str(key),
                       '--rate', str(RATE_BIT_S / 8 * 0.9), '--count', str(COUNT),
                       '--size', str(SIZE), '--param', 'dead_after_s=1.0',
                       '--param', 'keepalive_s=0.25', *extra],
                      env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _transfer_with_cut(watch: _Watch, link) -> None:
    """Wait for a quarter of the messages, cut the link for CUT_S, heal, wait for the rest."""
    end = time.monotonic() + DEADLINE_S
    cut_done = False
    while time.monotonic() < end and len(watch.got) < COUNT and watch.pump():
        if not cut_done and len(watch.got) >= COUNT // 4:
            link.cut()
            time.sleep(CUT_S)
            link.heal()
            cut_done = True
    settle = time.monotonic() + 1.0  # let anything duplicated arrive before judging
    while time.monotonic() < settle and watch.pump():
        pass
    assert cut_done, 'the transfer never got going' + watch.context()


def test_cut_and_heal_mid_transfer_delivers_every_message_exactly_once(tmp_path):
    import netlab
    netlab.require_root()
    key = tmp_path / 'key'
    key.write_text('5a' * 32)
    with netlab.NetLab() as lab:
        a, b = lab.add_host('a'), lab.add_host('b')
        link = lab.connect(a, b, rate_bit_s=RATE_BIT_S, loss=LOSS)
        receiver = _start(b, 'bravo', link.addr_b, key, '--peer', f'alpha={link.addr_a}',
                          '--receive')
        sender = _start(a, 'alpha', link.addr_a, key, '--peer', f'bravo={link.addr_b}',
                        '--send-to', 'bravo')
        watch = _Watch(receiver, sender)
        _transfer_with_cut(watch, link)
        watch.check_exactly_once()
        assert any(line.startswith('STATUS peer=bravo connected=False')
                   for line in watch.tx_log), \
            'the sender never saw the link go down during the cut' + watch.context()


def test_chain_relay_survives_a_cut_of_the_far_link(tmp_path):
    import netlab
    netlab.require_root()
    key = tmp_path / 'key'
    key.write_text('6b' * 32)
    with netlab.NetLab() as lab:
        s1, s2, base = lab.add_host('s1'), lab.add_host('s2'), lab.add_host('base')
        near = lab.connect(s1, s2, rate_bit_s=RATE_BIT_S, loss=LOSS)
        far = lab.connect(s2, base, rate_bit_s=RATE_BIT_S, loss=LOSS)
        # No IP forwarding in s2: only its bridge can carry data from s1 to the base.
        receiver = _start(base, 'base', far.addr_b, key, '--peer', f'spot2={far.addr_a}',
                          '--via', 'spot1=spot2', '--receive')
        _start(s2, 'spot2', '0.0.0.0', key, '--peer', f'spot1={near.addr_a}', '--peer',
               f'base={far.addr_b}')
        sender = _start(s1, 'spot1', near.addr_a, key, '--peer', f'spot2={near.addr_b}',
                        '--via', 'base=spot2', '--send-to', 'base')
        watch = _Watch(receiver, sender)
        _transfer_with_cut(watch, far)
        watch.check_exactly_once()


_UDP_SINK = """
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(('0.0.0.0', 9000))
s.settimeout(1.0)
n = 0
try:
    while True:
        s.recv(2048)
        n += 1
except socket.timeout:
    pass
print(n)
"""
_UDP_BURST = """
import socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
for _ in range(int(sys.argv[2])):
    try:
        s.sendto(bytes(500), (sys.argv[1], 9000))
    except OSError:
        pass
    time.sleep(0.001)
"""


def _udp_count(lab_sink, sources) -> int:
    sink = lab_sink[0].popen([sys.executable, '-c', _UDP_SINK], stdout=subprocess.PIPE,
                             text=True)
    time.sleep(0.3)
    for host, count in sources:
        host.run([sys.executable, '-c', _UDP_BURST, lab_sink[1], str(count)])
    out, _ = sink.communicate(timeout=20)
    return int(out.strip())


def test_netlab_switch_chain_cut_and_cleanup():
    import netlab
    netlab.require_root()
    with netlab.NetLab() as lab:
        base, r1, r2 = lab.add_host('base'), lab.add_host('r1'), lab.add_host('r2')
        switch = lab.add_switch('sw')
        p_base = lab.attach(base, switch, rate_bit_s=20e6)
        p_r1 = lab.attach(r1, switch)
        lab.attach(r2, switch, loss=0.0)
        assert _udp_count((base, p_base.addr), [(r1, 100), (r2, 100)]) == 200
        p_r1.cut()
        assert _udp_count((base, p_base.addr), [(r1, 50), (r2, 50)]) == 50
        p_r1.heal()
        p_base.set_loss(1.0)
        assert _udp_count((base, p_base.addr), [(r2, 50)]) == 0
        p_base.set_loss(0.0)
        # A chain: r1 - mid - far, with mid routing between its two links.
        mid, far = lab.add_host('mid'), lab.add_host('far')
        first = lab.connect(r1, mid)
        second = lab.connect(mid, far)
        mid.enable_forwarding()
        r1.add_route(second.addr_b.rsplit('.', 1)[0] + '.0/24', first.addr_b)
        far.add_route(first.addr_a.rsplit('.', 1)[0] + '.0/24', second.addr_a)
        assert _udp_count((far, second.addr_b), [(r1, 100)]) == 100
        names = [h.netns for h in lab.hosts]
    listing = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
    assert not any(name in listing for name in names)


# -- the roles (inside a namespace) --------------------------------------------------------
