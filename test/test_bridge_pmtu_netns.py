"""
Path MTU discovery through real bridges: a routed path whose far link has a 1400-byte MTU.

Three namespaces, a - r - b, r routing (the bridges' UDP crosses a real IP hop). The link
r - b has MTU 1400 on both ends, so datagrams from a longer than 1372 bytes (1400 - 20 IP
- 8 UDP) are dropped at r (its ICMP "fragmentation needed" is ignored: the bridge's socket
uses IP_PMTUDISC_PROBE) and b's own sends above 1372 are refused locally (EMSGSIZE). The
sender's link settles at 1372 and carries a transfer; mid-transfer the MTU drops to 1280:
a's full-size datagrams vanish at r (a black hole), which the bridge detects, falls back to
the base (datagram_bytes 1200), rebuilds what was in flight, searches again and settles at
1252, and every Envelope arrives exactly once, intact.
"""

from __future__ import annotations

import re
import sys
import time

import test_bridge_netns as roles

COUNT = 200
SIZE = 30_000
RATE_BIT_S = 4e6
LOSS = 0.02
PORT = 47630
SETTLE_S = 30.0
DEADLINE_S = 120.0
_DIAG = re.compile(r'DIAG peer=(\S+) datagram_bytes=(\d+) pmtu_state=(\S*) '
                   r'pmtu_lowered=(\d+) pmtu_too_big=(\d+)')


def _start(host, robot: str, bind: str, key, *extra: str):
    return host.popen([sys.executable, str(roles.HERE / 'bridge_role.py'), '--robot', robot,
                       '--bind', bind, '--port', str(PORT), '--key', str(key),
                       '--rate', str(RATE_BIT_S / 8 * 0.9), '--count', str(COUNT),
                       '--size', str(SIZE), '--param', 'dead_after_s=1.0',
                       '--param', 'keepalive_s=0.25', '--diagnostics', *extra],
                      env=roles._env(), stdout=roles.subprocess.PIPE,
                      stderr=roles.subprocess.STDOUT, text=True)


def _sizes(log: list[str], peer: str) -> list[tuple[int, str, int, int]]:
    """Return (datagram_bytes, state, pmtu_lowered, pmtu_too_big) of DIAG lines on `peer`."""
    out = []
    for line in log:
        match = _DIAG.match(line)
        if match and match.group(1) == peer:
            out.append((int(match.group(2)), match.group(3), int(match.group(4)),
                        int(match.group(5))))
    return out


def _wait_for(watch: roles._Watch, peer: str, size: int, timeout_s: float,
              *, lowered_at_least: int = 0) -> bool:
    """Wait for a DIAG line of the sender: `peer`'s link settled at `size` bytes."""
    end = time.monotonic() + timeout_s
    seen = 0
    while time.monotonic() < end and watch.pump():
        new, seen = watch.tx_log[seen:], len(watch.tx_log)
        for got, state, lowered, _too_big in _sizes(new, peer):
            if got == size and state == 'search_complete' and lowered >= lowered_at_least:
                return True
    return False


def _set_mtu(link, mtu: int) -> None:
    link.a.run(['ip', 'link', 'set', 'dev', link.dev_a, 'mtu', str(mtu)])
    link.b.run(['ip', 'link', 'set', 'dev', link.dev_b, 'mtu', str(mtu)])


