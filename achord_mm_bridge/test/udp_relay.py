"""A lossy UDP relay on 127.0.0.1 (real sockets) to put between two transports in tests."""

from __future__ import annotations

import random
import select
import socket
import threading


class LossyRelay:
    """
    Forwards a->b and b->a datagrams, dropping each with a seeded probability.

    Transport A sends to `port_for_a`, B sends to `port_for_b`. `cut` drops everything.
    `addr_a` and `addr_b` may be set after construction, before the transports send: so
    they can bind port 0 (a port nobody holds) and be told the relay's ports.
    """

    def __init__(self, addr_a: tuple | None = None, addr_b: tuple | None = None, *,
                 loss: float, seed: int) -> None:
        self.addr_a = addr_a
        self.addr_b = addr_b
        self.loss = loss
        self.rng = random.Random(seed)
        self.cut = False
        self.dropped = 0
        self.forwarded = 0
        self.from_a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.from_b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for sock in (self.from_a, self.from_b):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)
            sock.bind(('127.0.0.1', 0))
            sock.setblocking(False)
        self.port_for_a = self.from_a.getsockname()[1]
        self.port_for_b = self.from_b.getsockname()[1]
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        routes = {self.from_a: (self.from_b, 'addr_b'), self.from_b: (self.from_a, 'addr_a')}
        while self._running:
            readable, _, _ = select.select(list(routes), [], [], 0.05)
            for sock in readable:
                out, to = routes[sock]
                addr = getattr(self, to)
                for _ in range(256):
                    try:
                        data = sock.recv(65535)
                    except BlockingIOError:
                        break
                    if self.cut or self.rng.random() < self.loss:
                        self.dropped += 1
                        continue
                    self.forwarded += 1
                    try:
                        out.sendto(data, addr)
                    except OSError:
                        pass

    def close(self) -> None:
        """Stop and close the sockets."""
        self._running = False
        self._thread.join(timeout=2)
        self.from_a.close()
        self.from_b.close()
