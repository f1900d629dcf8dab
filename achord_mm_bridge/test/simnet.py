"""A deterministic in-memory network between engines, for exact tests without sockets."""

from __future__ import annotations

import heapq
import math
import random

from achord_mm_bridge.aead import AeadSealer
from achord_mm_bridge.auth import Authenticator
from achord_mm_bridge.engine import Engine
from achord_mm_bridge.engine_config import EngineConfig
from achord_mm_bridge.peers import Peer, PeerTable

KEY = bytes(range(32))


def make_mesh(names: list[str], *, rate: float = 1e6, key: bytes | None = KEY,
              **overrides) -> dict[str, Engine]:
    """Return engines that all know each other (addresses are their names)."""
    engines = {}
    for name in names:
        table = PeerTable(name, [Peer(o, o, 1, rate) for o in names if o != name],
                          default_rate_bytes_per_s=rate, accept_announced=True)
        engines[name] = Engine(EngineConfig(robot_id=name, epoch=1, **overrides), table,
                               Authenticator(key), 0.0, resolve=lambda host, port: host)
    return engines


def make_pair(*, rate: float = 1e6, key: bytes | None = KEY, epoch_a: int = 1,
              epoch_b: int = 1, aead: str | None = None, **overrides
              ) -> tuple[Engine, Engine]:
    """
    Return engines 'a' and 'b' that know each other (addresses are their names).

    `aead` names a cipher: the engines then encrypt (aead.AeadSealer) instead of HMAC.
    """
    def engine(name: str, other: str, epoch: int) -> Engine:
        table = PeerTable(name, [Peer(other, other, 1, rate)], default_rate_bytes_per_s=rate,
                          accept_announced=True)
        config = EngineConfig(robot_id=name, epoch=epoch, **overrides)
        auth = (AeadSealer(key, cipher=aead) if aead and key else Authenticator(key))
        return Engine(config, table, auth, 0.0, resolve=lambda host, port: host)
    return engine('a', 'b', epoch_a), engine('b', 'a', epoch_b)


class SimNet:
    """Carries datagrams between named engines with a delay, seeded loss and cuts."""

    def __init__(self, engines: dict[str, Engine], *, delay_s: float = 0.002,
                 loss: float = 0.0, seed: int = 1, jitter_s: float = 0.0,
                 duplicate: float = 0.0) -> None:
        self.engines = engines
        self.delay_s = delay_s
        self.loss = loss
        self.jitter_s = jitter_s
        self.duplicate = duplicate
        self.rng = random.Random(seed)
        self.now = 0.0
        self.queue: list[tuple[float, int, str, bytes]] = []
        self.cut = False
        self.tap: list[tuple[str, bytes]] = []
        self.sent = 0
        self._n = 0
        #: Longest simulated step when nothing is due (shorter: a test acts more often).
        self.max_step_s = 0.5
        #: Path MTU (largest UDP payload): longer datagrams vanish on the way (None: any).
        self.mtu: int | None = None
        #: Local MTU: longer datagrams are refused at the sender (EMSGSIZE, None: any).
        self.local_mtu: int | None = None
        self.too_big = 0

    def step(self) -> None:
        """Let every engine send, deliver what is due, advance time to the next event."""
        for name, engine in self.engines.items():
            engine.expire(self.now)
            out: list = []
            engine.poll(self.now, out)
            for datagram, addr in out:
                if self.local_mtu is not None and len(datagram) > self.local_mtu:
                    self.too_big += 1
                    engine.send_too_big(addr, len(datagram), self.now)
                    continue
                self.sent += 1
                self.tap.append((addr, datagram))
                if self.cut or self.rng.random() < self.loss:
                    continue
                if self.mtu is not None and len(datagram) > self.mtu:
                    continue
                copies = 2 if self.rng.random() < self.duplicate else 1
                for _ in range(copies):
                    self._n += 1
                    arrival = self.now + self.delay_s + self.rng.random() * self.jitter_s
                    heapq.heappush(self.queue, (arrival, self._n, addr, datagram))
        while self.queue and self.queue[0][0] <= self.now:
            _, _, addr, datagram = heapq.heappop(self.queue)
            self.engines[addr].receive(datagram, self.now)
        nxt = min([e.next_deadline(self.now) for e in self.engines.values()]
                  + [self.queue[0][0] if self.queue else math.inf])
        self.now = max(self.now + 1e-6, min(nxt, self.now + self.max_step_s))

    def run_until(self, done, *, limit_s: float) -> bool:
        """Step until done() or simulated time passes limit_s; return done()."""
        end = self.now + limit_s
        while self.now < end:
            if done():
                return True
            self.step()
        return done()


class BottleneckNet(SimNet):
    """
    A star: every datagram to `bottleneck` (the base) queues in one FIFO of `rate` bytes/s.

    The queue holds at most `buffer_s` seconds of its rate (tail drop beyond, counted in
    `tail_drops`); random `loss` strikes after the queue, on arrival (a lost radio frame used
    its airtime). Other directions only see `delay_s` and `loss`. Senders are not told `rate`.
    """

    def __init__(self, engines: dict[str, Engine], *, bottleneck: str, rate: float,
                 buffer_s: float = 0.2, **kwargs) -> None:
        super().__init__(engines, **kwargs)
        self.bottleneck = bottleneck
        self.rate = rate
        self.buffer_s = buffer_s
        self.free_at = 0.0
        self.tail_drops = 0
        self.carried: dict[str, int] = {}

    def step(self) -> None:
        """Send, queue at the bottleneck, deliver what is due, advance time."""
        for name, engine in self.engines.items():
            engine.expire(self.now)
            out: list = []
            engine.poll(self.now, out)
            for datagram, addr in out:
                self.sent += 1
                self.tap.append((addr, datagram))
                if self.cut:
                    continue
                depart = self.now
                if addr == self.bottleneck:
                    start = max(self.now, self.free_at)
                    if start - self.now > self.buffer_s:
                        self.tail_drops += 1
                        continue
                    depart = self.free_at = start + (len(datagram) + 28) / self.rate
                    self.carried[name] = self.carried.get(name, 0) + len(datagram) + 28
                if self.rng.random() < self.loss:
                    continue
                self._n += 1
                heapq.heappush(self.queue, (depart + self.delay_s, self._n, addr, datagram))
        while self.queue and self.queue[0][0] <= self.now:
            _, _, addr, datagram = heapq.heappop(self.queue)
            self.engines[addr].receive(datagram, self.now)
        nxt = min([e.next_deadline(self.now) for e in self.engines.values()]
                  + [self.queue[0][0] if self.queue else math.inf])
        self.now = max(self.now + 1e-6, min(nxt, self.now + self.max_step_s))
