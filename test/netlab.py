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
import json
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from typing import Sequence

#: tbf's bucket: what a sender idle for a while sends at veth speed before the rate applies.
BURST_BYTES = 32768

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
        self.routes: list[tuple[str, str]] = []

    def run(self, argv: Sequence[str], *, check: bool = True) -> subprocess.CompletedProcess:
        """Run a command inside the namespace and wait for it."""
        return _run(['ip', 'netns', 'exec', self.netns, *argv], check=check)

    def enable_forwarding(self) -> None:
        """Let the host route between its links (the middle of a chain)."""
        self.run(['sysctl', '-q', '-w', 'net.ipv4.ip_forward=1'])

    def add_route(self, subnet: str, via: str) -> None:
        """Route a subnet (e.g. '10.77.2.0/24') through a neighbour's address."""
        self.run(['ip', 'route', 'replace', subnet, 'via', via])
        if (subnet, via) not in self.routes:
            self.routes.append((subnet, via))

    def restore_routes(self) -> None:
        """Add the routes again: the kernel deletes a route when its device goes down."""
        for subnet, via in self.routes:
            self.run(['ip', 'route', 'replace', subnet, 'via', via], check=False)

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
                 burst_bytes: int = BURST_BYTES, latency_ms: int = 200) -> None:
        """Limit the egress rate of one end (both ends when sender is None) with tbf."""
        for host in [sender] if sender is not None else [self.a, self.b]:
            host.run(['tc', 'qdisc', 'replace', 'dev', self._dev(host), 'root', 'tbf',
                      'rate', f'{int(rate_bit_s)}bit', 'burst', str(burst_bytes),
                      'latency', f'{latency_ms}ms'])

    def set_loss(self, fraction: float, *, receiver: Host | None = None) -> None:
        """Drop a random share of packets arriving at one end (both when receiver is None)."""
        for host in [receiver] if receiver is not None else [self.a, self.b]:
            _set_ingress_loss(host, self._dev(host), fraction)

    def set_frame_loss(self, fraction: float, *, receiver: Host | None = None) -> None:
        """
        Drop a random share of *frames* arriving at one end (both when receiver is None).

        `set_loss` uses the IP input hook, which sees datagrams after reassembly: a 64 KB
        UDP datagram sent as 45 fragments is then lost with the same probability as one
        frame, which flatters protocols that send big datagrams. This uses the netdev
        ingress hook, before reassembly, so each Ethernet frame is lost independently, as
        radio frames are.
        """
        for host in [receiver] if receiver is not None else [self.a, self.b]:
            set_frame_loss(host, self._dev(host), fraction)

    def cut(self) -> None:
        """Take the link down (both ends): nothing passes either way."""
        self.a.run(['ip', 'link', 'set', 'dev', self.dev_a, 'down'])
        self.b.run(['ip', 'link', 'set', 'dev', self.dev_b, 'down'])

    def heal(self) -> None:
        """Bring the link back up; addresses return with it, added routes are re-added."""
        self.a.run(['ip', 'link', 'set', 'dev', self.dev_a, 'up'])
        self.b.run(['ip', 'link', 'set', 'dev', self.dev_b, 'up'])
        self.a.restore_routes()
        self.b.restore_routes()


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
                 from_host: bool = True, burst_bytes: int = BURST_BYTES,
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
        """Plug it back in (with the host's routes)."""
        self.host.run(['ip', 'link', 'set', 'dev', self.dev_host, 'up'])
        self.host.restore_routes()


def _drop_rule(host: Host, family: str, table: str, chain: str, match: str,
               fraction: float) -> None:
    """(Re)install an nft table whose one chain drops `fraction` of what `match` selects."""
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f'loss {fraction} is out of range 0..1')
    per_mille = int(round(fraction * 1000))
    host.run(['nft', 'delete', 'table', family, table], check=False)
    if per_mille == 0:
        return
    if per_mille < 1000:
        match += f'numgen random mod 1000 < {per_mille} '
    host.run(['nft', f'table {family} {table} {{ chain {chain}; policy accept; '
                     f'{match}counter drop; }}; }}'])


def _set_ingress_loss(host: Host, dev: str, fraction: float) -> None:
    _drop_rule(host, 'inet', f'achlab_{dev}'.replace('-', '_'),
               'input { type filter hook input priority 0', f'iifname "{dev}" ', fraction)


