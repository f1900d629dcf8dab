"""
A small network lab: hosts as network namespaces, joined by shaped veth links.

What works on this kernel (DESIGN.md section 6): `tc ... tbf` on the sender's egress limits
the rate; an nft rule on the receiver's input hook drops a random share of arriving packets
(after they used the sender's rate budget, as a lost radio frame uses its airtime); `ip link
set ... down` cuts a link. netem is not available.

    with NetLab() as lab:
        a, b = lab.add_host('a'), lab.add_host('b')
        link = lab.connect(a, b, rate_bit_s=8e6, loss=0.05)
        proc = a.popen([sys.executable, 'peer.py'])
        link.cut(); link.heal()

Also a switch joining many hosts on one subnet (`add_switch`, `attach`, per-port rate and
loss, unplug/plug), and routing for chains (`Host.enable_forwarding`, `Host.add_route`).

Everything the lab made is removed on exit, on an exception and at interpreter exit (also
after SIGTERM); namespaces left behind by a crashed run of the same prefix are removed first.
Use `require_root()` in tests to skip with a clear reason where the lab cannot run.
"""

from __future__ import annotations

import atexit
import os
import shutil
import signal
import subprocess
import sys
from typing import Sequence

_PREFIX = 'achlab'
_active: list['NetLab'] = []


def unavailable_reason() -> str | None:
    """Return why the lab cannot run here, or None if it can."""
    if os.geteuid() != 0:
        return 'network namespaces need root (run the system tests as root, as CI does)'
    for tool in ('ip', 'tc', 'nft'):
        if shutil.which(tool) is None:
            return f"the '{tool}' tool is not installed (iproute2 / nftables)"
    probe = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True)
    if probe.returncode != 0:
        return f'ip netns does not work here: {probe.stderr.strip()}'
    return None


def require_root() -> None:
    """Skip the calling pytest test when the lab cannot run."""
    reason = unavailable_reason()
    if reason is not None:
        import pytest
        pytest.skip(reason)


def _run(argv: Sequence[str], *, check: bool = True) -> subprocess.CompletedProcess:
    done = subprocess.run(list(argv), capture_output=True, text=True)
    if check and done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed: {done.stderr.strip()}")
    return done


class Host:
    """One network namespace."""

    def __init__(self, lab: 'NetLab', name: str) -> None:
        self.lab = lab
        self.name = name
        self.netns = f'{lab.prefix}-{name}'
        self.addresses: list[str] = []
        self.procs: list[subprocess.Popen] = []

    def run(self, argv: Sequence[str], *, check: bool = True) -> subprocess.CompletedProcess:
        """Run a command inside the namespace and wait for it."""
        return _run(['ip', 'netns', 'exec', self.netns, *argv], check=check)

    def enable_forwarding(self) -> None:
        """Let the host route between its links (the middle of a chain)."""
        self.run(['sysctl', '-q', '-w', 'net.ipv4.ip_forward=1'])

    def add_route(self, subnet: str, via: str) -> None:
        """Route a subnet (e.g. '10.77.2.0/24') through a neighbour's address."""
        self.run(['ip', 'route', 'replace', subnet, 'via', via])

    def popen(self, argv: Sequence[str], **kwargs) -> subprocess.Popen:
        """Start a process inside the namespace; the lab stops it on exit."""
        kwargs.setdefault('start_new_session', True)
        proc = subprocess.Popen(['ip', 'netns', 'exec', self.netns, *argv], **kwargs)
        self.procs.append(proc)
        return proc


