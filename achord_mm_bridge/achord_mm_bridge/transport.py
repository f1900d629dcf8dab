"""
The socket loop: one thread that moves datagrams between a UDP socket and the engine.

Other threads talk to it through `send` (bounded: the engine's per-peer queue refuses with
FULL once `max_queued_bytes` wait) and `take_deliveries` (bounded: when `max_deliveries`
complete messages wait unread, the loop stops reading the socket, so the peer's ARQ holds
back instead of anything being dropped here). No rclpy: the node wires it to topics.
"""

from __future__ import annotations

from collections import Counter
import errno
import select
import socket
import sys
import threading
import time
from typing import Callable, Mapping

from achord_mm_bridge.engine import Delivery, Engine, LinkStats, SubmitResult
from achord_mm_bridge.engine_config import TimeSensitiveTopic
from achord_mm_bridge.framing import Channel, MAX_DATAGRAM_BYTES
from achord_mm_bridge.latest_slot import Sample
from achord_mm_bridge.peer_link import LinkView
from achord_mm_bridge.peers import Peer
from achord_mm_bridge.token_bucket import Allocation

RECV_BATCH = 512
EXPIRE_EVERY_S = 1.0
MAX_WAIT_S = 0.1
# Linux <netinet/in.h> (Python's socket module does not name them): DF on every datagram,
# never fragment, and ignore the kernel's path MTU cache (the bridge discovers its own).
IP_MTU_DISCOVER = getattr(socket, 'IP_MTU_DISCOVER', 10)
IP_PMTUDISC_PROBE = getattr(socket, 'IP_PMTUDISC_PROBE', 3)
IP_PMTUDISC_DONT = getattr(socket, 'IP_PMTUDISC_DONT', 0)


def set_dont_fragment(sock: socket.socket) -> str:
    """Set DF without the kernel's PMTU cap (IP_PMTUDISC_PROBE); return '' or why not."""
    if not sys.platform.startswith('linux'):
        return f'IP_PMTUDISC_PROBE is Linux only (this is {sys.platform})'
    try:
        sock.setsockopt(socket.IPPROTO_IP, IP_MTU_DISCOVER, IP_PMTUDISC_PROBE)
    except OSError as error:
        return f'IP_MTU_DISCOVER refused: {error.strerror}'
    return ''


def resolve_udp(host: str, port: int) -> tuple[str, int]:
    """Resolve a host name once (sendto with a name would resolve on every datagram)."""
    infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    return infos[0][4][:2]