def set_frame_loss(host: Host, dev: str, fraction: float) -> None:
    """Drop a random share of IPv4 frames arriving on `dev` (netdev ingress: per frame)."""
    # IPv4 frames only: ARP stays reliable, so a healed link is not also an ARP lottery.
    _drop_rule(host, 'netdev', f'achlab_frames_{dev}'.replace('-', '_'),
               f'ingress {{ type filter hook ingress device "{dev}" priority 0',
               'meta protocol ip ', fraction)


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


# -- running this suite's nodes in the lab (added for the system tests and bench_vs_dds) ---

WORKSPACE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def installed_executable(package: str, executable: str) -> str | None:
    """Return install/<pkg>/lib/<pkg>/<exe> (what `ros2 run` runs), or None if not built."""
    candidates = [os.path.join(WORKSPACE, 'install', package, 'lib', package, executable)]
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            candidates.append(os.path.join(prefix, 'lib', package, executable))
    for path in candidates:
        if os.access(path, os.X_OK):
            return path
    return None


def require_executables(*pairs: tuple[str, str]) -> dict[str, str]:
    """Skip the calling test unless every (package, executable) is installed."""
    found = {}
    for package, executable in pairs:
        path = installed_executable(package, executable)
        if path is None:
            import pytest
            pytest.skip(f'{package} {executable} is not installed (run ./achord setup)')
        found[executable] = path
    return found


def ros_env(domain_id: int, *, across_hosts: bool = False) -> dict[str, str]:
    """
    Environment for a ROS process in a lab host.

    DDS is forced onto UDPv4 so shared memory can never bypass the emulated link. With
    `across_hosts` False discovery stays on the host's own loopback (so only the bridges'
    UDP crosses links); True lets plain DDS discover peers over the links (multicast: call
    `Host.add_multicast_route` on both ends).
    """
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), FASTDDS_BUILTIN_TRANSPORTS='UDPv4',
               PYTHONUNBUFFERED='1',
               ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET' if across_hosts else 'LOCALHOST')
    env.pop('ROS_STATIC_PEERS', None)
    return env


def add_multicast_route(host: Host, dev: str) -> None:
    """Send multicast (DDS discovery) out of `dev`; a lab host has no default route."""
    host.run(['ip', 'route', 'replace', '224.0.0.0/4', 'dev', dev])


def dev_bytes(host: Host, dev: str) -> tuple[int, int]:
    """Return (rx_bytes, tx_bytes) of a device in a host, from its /proc/net/dev."""
    text = host.run(['cat', '/proc/net/dev']).stdout
    for line in text.splitlines():
        name, sep, rest = line.partition(':')
        if sep and name.strip() == dev:
            fields = rest.split()
            return int(fields[0]), int(fields[8])
    raise RuntimeError(f'no device {dev} in {host.netns}')


def qdisc_drops(host: Host, dev: str) -> int:
    """Return the packets the root qdisc of a device dropped (a tbf's tail drops)."""
    text = host.run(['tc', '-s', 'qdisc', 'show', 'dev', dev]).stdout
    match = re.search(r'dropped (\d+)', text)
    if match is None:
        raise RuntimeError(f'no qdisc statistics for {dev} in {host.netns}: {text!r}')
    return int(match.group(1))


def rss_bytes(pid: int, field: str = 'VmRSS') -> int | None:
    """
    Resident set size of a process from /proc (None once it has gone).

    `field` 'VmHWM' gives the peak resident set size since the process started.
    """
    try:
        with open(f'/proc/{pid}/status') as status:
            for line in status:
                if line.startswith(field + ':'):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def write_params(path: str, params: dict, *, node: str = '/**') -> str:
    """Write a `<node>: ros__parameters:` file (JSON values are valid YAML)."""
    return write_node_params(path, {node: params})


def write_node_params(path: str, blocks: dict[str, dict]) -> str:
    """Write one parameter file with a `ros__parameters` block per node name."""
    lines = []
    for node, params in blocks.items():
        lines += [f'{node}:', '  ros__parameters:']
        lines += [f'    {key}: {json.dumps(value)}' for key, value in params.items()]
    with open(path, 'w') as out:
        out.write('\n'.join(lines) + '\n')
    return path