def test_link_settles_at_the_path_mtu_survives_a_black_hole_and_loses_nothing(tmp_path):
    import netlab
    netlab.require_root()
    key = tmp_path / 'key'
    key.write_text('7c' * 32)
    with netlab.NetLab() as lab:
        a, r, b = lab.add_host('a'), lab.add_host('r'), lab.add_host('b')
        near = lab.connect(a, r, rate_bit_s=RATE_BIT_S)
        far = lab.connect(r, b, rate_bit_s=RATE_BIT_S, loss=LOSS)
        r.enable_forwarding()
        a.add_route(far.addr_a.rsplit('.', 1)[0] + '.0/24', near.addr_b)
        b.add_route(near.addr_a.rsplit('.', 1)[0] + '.0/24', far.addr_a)
        _set_mtu(far, 1400)
        receiver = _start(b, 'bravo', far.addr_b, key, '--peer', f'alpha={near.addr_a}',
                          '--receive')
        # The sender waits for the link to settle before it publishes (--hold-s).
        sender = _start(a, 'alpha', near.addr_a, key, '--peer', f'bravo={far.addr_b}',
                        '--send-to', 'bravo', '--hold-s', '8')
        watch = roles._Watch(receiver, sender)
        started = time.monotonic()
        assert _wait_for(watch, 'bravo', 1372, SETTLE_S), \
            'the link never settled at 1372 bytes' + watch.context()
        print(f'settled at 1372 bytes within {time.monotonic() - started:.1f} s of the start '
              '(diagnostics every 1 s)')
        end = time.monotonic() + DEADLINE_S
        lowered = False
        while time.monotonic() < end and len(watch.got) < COUNT and watch.pump():
            if not lowered and len(watch.got) >= COUNT // 4:
                _set_mtu(far, 1280)
                lowered = True
                lowered_at = time.monotonic()
        assert lowered, 'the transfer never got going' + watch.context()
        print(f'{len(watch.got)}/{COUNT} delivered {time.monotonic() - lowered_at:.1f} s after '
              'the MTU fell to 1280')
        assert _wait_for(watch, 'bravo', 1252, SETTLE_S, lowered_at_least=1), \
            'no fallback and new search to 1252 bytes' + watch.context()
        print(f'settled at 1252 bytes within {time.monotonic() - lowered_at:.1f} s of the MTU '
              'change')
        settle = time.monotonic() + 2.0
        while time.monotonic() < settle and watch.pump():
            pass
        watch.check_exactly_once()
        # The receiver's own link to alpha met the MTU at its interface (EMSGSIZE, not a
        # lost probe) and settled at 1372 as well; it sends no DATA, so it keeps that.
        rx = _sizes(watch.rx_log, 'alpha')
        assert any(size == 1372 and state == 'search_complete' and too_big > 0
                   for size, state, _lowered, too_big in rx), rx[-5:]
        assert not [line for line in watch.tx_log + watch.rx_log if 'Traceback' in line]


def test_a_local_mtu_below_datagram_bytes_fragments_instead_of_refusing_everything(tmp_path):
    # DF on a socket whose interface cannot carry even datagram_bytes would refuse every
    # datagram (EMSGSIZE): the link would carry nothing. The bridge clears DF, stops
    # discovering and the kernel fragments, as before discovery existed.
    import netlab
    netlab.require_root()
    key = tmp_path / 'key'
    key.write_text('7d' * 32)
    with netlab.NetLab() as lab:
        a, b = lab.add_host('a'), lab.add_host('b')
        link = lab.connect(a, b, rate_bit_s=RATE_BIT_S)
        _set_mtu(link, 1000)  # below 1200 + 28
        receiver = _start(b, 'bravo', link.addr_b, key, '--peer', f'alpha={link.addr_a}',
                          '--receive')
        sender = _start(a, 'alpha', link.addr_a, key, '--peer', f'bravo={link.addr_b}',
                        '--send-to', 'bravo', '--count', '40')
        watch = roles._Watch(receiver, sender)
        end = time.monotonic() + DEADLINE_S
        while time.monotonic() < end and len(watch.got) < 40 and watch.pump():
            pass
        assert len(watch.got) == 40, f'{len(watch.got)}/40 delivered' + watch.context()
        settle = time.monotonic() + 1.5
        while time.monotonic() < settle and watch.pump():
            pass
        tx = _sizes(watch.tx_log, 'bravo')
        assert tx and tx[-1][:2] == (1200, 'disabled'), tx[-5:]
        assert not [line for line in watch.tx_log + watch.rx_log if 'Traceback' in line]
