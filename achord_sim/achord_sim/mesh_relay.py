"""
The simulated mesh radio network between the MM bridges of one machine, as one relay thread.

Each base/robot member M has an address on the mesh: a UDP socket on host:mesh_port_M that
the relay owns. M's bridge sends from host:bridge_port_M; a datagram arriving on D's mesh
address from S's bridge port goes from S to D. It is forwarded hop by hop, each relay asking
the snapshot current at that moment for its next hop (routes change under a datagram in flight
as they do on a real mesh). Every member, dropped radios included, has ONE transmitter: the
datagrams it sends and relays for everyone share its airtime (`Airtime.transmit`, rate and loss
of the hop taken), queue with tail drop, and are lost after using their airtime. At D the
datagram leaves from S's mesh address to D's bridge port, so D's bridge sees it come from S.
Datagrams from any other address are counted as strangers and dropped. No rclpy: the world
node builds snapshots (`mesh_channel.build_snapshot`) and hands them over with set_snapshot.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
import heapq
import random
import selectors
import socket
import threading
import time
from typing import Any, Callable, Mapping

from achord_sim.airtime import Airtime, Outcome
from achord_sim.mesh_channel import MeshSnapshot

Address = tuple[str, int]

# A datagram that has made this many hops is dropped: only a route change racing it could make
# it wander that far (the routes of one snapshot never loop).
MAX_HOPS = 32


@dataclass(frozen=True)
class Endpoint:
    """A member that runs an MM bridge: its mesh port (0: the OS picks) and its bridge's port."""

    mesh_port: int
    bridge_port: int


@dataclass
class _PairCounters:
    offered: int = 0
    delivered: int = 0
    delivered_bytes: int = 0
    queue_drops: int = 0
    no_route: int = 0
    ttl_expired: int = 0
    send_errors: int = 0
    max_hops: int = 0
    lost_at_hop: Counter[int] = field(default_factory=Counter)
    hops: Counter[int] = field(default_factory=Counter)

    def as_dict(self, src: str, dst: str) -> dict[str, Any]:
        return {'src': src, 'dst': dst, 'offered': self.offered, 'delivered': self.delivered,
                'delivered_bytes': self.delivered_bytes,
                'lost': sum(self.lost_at_hop.values()),
                'lost_at_hop': {str(k): v for k, v in sorted(self.lost_at_hop.items())},
                'queue_drops': self.queue_drops, 'no_route': self.no_route,
                'ttl_expired': self.ttl_expired, 'send_errors': self.send_errors,
                'max_hops': self.max_hops,
                'hops': {str(k): v for k, v in sorted(self.hops.items())}}