class NodeProcess:
    """One installed executable run in a lab host, with its log in a file."""

    def __init__(self, host: Host, argv: Sequence[str], env: dict[str, str],
                 log_path: str) -> None:
        self.host, self.argv, self.env, self.log_path = host, list(argv), env, log_path
        self.proc: subprocess.Popen | None = None
        self.starts = 0

    def start(self) -> 'NodeProcess':
        """Start (or restart) the process."""
        self.starts += 1
        with open(self.log_path, 'a') as log:
            log.write(f'--- start {self.starts}\n')
            log.flush()
            self.proc = self.host.popen(self.argv, env=self.env, stdout=log,
                                        stderr=subprocess.STDOUT)
        return self

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    def rss(self, field: str = 'VmRSS') -> int | None:
        """Resident set size now ('VmHWM': its peak so far), in bytes."""
        return rss_bytes(self.pid, field) if self.alive() else None

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def kill9(self) -> None:
        """SIGKILL, as a crash: nothing runs after it."""
        assert self.proc is not None
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=10)

    def stop(self) -> None:
        """Stop with SIGINT (a clean ROS shutdown), SIGKILL after 10 s."""
        if self.alive():
            assert self.proc is not None
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)

    def log(self, tail: int = 40) -> str:
        try:
            with open(self.log_path) as log:
                return ''.join(log.readlines()[-tail:])
        except OSError:
            return ''


def start_robot(host: Host, *, robot_id: str, peer_id: str, bind_addr: str, peer_addr: str,
                workdir: str, domain_id: int, topics: dict[str, str], sends: bool,
                link_bytes_per_s: float, key_file: str, port: int = 47500,
                reporter_extra: dict | None = None, bridge_extra: dict | None = None,
                topic_extra: dict | None = None,
                bringup: bool = False) -> tuple[NodeProcess, NodeProcess]:
    """
    Start one robot's data_reporter and mm_bridge (the installed executables) in a host.

    `topics` maps topic name -> data class ('key' / 'mission-critical'); every topic carries
    std_msgs/msg/UInt8MultiArray. A sending robot sends them to `peer_id`; a receiving one
    lists them receive-only, so `topic_extra` (e.g. a history depth) applies to the
    republisher. The reporters' DDS stays on the host's loopback; only the bridge's UDP
    crosses the lab's links. With `bringup` both nodes run in one process, the bring-up's
    `robot` (one parameter file, a block per node), returned twice. Bridge and reporter both
    use `key_file` (the team key); a test of a keyless bridge says so in `bridge_extra`
    (key_file '', allow_unauthenticated).
    """
    exes = {exe: installed_executable(pkg, exe) for pkg, exe in
            (('achord_data_reporter', 'data_reporter'), ('achord_mm_bridge', 'mm_bridge'),
             ('achord_bringup', 'robot'))}
    for exe, path in exes.items():
        if path is None:
            raise RuntimeError(f'{exe} is not installed (run ./achord setup)')
    env = ros_env(domain_id)
    reporter = {'robot_id': robot_id, 'store_dir': os.path.join(workdir, f'store_{robot_id}'),
                'key_file': key_file, 'topic_names': list(topics)}
    bridge = {'robot_id': robot_id, 'bind_host': bind_addr, 'bind_port': port,
              'announce_period_s': 0.0, 'accept_announced_peers': False,
              'key_file': key_file, 'peer_ids': [peer_id], f'peers.{peer_id}.host': peer_addr,
              f'peers.{peer_id}.port': port,
              f'peers.{peer_id}.rate_bytes_per_s': float(link_bytes_per_s),
              'topic_names': list(topics)}
    for name, data_class in topics.items():
        reporter[f'topics.{name}.type'] = 'std_msgs/msg/UInt8MultiArray'
        reporter[f'topics.{name}.data_class'] = data_class
        reporter[f'topics.{name}.destinations'] = [peer_id] if sends else []
        for key, value in (topic_extra or {}).items():
            reporter[f'topics.{name}.{key}'] = value
        bridge[f'topics.{name}.data_class'] = data_class
    reporter.update(reporter_extra or {})
    bridge.update(bridge_extra or {})
    if bringup:
        path = write_node_params(os.path.join(workdir, f'{robot_id}_robot.yaml'), {
            f'/{robot_id}/mm_bridge': bridge, f'/{robot_id}/data_reporter': reporter})
        argv = [exes['robot'], '--nodes', 'mm_bridge,data_reporter', '--ros-args',
                '--params-file', path, '-r', f'__ns:=/{robot_id}']
        robot = NodeProcess(host, argv, env, os.path.join(workdir, f'{robot_id}_robot.log'))
        return robot.start(), robot
    procs = []
    for exe, params in (('mm_bridge', bridge), ('data_reporter', reporter)):
        path = write_params(os.path.join(workdir, f'{robot_id}_{exe}.yaml'), params)
        argv = [exes[exe], '--ros-args', '--params-file', path, '-r', f'__ns:=/{robot_id}']
        procs.append(NodeProcess(host, argv, env, os.path.join(workdir, f'{robot_id}_{exe}.log'))
                     .start())
    bridge_proc, reporter_proc = procs
    return reporter_proc, bridge_proc