class Link:
    """A veth pair between two hosts, with rate, loss and cut controls per direction."""

    def __init__(self, a: Host, b: Host, dev_a: str, dev_b: str, addr_a: str,
                 addr_b: str) -> None:
        self.a, self.b = a, b
        self.dev_a, self.dev_b = dev_a, dev_b
        self.addr_a, self.addr_b = addr_a, addr_b

    def _dev(self, host: Host) -> str:
        return self.dev_a if host is self.a else self.dev_b

    def set_rate(self, rate_bit_s: float, *, sender: Host | None = None,
                 burst_bytes: int = 32768, latency_ms: int = 200) -> None:
        """Limit the egress rate of one end (both ends when sender is None) with tbf."""
        for host in [sender] if sender is not None else [self.a, self.b]:
            host.run(['tc', 'qdisc', 'replace', 'dev', self._dev(host), 'root', 'tbf',
                      'rate', f'{int(rate_bit_s)}bit', 'burst', str(burst_bytes),
                      'latency', f'{latency_ms}ms'])

    def set_loss(self, fraction: float, *, receiver: Host | None = None) -> None:
        """Drop a random share of packets arriving at one end (both when receiver is None)."""
        for host in [receiver] if receiver is not None else [self.a, self.b]:
            _set_ingress_loss(host, self._dev(host), fraction)

    def cut(self) -> None:
        """Take the link down (both ends): nothing passes either way."""
        self.a.run(['ip', 'link', 'set', 'dev', self.dev_a, 'down'])
        self.b.run(['ip', 'link', 'set', 'dev', self.dev_b, 'down'])

    def heal(self) -> None:
        """Bring the link back up (addresses and routes return with it)."""
        self.a.run(['ip', 'link', 'set', 'dev', self.dev_a, 'up'])
        self.b.run(['ip', 'link', 'set', 'dev', self.dev_b, 'up'])


class Switch:
    """A Linux bridge in its own namespace: many hosts on one subnet, shaped per port."""

    def __init__(self, lab: 'NetLab', name: str, index: int) -> None:
        self.host = lab.add_host(name)
        self.subnet = f'10.78.{index}'
        self.ports: list['Port'] = []
        self.host.run(['ip', 'link', 'add', 'br0', 'type', 'bridge'])
        self.host.run(['ip', 'link', 'set', 'dev', 'br0', 'up'])


class Port:
    """One host's attachment to a switch: host-side and switch-side veth ends."""

    def __init__(self, switch: Switch, host: Host, dev_host: str, dev_switch: str,
                 addr: str) -> None:
        self.switch, self.host = switch, host
        self.dev_host, self.dev_switch = dev_host, dev_switch
        self.addr = addr

    def set_rate(self, rate_bit_s: float, *, towards_host: bool = True,
                 from_host: bool = True, burst_bytes: int = 32768,
                 latency_ms: int = 200) -> None:
        """
        Limit the rate into the host (switch-side egress) and/or out of it (host egress).

        tbf on the switch port towards one host (e.g. the base) is the shared bottleneck
        when several hosts send to it at once.
        """
        tbf = ['root', 'tbf', 'rate', f'{int(rate_bit_s)}bit', 'burst', str(burst_bytes),
               'latency', f'{latency_ms}ms']
        if towards_host:
            self.switch.host.run(['tc', 'qdisc', 'replace', 'dev', self.dev_switch, *tbf])
        if from_host:
            self.host.run(['tc', 'qdisc', 'replace', 'dev', self.dev_host, *tbf])

    def set_loss(self, fraction: float) -> None:
        """Drop a random share of packets arriving at the host over this port."""
        _set_ingress_loss(self.host, self.dev_host, fraction)

    def cut(self) -> None:
        """Unplug the host from the switch."""
        self.host.run(['ip', 'link', 'set', 'dev', self.dev_host, 'down'])

    def heal(self) -> None:
        """Plug it back in."""
        self.host.run(['ip', 'link', 'set', 'dev', self.dev_host, 'up'])


def _set_ingress_loss(host: Host, dev: str, fraction: float) -> None:
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f'loss {fraction} is out of range 0..1')
    per_mille = int(round(fraction * 1000))
    table = f'achlab_{dev}'.replace('-', '_')
    host.run(['nft', 'delete', 'table', 'inet', table], check=False)
    if per_mille == 0:
        return
    match = '' if per_mille >= 1000 else f'numgen random mod 1000 < {per_mille} '
    rules = (f'table inet {table} {{ chain input {{ type filter hook input priority 0; '
             f'policy accept; iifname "{dev}" {match}counter drop; }}; }}')
    host.run(['nft', rules])


