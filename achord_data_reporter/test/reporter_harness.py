"""Two reporter cores wired by an in-memory network that can lose, duplicate and reorder."""

from __future__ import annotations

import random

from achord_common.team_key import TeamKeys
from achord_data_reporter.config import build_config
from achord_data_reporter.envelope_auth import EndToEndAuth
from achord_data_reporter.reporter import Reporter
from achord_data_reporter.store import Store


class FakeClock:
    """A clock the test moves by hand."""

    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> float:
        self.t += dt
        return self.t


def make_config(robot_id, topics, **extra):
    values = {'robot_id': robot_id, 'store_dir': '', 'topic_names': [t['name'] for t in topics]}
    values.update(extra)
    for t in topics:
        for key, value in t.items():
            if key != 'name':
                values[f"topics.{t['name']}.{key}"] = value
    return build_config(values)


TOPICS = [
    {'name': 'map', 'type': 'std_msgs/msg/String', 'data_class': 'key',
     'destinations': ['base'], 'codec': 'bzip2'},
    {'name': 'artifacts', 'type': 'std_msgs/msg/String', 'data_class': 'mission-critical',
     'destinations': ['base'], 'codec': 'zlib'},
]


class Pair:
    """spot1 sends to base; the wire loses/duplicates/reorders with a seeded RNG."""

    def __init__(self, clock, *, loss=0.0, dup=0.0, reorder=0.0, seed=0, paths=('', ''),
                 topics=TOPICS, keys=(TeamKeys(None), TeamKeys(None)), receiver_extra=None,
                 **extra):
        self.clock = clock
        self.rng = random.Random(seed)
        self.loss, self.dup, self.reorder = loss, dup, reorder
        self.topics = topics
        self.extra = extra
        self.receiver_extra = dict(extra, **(receiver_extra or {}))  # the base's own values
        self.paths = paths
        self.keys = list(keys)  # (sender, receiver); change one, then restart() that side
        self.delivered = []
        self.wire_bytes = {'data': 0, 'ack': 0}
        self.connected = True
        self.sender = self._make('spot1', 0)
        self.receiver = self._make('base', 1)

    def _make(self, robot, index):
        cfg = make_config(robot, self.topics if robot == 'spot1' else [],
                          **(self.extra if robot == 'spot1' else self.receiver_extra))
        store = Store(self.paths[index])
        return Reporter(cfg, store, now=self.clock(), auth=EndToEndAuth(self.keys[index]))

    def restart(self, which):
        old = getattr(self, which)
        old.store._db.close()  # a kill: nothing staged is flushed
        if old.store._lock is not None:
            old.store._lock.close()
        setattr(self, which, self._make('spot1' if which == 'sender' else 'base',
                                        0 if which == 'sender' else 1))

    def _wire(self, items):
        out = []
        for item in items:
            if not self.connected or self.rng.random() < self.loss:
                continue
            out.append(item)
            if self.rng.random() < self.dup:
                out.append(item)
        if self.reorder:
            self.rng.shuffle(out) if self.rng.random() < self.reorder else None
        return out

    def step(self, dt=0.01):
        now = self.clock.advance(dt)
        sent = self.sender.tick(now)
        for env in self._wire(sent.envelopes):
            self.wire_bytes['data'] += len(env.payload) + 96
            self.receiver.on_envelope(env, now)
        got = self.receiver.tick(now)
        self.delivered.extend(got.deliveries)
        self.receiver.mark_published()
        for ack in self._wire(got.acks):
            self.wire_bytes['ack'] += 64 + 16 * len(ack.ranges)
            self.sender.on_ack(ack, now)
        return sent, got

    def run(self, seconds, dt=0.01):
        for _ in range(int(seconds / dt)):
            self.step(dt)

    def seqs(self, topic):
        return [d.seq for d in self.delivered if d.topic == topic]