# -- the probe: a local publisher / subscriber inside a host ------------------------------
#
#   python test/netlab.py probe '<json spec>'
#
# spec: {"namespace": "/spot1", "publish": [{"topic", "qos", "count", "rate_hz", "size",
#        optional "depth" (history of a keep-last publisher)}],
#        "subscribe": [{"topic", "qos"}]}; qos is a data class ('key', 'mission-critical',
# 'time-sensitive') or 'reliable-keep-all' (plain ROS 2: reliable, transient local, keep all).
# Payloads are std_msgs/msg/UInt8MultiArray of random bytes led by (seq, send time, CRC-32).
# With "diagnostics": true it also prints every /diagnostics status as `DIAG {json}`, with
# "link_status": true every peer of the local bridge's link_status as `LINK {json}`.
# Prints READY, then per message published `P topic seq t_ns` and received
# `R topic seq sent_ns recv_ns ok bytes`, and `DONE topic n` when a publisher finishes. A line
# 'stop' on stdin ends every publisher.

PROBE_KEY_READER_DEPTH = 1000


def _probe_qos(name: str, *, subscriber: bool = False, depth: int | None = None):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from achord_common import qos
    if name == 'reliable-keep-all':
        return QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL,
                          history=HistoryPolicy.KEEP_ALL)
    profile = {'key': qos.KEY, 'mission-critical': qos.MISSION_CRITICAL,
               'time-sensitive': qos.TIME_SENSITIVE}[name]
    if subscriber and name == 'key':
        # As deep as the lab's base republishers (qos.depth 1000): the reporter releases
        # key data held behind a gap in one burst, and a probe reader of the default depth
        # 100 that falls behind it loses the oldest (seen once in CI: 28 of 150).
        profile = QoSProfile(reliability=profile.reliability, durability=profile.durability,
                             history=profile.history, depth=PROBE_KEY_READER_DEPTH)
    if depth is not None and profile.history == HistoryPolicy.KEEP_LAST:
        profile = QoSProfile(reliability=profile.reliability, durability=profile.durability,
                             history=profile.history, depth=int(depth))
    return profile


def probe_payload(seq: int, size: int) -> bytes:
    """Serialized UInt8MultiArray: (seq, send time ns, CRC-32 of the rest) + random bytes."""
    import struct
    import zlib
    body = os.urandom(max(0, size - 20))
    data = struct.pack('<QQI', seq, time.time_ns(), zlib.crc32(body)) + body
    return b'\x00\x01\x00\x00' + struct.pack('<III', 0, 0, len(data)) + data


def probe_parse(raw: bytes) -> tuple[int, int, bool, int]:
    """Return (seq, send time ns, intact, payload bytes) of a probe message."""
    import struct
    import zlib
    (length,) = struct.unpack_from('<I', raw, 12)
    seq, sent_ns, crc = struct.unpack_from('<QQI', raw, 16)
    body = raw[36:16 + length]
    return seq, sent_ns, zlib.crc32(body) == crc and len(body) == length - 20, length


_SAY_LOCK = threading.Lock()


def say(text: str) -> None:
    """Write one probe protocol line whole: publisher threads and callbacks share stdout."""
    with _SAY_LOCK:
        sys.stdout.write(text + '\n')
        sys.stdout.flush()


def stop_on_stdin(stopped: threading.Event, resumed: threading.Event | None = None) -> None:
    """Set `stopped` on 'stop' and `resumed` on 'go' from stdin (a daemon thread reads it)."""
    def read() -> None:
        for line in sys.stdin:
            if line.strip() == 'stop':
                stopped.set()
            elif line.strip() == 'go' and resumed is not None:
                resumed.set()
    threading.Thread(target=read, daemon=True).start()