class Transport:
    """Runs an `Engine` on a real UDP socket in its own thread."""

    def __init__(self, engine: Engine, *, bind_host: str, bind_port: int,
                 max_deliveries: int = 4096, socket_buffer_bytes: int = 4 * 1024 * 1024,
                 clock: Callable[[], float] = time.monotonic,
                 on_delivery: Callable[[], None] | None = None) -> None:
        self.engine = engine
        self.clock = clock
        self.on_delivery = on_delivery
        self.max_deliveries = max_deliveries
        self.counters: Counter[str] = Counter()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for option in (socket.SO_RCVBUF, socket.SO_SNDBUF):
            try:
                self.sock.setsockopt(socket.SOL_SOCKET, option, socket_buffer_bytes)
            except OSError:
                self.counters['socket_buffer_refused'] += 1
        self.sock.bind((bind_host, bind_port))
        self.address: tuple[str, int] = self.sock.getsockname()[:2]
        #: Whether links discover their path MTU; `pmtu_note` says why not (for the log).
        self.path_mtu_discovery = False
        self.pmtu_note = ''
        if engine.config.max_datagram_bytes > engine.config.datagram_bytes:
            self.pmtu_note = set_dont_fragment(self.sock)
            if not self.pmtu_note:
                self.path_mtu_discovery = engine.enable_path_mtu_discovery(self.clock())
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._lock = threading.Lock()
        self._running = False
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self.last_internal_error = ''

    def _fragment_again(self) -> None:
        """
        Clear DF: the local interface refuses even `datagram_bytes` (its MTU is smaller).

        With DF every datagram would be refused and the link would carry nothing; without,
        the kernel fragments as it did before discovery existed. Counted and said once in
        `pmtu_note` (the node WARNs on `pmtu_base_too_big`): lower datagram_bytes to fit.
        """
        try:
            self.sock.setsockopt(socket.IPPROTO_IP, IP_MTU_DISCOVER, IP_PMTUDISC_DONT)
        except OSError as error:
            self.counters['pmtu_dont_fragment_stuck'] += 1
            self.pmtu_note = f'IP_MTU_DISCOVER refused: {error.strerror}'
            return
        self.path_mtu_discovery = False
        self.engine.disable_path_mtu_discovery()
        self.counters['pmtu_base_too_big'] += 1
        self.pmtu_note = (f'the local interface refuses datagrams of datagram_bytes = '
                          f'{self.engine.config.datagram_bytes} with DF set (its MTU is '
                          'smaller): discovery off, the kernel fragments them; lower '
                          'datagram_bytes to fit the MTU')

    # -- called from other threads ----------------------------------------------------------

    def start(self) -> None:
        """Start the socket thread."""
        self._running = True
        self._thread = threading.Thread(target=self._run, name='mm_bridge_socket', daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and close the socket."""
        self._running = False
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.sock.close()
        self._wake_r.close()
        self._wake_w.close()

    def send(self, peer_id: str, topic: str, data: bytes, *,
             channel: Channel = Channel.ENVELOPE, codec: int = 0,
             priority: int | None = None, names: tuple[str, ...] = ()) -> SubmitResult:
        """Queue a message for a peer (thread-safe); FULL means slow down."""
        with self._lock:
            result = self.engine.submit(peer_id, topic, data, channel=channel, codec=codec,
                                        priority=priority, names=names)
        if result is SubmitResult.QUEUED:
            self._wake()
        return result

    def send_latest(self, peer_id: str, sample: Sample) -> SubmitResult:
        """Put a time-sensitive sample in its slot towards a peer (thread-safe)."""
        with self._lock:
            result = self.engine.submit_latest(peer_id, sample)
        if result is SubmitResult.QUEUED:
            self._wake()
        return result

    def take_latest(self) -> list[Sample]:
        """Return the time-sensitive samples that arrived, newest per key (thread-safe)."""
        with self._lock:
            return self.engine.take_latest(self.clock())

    def take_deliveries(self, limit: int = 1 << 30) -> list[Delivery]:
        """Return complete messages that arrived (thread-safe)."""
        with self._lock:
            delivered = self.engine.delivered
            count = min(limit, len(delivered))
            out = [delivered.popleft() for _ in range(count)]
        if out:
            self._wake()
        return out

    def stats(self) -> tuple[list[LinkStats], dict[str, int]]:
        """Return link figures and every counter (engine and socket) (thread-safe)."""
        with self._lock:
            links = self.engine.stats(self.clock())
            counters = dict(self.engine.counters)
        counters.update(self.counters)
        return links, counters

    def link_stats(self) -> list[LinkStats]:
        """Return link figures for a look between reports, averages left alone (thread-safe)."""
        with self._lock:
            return self.engine.stats(self.clock(), smooth=False)

    def link_views(self) -> dict[str, LinkView]:
        """Return per peer only what decides an early report: up, rate (thread-safe, cheap)."""
        with self._lock:
            return self.engine.link_views()

    def queued_bytes(self, peer_id: str) -> int:
        """Return bytes waiting for a peer's hop-by-hop ACK (cheap; for pacing senders)."""
        link = self.engine.links.get(peer_id)
        return max(0, link.queued_bytes) if link is not None else 0

    def update_peer(self, peer: Peer) -> None:
        """Apply an added or moved peer (thread-safe)."""
        with self._lock:
            self.engine.update_peer(peer, self.clock())
        self._wake()

    def set_topic_rates(self, allocations: Mapping[str, Allocation],
                        time_sensitive: Mapping[str, TimeSensitiveTopic]) -> None:
        """Apply changed topic shares to every link (thread-safe; queues are kept)."""
        with self._lock:
            self.engine.set_topic_rates(allocations, time_sensitive, self.clock())
        self._wake()

    def _wake(self) -> None:
        # Always write: checking a 'sleeping' flag first would race with the loop going to
        # sleep just after the check. A full wake socket means a wake-up is pending anyway.
        try:
            self._wake_w.send(b'\0')
        except OSError:
            pass

    # -- the socket thread ------------------------------------------------------------------

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as error:  # noqa: B902 - reported to the owner, not swallowed
            self.error = error
            self.counters['socket_thread_died'] += 1
            raise

    def _loop(self) -> None:
        sock = self.sock
        engine = self.engine
        recv = sock.recv
        sendto = sock.sendto
        dontwait = socket.MSG_DONTWAIT
        counters = self.counters
        lock = self._lock
        next_expire = self.clock() + EXPIRE_EVERY_S
        while self._running:
            out: list = []
            received = 0
            with lock:
                now = self.clock()
                delivered = engine.delivered
                room = self.max_deliveries - len(delivered)
                before = len(delivered)
                arrivals = engine.ts_arrivals
                while received < RECV_BATCH and room > len(delivered) - before:
                    try:
                        data = recv(MAX_DATAGRAM_BYTES, dontwait)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError as error:
                        # ICMP port unreachable from an earlier send, or similar: not fatal.
                        counters['socket_error_' + errno.errorcode.get(error.errno, 'other')] \
                            += 1
                        break
                    received += 1
                    try:
                        engine.receive(data, now)
                    except Exception as error:  # noqa: B902 - one datagram must not kill the link
                        counters['drop_internal_error'] += 1
                        self.last_internal_error = repr(error)
                got_new = len(delivered) > before or engine.ts_arrivals != arrivals
                if now >= next_expire:
                    engine.expire(now)
                    next_expire = now + EXPIRE_EVERY_S
                engine.poll(now, out)
                deadline = engine.next_deadline(now)
                full = len(delivered) >= self.max_deliveries
            if got_new and self.on_delivery is not None:
                self.on_delivery()
            failed: dict[tuple, str] = {}
            too_big: set[tuple[tuple, int]] = set()
            for datagram, addr in out:
                try:
                    sendto(datagram, addr)
                except (BlockingIOError, InterruptedError):
                    counters['send_would_block'] += 1
                except OSError as error:
                    if error.errno == errno.EMSGSIZE and self.path_mtu_discovery:
                        # DF set: larger than the local MTU. A probe that failed, or the
                        # path shrank: the engine takes it (counted there), not an error.
                        too_big.add((addr, len(datagram)))
                        continue
                    name = errno.errorcode.get(error.errno, 'other')
                    counters['send_error_' + name] += 1
                    failed[addr] = name
            if failed or too_big:
                with lock:
                    now = self.clock()
                    for addr, name in failed.items():
                        engine.send_failed(addr, name, now)
                    for addr, size in sorted(too_big, key=lambda item: item[1]):
                        engine.send_too_big(addr, size, now)
                    if any(size <= engine.config.datagram_bytes for _, size in too_big):
                        self._fragment_again()
            counters['datagrams_received'] += received
            counters['datagrams_sent'] += len(out)
            if out or (received >= RECV_BATCH and not full):
                continue
            timeout = min(MAX_WAIT_S, max(0.0, deadline - self.clock()))
            waiting = [self._wake_r] if full else [sock, self._wake_r]
            readable, _, _ = select.select(waiting, [], [], timeout)
            if self._wake_r in readable:
                try:
                    while self._wake_r.recv(4096):
                        pass
                except BlockingIOError:
                    pass