class MeshRelay:
    """Carries datagrams between bridges over the current mesh snapshot, hop by hop."""

    def __init__(self, endpoints: Mapping[str, Endpoint], *, seed: int,
                 host: str = '127.0.0.1', now: Callable[[], float] = time.monotonic,
                 max_queue_s: float = 0.25, latency_s: float = 0.002) -> None:
        if not max_queue_s >= 0.0 or not latency_s >= 0.0:
            raise ValueError(f'max_queue_s = {max_queue_s} and latency_s = {latency_s} '
                             'must be >= 0')
        ports = [e.bridge_port for e in endpoints.values()]
        if len(set(ports)) != len(ports):
            raise ValueError(f'bridge ports {sorted(ports)} must be distinct')
        self._host = host
        self._seed = seed
        self._now = now
        self._max_queue_s = max_queue_s
        self._latency_s = latency_s
        self._endpoints = dict(endpoints)
        self._by_bridge_port = {e.bridge_port: m for m, e in self._endpoints.items()}
        self._sockets: dict[str, socket.socket] = {}
        try:
            for member, endpoint in sorted(self._endpoints.items()):
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self._sockets[member] = sock
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
                sock.bind((host, endpoint.mesh_port))
                sock.setblocking(False)
        except OSError:
            self._close_sockets()
            raise
        self.mesh_addresses: Mapping[str, Address] = {
            m: s.getsockname() for m, s in self._sockets.items()}
        self._snapshot: MeshSnapshot | None = None
        self._transmitters: dict[str, Airtime] = {}
        self._pairs: dict[tuple[str, str], _PairCounters] = {}
        self._counters: Counter[str] = Counter()
        self._events: list[tuple[float, int, str, str, str, bytes, int]] = []
        self._sequence = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name='mesh-relay', daemon=True)

    def mesh_address(self, member: str) -> Address:
        """Return member's address on the mesh: where its peers' bridges send to it."""
        return self.mesh_addresses[member]

    def start(self) -> 'MeshRelay':
        """Start relaying in a background thread."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and close the sockets (datagrams still in flight are dropped)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self._close_sockets()

    def __enter__(self) -> 'MeshRelay':
        return self.start()

    def __exit__(self, *_: object) -> None:
        self.stop()

    def set_snapshot(self, snapshot: MeshSnapshot) -> None:
        """Use this mesh from the next hop on (an atomic swap; any thread may call it)."""
        self._snapshot = snapshot

    def stats(self) -> dict[str, Any]:
        """Return a JSON-able copy of every counter (safe from any thread)."""
        with self._lock:
            return {
                'pairs': {f'{s}->{d}': c.as_dict(s, d)
                          for (s, d), c in sorted(self._pairs.items())},
                'transmitters': {m: {'sent': t.counters.sent, 'busy_s': t.counters.busy_s,
                                     'delivered': t.counters.delivered,
                                     'delivered_bytes': t.counters.delivered_bytes,
                                     'lost': t.counters.lost,
                                     'queue_drops': t.counters.queue_drops}
                                 for m, t in sorted(self._transmitters.items())},
                'strangers': self._counters['strangers'],
                'self_addressed': self._counters['self_addressed'],
                'receive_errors': self._counters['receive_errors'],
                'in_flight': len(self._events),
            }

    def _close_sockets(self) -> None:
        for sock in self._sockets.values():
            sock.close()

    def _loop(self) -> None:
        selector = selectors.DefaultSelector()
        for member, sock in self._sockets.items():
            selector.register(sock, selectors.EVENT_READ, member)
        while not self._stop.is_set():
            timeout = 0.05
            if self._events:
                timeout = max(0.0, min(timeout, self._events[0][0] - self._now()))
            for key, _ in selector.select(timeout):
                self._receive_all(key.fileobj, key.data)
            self._run_due()
        selector.close()

    def _receive_all(self, sock: Any, dst: str) -> None:
        while True:
            try:
                data, source = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ICMP port unreachable from a stopped bridge: keep relaying
                with self._lock:
                    self._counters['receive_errors'] += 1
                continue
            with self._lock:
                src = self._by_bridge_port.get(source[1]) if source[0] == self._host else None
                if src is None:
                    self._counters['strangers'] += 1
                elif src == dst:
                    self._counters['self_addressed'] += 1
                else:
                    self._pair(src, dst).offered += 1
                    self._transmit(self._now(), src, src, dst, data, 0)

    def _run_due(self) -> None:
        now = self._now()
        while self._events and self._events[0][0] <= now:
            at_s, _, member, src, dst, data, hops = heapq.heappop(self._events)
            with self._lock:
                if member == dst:
                    self._deliver(src, dst, data, hops)
                else:
                    self._transmit(at_s, member, src, dst, data, hops)

    def _pair(self, src: str, dst: str) -> _PairCounters:
        counters = self._pairs.get((src, dst))
        if counters is None:
            counters = self._pairs[src, dst] = _PairCounters()
        return counters

    def _transmitter(self, member: str) -> Airtime:
        airtime = self._transmitters.get(member)
        if airtime is None:
            # Seeded by name, so a member's losses do not depend on when others appeared.
            airtime = Airtime(random.Random(f'{self._seed}:{member}'),
                              max_queue_s=self._max_queue_s, latency_s=self._latency_s)
            self._transmitters[member] = airtime
        return airtime

    def _transmit(self, at_s: float, member: str, src: str, dst: str, data: bytes,
                  hops: int) -> None:
        """Send the datagram one hop on from member (it has made `hops` hops so far)."""
        counters = self._pair(src, dst)
        snapshot = self._snapshot
        nxt = snapshot.next_hop(member, dst) if snapshot is not None else None
        hop = snapshot.hop(member, nxt) if snapshot is not None and nxt is not None else None
        if hop is None:
            counters.no_route += 1
            return
        if hops >= MAX_HOPS:
            counters.ttl_expired += 1
            return
        sent = self._transmitter(member).transmit(
            at_s, len(data), loss=hop.loss, rate_bytes_per_s=hop.rate_bytes_per_s)
        if sent.outcome is Outcome.QUEUE_DROP:
            counters.queue_drops += 1
        elif sent.outcome is Outcome.LOST:
            counters.lost_at_hop[hops + 1] += 1
        elif sent.outcome is Outcome.LINK_DOWN:
            counters.no_route += 1
        else:
            assert sent.arrive_s is not None
            self._sequence += 1
            heapq.heappush(self._events,
                           (sent.arrive_s, self._sequence, nxt, src, dst, data, hops + 1))

    def _deliver(self, src: str, dst: str, data: bytes, hops: int) -> None:
        counters = self._pair(src, dst)
        try:
            self._sockets[src].sendto(data, (self._host, self._endpoints[dst].bridge_port))
        except OSError:
            counters.send_errors += 1  # the bridge is not listening (yet): the frame is lost
            return
        counters.delivered += 1
        counters.delivered_bytes += len(data)
        counters.hops[hops] += 1
        counters.max_hops = max(counters.max_hops, hops)