def publish_paced(topic: str, pub_spec: dict, send, keep_going,
                  resumed: threading.Event | None = None) -> None:
    """
    Send pub_spec's count probe payloads at its rate_hz; print P lines, then DONE.

    With `hold_at` n, stop after n (print HELD) until `resumed` is set: a test that must act
    mid-transfer then knows the transfer cannot have finished, however fast it went.
    """
    period = 1.0 / float(pub_spec['rate_hz'])
    hold_at = pub_spec.get('hold_at')
    start = time.monotonic()
    sent = 0
    for i in range(int(pub_spec['count'])):
        if hold_at is not None and i == int(hold_at) and resumed is not None:
            say(f'HELD {topic} {i}')
            while not resumed.wait(0.1):
                if not keep_going():
                    break
            start = time.monotonic() - i * period
        if not keep_going():
            break
        delay = start + i * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        try:
            send(probe_payload(i + 1, int(pub_spec['size'])))
        except Exception as error:  # noqa: B902 - the middleware is shutting down
            say(f'ERROR {topic} {error!r}')
            break
        sent += 1
        say(f'P {topic} {i + 1} {time.time_ns()}')
    say(f'DONE {topic} {sent}')


def probe_main(argv: Sequence[str]) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from std_msgs.msg import UInt8MultiArray

    spec = json.loads(argv[0])

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(spec.get('name', 'probe'), namespace=spec['namespace'],
                             context=context)
    for sub in spec.get('subscribe', []):
        def on_raw(raw: bytes, topic: str = sub['topic']) -> None:
            now = time.time_ns()
            try:
                seq, sent, ok, size = probe_parse(raw)
            except Exception:  # noqa: B902 - a malformed message is reported, not fatal
                say(f'R {topic} 0 0 {now} 0 {len(raw)}')
                return
            say(f'R {topic} {seq} {sent} {now} {int(ok)} {size}')
        node.create_subscription(UInt8MultiArray, sub['topic'], on_raw,
                                 _probe_qos(sub['qos'], subscriber=True), raw=True)
    if spec.get('diagnostics'):
        from diagnostic_msgs.msg import DiagnosticArray
        from achord_common import qos as achord_qos

        def on_diagnostics(msg) -> None:
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                say('DIAG ' + json.dumps({'name': status.name, 'values': values,
                                          'level': int.from_bytes(status.level, 'little')
                                          if isinstance(status.level, bytes)
                                          else int(status.level),
                                          'message': status.message}))
        node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics,
                                 achord_qos.STATUS)
    if spec.get('link_status'):
        from achord_common import qos as achord_qos
        from achord_msgs.msg import LinkStatus

        def on_link(msg) -> None:
            for p in msg.peers:
                say('LINK ' + json.dumps({
                    't': time.time_ns(), 'peer': p.peer, 'connected': p.connected,
                    'rate': p.send_rate_bytes_per_s, 'queued': p.queued_bytes, 'loss': p.loss,
                    'goodput': p.goodput_bytes_per_s, 'rtt': p.rtt_s}))
        node.create_subscription(LinkStatus, 'link_status', on_link, achord_qos.STATUS)
    stopped, resumed = threading.Event(), threading.Event()
    stop_on_stdin(stopped, resumed)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=_spin_quietly, args=(executor,), daemon=True)
    spinner.start()
    say('READY')

    def publish(pub_spec: dict) -> None:
        topic = pub_spec['topic']
        pub = node.create_publisher(UInt8MultiArray, topic,
                                    _probe_qos(pub_spec['qos'], depth=pub_spec.get('depth')))
        deadline = time.monotonic() + float(pub_spec.get('match_timeout_s', 60.0))
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.05)
        say(f'MATCHED {topic} {pub.get_subscription_count()}')
        publish_paced(topic, pub_spec, pub.publish,
                      lambda: not stopped.is_set() and context.ok(), resumed)

    threads = [threading.Thread(target=publish, args=(p,), daemon=True)
               for p in spec.get('publish', [])]
    for thread in threads:
        thread.start()
    try:
        while context.ok():
            time.sleep(0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        stopped.set()
        context.try_shutdown()
    return 0


def _spin_quietly(executor) -> None:
    from rclpy.executors import ExternalShutdownException
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


IN_FLIGHT_GAUGES = ('queued_messages', 'held_messages', 'local_waiting', 'local_unacked')
"""
A data reporter's /diagnostics values that are 0 once nothing it holds is on the way: its send
queues (a message stays queued until its destination acknowledged it end to end), received
messages held for key order, and local deliveries waiting or out unacknowledged by the local
subscribers. A bridge's `peer.<id>.queued_bytes` (queued, or sent and not acknowledged hop by
hop) is the same for the bridge.
"""


def in_flight(values: dict[str, str]) -> dict[str, str]:
    """The values of a reporter's or bridge's /diagnostics that say something is on the way."""
    return {key: value for key, value in values.items()
            if (key in IN_FLIGHT_GAUGES or key.startswith('peer.') and
                key.endswith('.queued_bytes')) and value != '0'}


class Probe:
    """A probe process (`argv` + its JSON spec, see `probe_main`), output parsed as it arrives."""

    def __init__(self, host: Host, spec: dict, env: dict[str, str],
                 argv: Sequence[str] = (sys.executable, os.path.abspath(__file__),
                                        'probe')) -> None:
        import threading
        self.received: dict[str, list[tuple[int, int, int, bool, int]]] = {}
        self.published: dict[str, list[tuple[int, int]]] = {}
        self.done: dict[str, int] = {}
        self.held: dict[str, int] = {}  # topic -> messages published before its hold_at
        self.matched: dict[str, int] = {}
        self.other: list[str] = []
        self.diagnostics: dict[str, dict[str, str]] = {}
        #: (level, message) of each /diagnostics status, the newest.
        self.levels: dict[str, tuple[int, str]] = {}
        self.level_history: dict[str, list[int]] = {}  # every level each status was at
        #: (name, level, message) of every /diagnostics status above OK, in arrival order.
        self.problems: list[tuple[str, int, str]] = []
        self.links: list[dict] = []
        self.ready = threading.Event()
        self._lock = threading.Lock()
        self.proc = host.popen([*argv, json.dumps(spec)], env=env, stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            words = line.split()
            with self._lock:
                if not words:
                    continue
                if words[0] == 'R' and len(words) == 7:
                    self.received.setdefault(words[1], []).append(
                        (int(words[2]), int(words[3]), int(words[4]), words[5] == '1',
                         int(words[6])))
                elif words[0] == 'P' and len(words) == 4:
                    self.published.setdefault(words[1], []).append((int(words[2]),
                                                                    int(words[3])))
                elif words[0] == 'DONE':
                    self.done[words[1]] = int(words[2])
                elif words[0] == 'HELD':
                    self.held[words[1]] = int(words[2])
                elif words[0] == 'MATCHED':
                    self.matched[words[1]] = int(words[2])
                elif words[0] == 'DIAG':
                    status = json.loads(line[5:])
                    self.diagnostics[status['name']] = status['values']
                    self.levels[status['name']] = (status['level'], status['message'])
                    self.level_history.setdefault(status['name'], []).append(status['level'])
                    if status['level']:
                        self.problems.append((status['name'], status['level'],
                                              status['message']))
                elif words[0] == 'LINK':
                    self.links.append(json.loads(line[5:]))
                elif words[0] == 'READY':
                    self.ready.set()
                else:
                    self.other.append(line.rstrip())

    def seqs(self, topic: str) -> list[int]:
        """Sequence numbers received on a topic, in arrival order."""
        with self._lock:
            return [r[0] for r in self.received.get(topic, [])]

    def rows(self, topic: str) -> list[tuple[int, int, int, bool, int]]:
        """(seq, sent_ns, recv_ns, intact, bytes) received on a topic, in arrival order."""
        with self._lock:
            return list(self.received.get(topic, []))

    def await_reports(self, name_end: str, more: int = 2, timeout_s: float = 20.0) -> bool:
        """
        Wait until `more` further /diagnostics statuses whose name ends with `name_end` arrive.

        What `diagnostics` then holds was reported after this call (the first report to
        arrive may have been made just before it): counters a test checks at the end.
        """
        mark = self._reports_of(name_end)
        return wait_until(lambda: self._reports_of(name_end) >= mark + more, timeout_s)

    def _reports_of(self, name_end: str) -> int:
        """Return how many /diagnostics statuses whose name ends with `name_end` arrived."""
        with self._lock:
            return sum(len(levels) for name, levels in self.level_history.items()
                       if name.endswith(name_end))

    def await_settled(self, *name_ends: str, timeout_s: float = 30.0) -> dict[str, dict]:
        """
        Wait until each node named (by the end of its /diagnostics name) has nothing on the way.

        Only reports made after this call count (as in `await_reports`); a node settles when its
        newest one shows `in_flight` empty. Return what was still on the way, by status name
        ({} once every node settled). A receiving reporter settled has had every sample it
        published acknowledged by this probe's reader, but the probe may still be printing
        some (its executor takes one sample per subscription in each pass): a caller that
        knows how many the reporter published waits until that many are printed.
        """
        marks = {end: self._reports_of(end) for end in name_ends}
        if not wait_until(lambda: all(self._reports_of(end) >= mark + 2
                                      for end, mark in marks.items()), timeout_s):
            return {end: {'reports': 'fewer than 2 after the call'} for end, mark in
                    marks.items() if self._reports_of(end) < mark + 2}

        def pending() -> dict[str, dict]:
            with self._lock:
                reports = dict(self.diagnostics)
            out: dict[str, dict] = {}
            for end in name_ends:
                named = [name for name in reports if name.endswith(end)]
                for name in named:
                    busy = in_flight(reports[name]) if any(
                        key in IN_FLIGHT_GAUGES or key.endswith('.queued_bytes')
                        for key in reports[name]) else {'gauges': 'none'}
                    if busy:
                        out[name] = busy
                if not named:
                    out[end] = {'reports': 'none'}
            return out
        wait_until(lambda: not pending(), timeout_s)
        return pending()

    def stop_publishing(self) -> None:
        """Tell every publisher of the probe to stop."""
        assert self.proc.stdin is not None
        self.proc.stdin.write('stop\n')
        self.proc.stdin.flush()

    def resume_publishing(self) -> None:
        """Let publishers held at their hold_at go on."""
        assert self.proc.stdin is not None
        self.proc.stdin.write('go\n')
        self.proc.stdin.flush()

    def close(self) -> None:
        """Stop the process (SIGINT, then harder)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)


class LineProcess:
    """A child process spoken to over stdin and read line by line as it prints (benches)."""

    def __init__(self, popen: subprocess.Popen) -> None:
        self.popen = popen
        self.lines: queue.Queue = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.popen.stdout:
            self.lines.put(line.strip())

    def send(self, text: str) -> None:
        """Write one line to the child's stdin."""
        self.popen.stdin.write(text + '\n')
        self.popen.stdin.flush()

    def wait_for(self, prefix: str, timeout: float) -> str:
        """Return the first line starting with prefix; raise TimeoutError after timeout s."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.05)
            except queue.Empty:
                continue
            if line.startswith(prefix):
                return line
        raise TimeoutError(f'no {prefix!r} line within {timeout} s')


def wait_until(predicate, timeout_s: float, poll_s: float = 0.1) -> bool:
    """Poll `predicate` until it holds or the deadline passes; return its last value."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())


def delivery_problems(count: int, rows: list[tuple[int, int, int, bool, int]], *,
                      ordered: bool) -> list[str]:
    """What is wrong with the deliveries of seqs 1..count: missing, twice, corrupt, order."""
    from collections import Counter
    seqs = [row[0] for row in rows]
    times = Counter(seqs)
    problems = []
    missing = sorted(set(range(1, count + 1)) - set(times))
    if missing:
        problems.append(f'{len(missing)} of {count} missing, e.g. {missing[:10]}')
    twice = sorted(seq for seq, n in times.items() if n > 1)
    if twice:
        problems.append(f'{len(twice)} delivered more than once, e.g. {twice[:10]}')
    extra = sorted(seq for seq in times if not 1 <= seq <= count)
    if extra:
        problems.append(f'unexpected seqs {extra[:10]}')
    corrupt = [row[0] for row in rows if not row[3]]
    if corrupt:
        problems.append(f'{len(corrupt)} corrupt payloads, e.g. {corrupt[:10]}')
    if ordered:
        seen: set[int] = set()
        first = [seq for seq in seqs if not (seq in seen or seen.add(seq))]
        if first != sorted(first):
            wrong = next(i for i in range(1, len(first)) if first[i] < first[i - 1])
            problems.append(f'out of order at position {wrong}: '
                            f'{first[max(0, wrong - 3):wrong + 3]}')
    return problems


if __name__ == '__main__':
    if len(sys.argv) >= 3 and sys.argv[1] == 'probe':
        sys.exit(probe_main(sys.argv[2:]))
    sys.exit('usage: python netlab.py probe <json spec>')