class NetLab:
    """Owns namespaces and links; removes all of them on close."""

    def __init__(self, prefix: str | None = None) -> None:
        self.prefix = prefix or f'{_PREFIX}{os.getpid()}'
        self.hosts: list[Host] = []
        self.links: list[Link] = []
        self.switches: list[Switch] = []
        self._closed = False
        _remove_stale(self.prefix)
        _active.append(self)

    def __enter__(self) -> 'NetLab':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def add_host(self, name: str) -> Host:
        """Create a namespace with loopback up."""
        host = Host(self, name)
        _run(['ip', 'netns', 'add', host.netns])
        self.hosts.append(host)
        host.run(['ip', 'link', 'set', 'dev', 'lo', 'up'])
        return host

    def connect(self, a: Host, b: Host, *, rate_bit_s: float | None = None,
                loss: float = 0.0) -> Link:
        """Join two hosts with a veth pair on a fresh /24; optionally shape both directions."""
        index = len(self.links) + 1
        dev_a, dev_b = f'v{index}{a.name}'[:15], f'v{index}{b.name}'[:15]
        if dev_a == dev_b:
            dev_b = dev_b[:-1] + 'x'
        _run(['ip', 'link', 'add', dev_a, 'netns', a.netns, 'type', 'veth', 'peer', 'name',
              dev_b, 'netns', b.netns])
        subnet = f'10.77.{index}'
        addr_a, addr_b = f'{subnet}.1', f'{subnet}.2'
        a.run(['ip', 'addr', 'add', f'{addr_a}/24', 'dev', dev_a])
        b.run(['ip', 'addr', 'add', f'{addr_b}/24', 'dev', dev_b])
        a.run(['ip', 'link', 'set', 'dev', dev_a, 'up'])
        b.run(['ip', 'link', 'set', 'dev', dev_b, 'up'])
        a.addresses.append(addr_a)
        b.addresses.append(addr_b)
        link = Link(a, b, dev_a, dev_b, addr_a, addr_b)
        self.links.append(link)
        if rate_bit_s is not None:
            link.set_rate(rate_bit_s)
        if loss:
            link.set_loss(loss)
        return link

    def add_switch(self, name: str) -> Switch:
        """Create a switch (a bridge in its own namespace) on a fresh /24."""
        switch = Switch(self, name, len(self.switches) + 1)
        self.switches.append(switch)
        return switch

    def attach(self, host: Host, switch: Switch, *, rate_bit_s: float | None = None,
               loss: float = 0.0) -> Port:
        """Plug a host into a switch; it gets the next address of the switch's subnet."""
        index = len(switch.ports) + 1
        dev_host = f's{len(self.switches)}p{index}{host.name}'[:15]
        dev_switch = f's{len(self.switches)}p{index}br'[:15]
        _run(['ip', 'link', 'add', dev_host, 'netns', host.netns, 'type', 'veth', 'peer',
              'name', dev_switch, 'netns', switch.host.netns])
        addr = f'{switch.subnet}.{index}'
        host.run(['ip', 'addr', 'add', f'{addr}/24', 'dev', dev_host])
        host.run(['ip', 'link', 'set', 'dev', dev_host, 'up'])
        switch.host.run(['ip', 'link', 'set', 'dev', dev_switch, 'master', 'br0'])
        switch.host.run(['ip', 'link', 'set', 'dev', dev_switch, 'up'])
        host.addresses.append(addr)
        port = Port(switch, host, dev_host, dev_switch, addr)
        switch.ports.append(port)
        if rate_bit_s is not None:
            port.set_rate(rate_bit_s)
        if loss:
            port.set_loss(loss)
        return port

    def close(self) -> None:
        """Stop every process started in a host and delete every namespace."""
        if self._closed:
            return
        self._closed = True
        for host in self.hosts:
            for proc in host.procs:
                _stop(proc)
        for host in self.hosts:
            _run(['ip', 'netns', 'delete', host.netns], check=False)
        if self in _active:
            _active.remove(self)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except (ProcessLookupError, PermissionError):
        proc.terminate()
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            proc.kill()
        proc.wait(timeout=5)


def _remove_stale(prefix: str) -> None:
    listing = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True)
    for line in listing.stdout.splitlines():
        name = line.split()[0] if line.split() else ''
        if name.startswith(prefix + '-'):
            _run(['ip', 'netns', 'delete', name], check=False)


def _close_all() -> None:
    for lab in list(_active):
        lab.close()


def _on_sigterm(signum, frame) -> None:  # pragma: no cover - exercised by kill, not pytest
    _close_all()
    sys.exit(128 + signum)


atexit.register(_close_all)
if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
    signal.signal(signal.SIGTERM, _on_sigterm)
