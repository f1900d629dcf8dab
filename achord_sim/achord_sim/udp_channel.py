"""
A simulated radio link between two UDP endpoints on this machine, as a relay thread.

Both ends send to the relay's port; the relay knows each end by its address and forwards to
the other one through `Airtime` (rate, queue, loss) per direction. Datagrams from any other
address are counted and dropped. No rclpy: the world node owns relays and sets their quality.
"""

from __future__ import annotations

import heapq
import random
import selectors
import socket
import threading
import time
from typing import Callable

from achord_sim.airtime import Airtime

Address = tuple[str, int]


class UdpLinkRelay:
    """Relays datagrams between end a and end b with per-direction airtime and loss."""

    def __init__(self, a: Address, b: Address, *, seed: int, host: str = '127.0.0.1',
                 port: int = 0, now: Callable[[], float] = time.monotonic) -> None:
        self._ends = (a, b)
        self._now = now
        rng = random.Random(seed)
        self.directions = {a: Airtime(random.Random(rng.random())),
                           b: Airtime(random.Random(rng.random()))}
        self.strangers = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self._sock.bind((host, port))
        self._sock.setblocking(False)
        self.address: Address = self._sock.getsockname()
        self._lock = threading.Lock()
        self._pending: list[tuple[float, int, bytes, Address]] = []
        self._count = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=f'relay-{self.address[1]}',
                                        daemon=True)

    def start(self) -> 'UdpLinkRelay':
        """Start relaying in a background thread."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and close the socket."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._sock.close()

    def set_quality(self, *, loss: float, rate_bytes_per_s: float) -> None:
        """Set both directions' loss probability and rate (a symmetric link)."""
        with self._lock:
            for airtime in self.directions.values():
                airtime.set_quality(loss=loss, rate_bytes_per_s=rate_bytes_per_s)

    def _loop(self) -> None:
        selector = selectors.DefaultSelector()
        selector.register(self._sock, selectors.EVENT_READ)
        while not self._stop.is_set():
            timeout = 0.05
            if self._pending:
                timeout = max(0.0, min(timeout, self._pending[0][0] - self._now()))
            if selector.select(timeout):
                self._receive_all()
            self._send_due()
        selector.close()

    def _receive_all(self) -> None:
        while True:
            try:
                data, source = self._sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ICMP port unreachable from a stopped end: keep relaying
                continue
            if source not in self.directions:
                self.strangers += 1
                continue
            target = self._ends[1] if source == self._ends[0] else self._ends[0]
            with self._lock:
                arrive = self.directions[source].admit(self._now(), len(data))
            if arrive is not None:
                self._count += 1
                heapq.heappush(self._pending, (arrive, self._count, data, target))

    def _send_due(self) -> None:
        now = self._now()
        while self._pending and self._pending[0][0] <= now:
            _, _, data, target = heapq.heappop(self._pending)
            try:
                self._sock.sendto(data, target)
            except OSError:
                pass  # the far end is not listening (yet): the radio frame is simply lost
