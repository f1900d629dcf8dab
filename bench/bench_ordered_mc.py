#!/usr/bin/env python3
"""Ordered vs unordered mission-critical data through the real Data Reporter cores, paired.

Run: python bench/bench_ordered_mc.py [--seed N] [--loss P]   (from the repo root)

One robot's reporter sends artifacts (mission-critical, 20 kB each, one a second) and telemetry
(key, 6 kB, five a second) to the base's reporter over an in-memory link: 60 kB/s, a seeded
datagram loss each way, a 30 s outage from t = 20 s. The link's loss draws come from one seeded
RNG per direction, so both runs see the same loss process; only the base's
`topics.artifacts.ordered` differs. The cores are the suite's own (achord_data_reporter.reporter)
with simulated time; no model of ordering. Prints the robot's backlog (its buffer_status) after
the reconnect for both, and the resends each made. Nothing here asserts.
"""

from __future__ import annotations

import argparse
import pathlib
import random
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'achord_data_reporter'))

from achord_data_reporter.config import build_config  # noqa: E402
from achord_data_reporter.records import PeerLinkData  # noqa: E402
from achord_data_reporter.reporter import ENVELOPE_OVERHEAD_BYTES, Reporter  # noqa: E402
from achord_data_reporter.store import Store  # noqa: E402

RATE = 60_000.0
DT = 0.02
OUTAGE = (20.0, 50.0)
END_S = 150.0


def _config(robot: str, *, ordered: bool, send: bool):
    values = {'robot_id': robot, 'store_dir': '', 'topic_names': ['artifacts', 'telemetry'],
              'default_rate_bytes_per_s': RATE}
    for name, data_class in (('artifacts', 'mission-critical'), ('telemetry', 'key')):
        p = f'topics.{name}.'
        values.update({p + 'type': 'std_msgs/msg/String', p + 'data_class': data_class,
                       p + 'destinations': ['base'] if send else [], p + 'codec': 'none'})
    if not send:
        values['topics.artifacts.ordered'] = ordered
    return build_config(values)


def run(*, ordered: bool, seed: int, loss: float) -> dict:
    """Run one mission of the link; return the backlog curve after reconnect and counters."""
    t = 1000.0
    robot = Reporter(_config('spot1', ordered=False, send=True), Store(''), now=t)
    base = Reporter(_config('base', ordered=ordered, send=False), Store(''), now=t)
    wire = {'up': random.Random(f'{seed}:up'), 'down': random.Random(f'{seed}:down')}
    payload = random.Random(seed)
    in_flight: list[tuple[float, object]] = []  # (arrival time, envelope) towards the base
    budget_free_at = t
    curve, mc_curve = [], []
    sent = {'artifacts': 0, 'telemetry': 0}
    steps = int(END_S / DT)
    for k in range(steps):
        t += DT
        elapsed = k * DT
        up = not OUTAGE[0] <= elapsed < OUTAGE[1]
        for topic, period, size in (('artifacts', 1.0, 20_000), ('telemetry', 0.2, 6000)):
            due = min(int(elapsed / period) + 1, int(100.0 / period))
            while sent[topic] < due:
                robot.on_local(topic, payload.randbytes(size), None, t)
                sent[topic] += 1
        queued = max(0.0, (budget_free_at - t) * RATE)
        robot.on_link_status([PeerLinkData('base', up, RATE, int(queued))], t)
        out = robot.tick(t)
        for env in out.envelopes:
            size = len(env.payload) + ENVELOPE_OVERHEAD_BYTES
            budget_free_at = max(budget_free_at, t) + size / RATE  # airtime, even if lost
            if up and wire['up'].random() >= loss:
                in_flight.append((budget_free_at + 0.01, env))
        arrived = [e for a, e in in_flight if a <= t]
        in_flight = [(a, e) for a, e in in_flight if a > t]
        for env in arrived:
            base.on_envelope(env, t)
        got = base.tick(t)
        base.mark_published()
        robot.mark_published()
        for ack in got.acks:
            if up and wire['down'].random() >= loss:
                robot.on_ack(ack, t)
        if elapsed >= OUTAGE[1] and k % int(1.0 / DT) == 0:
            status = robot.buffer_status(t)
            mc = sum(e.queued_bytes for e in status.topics if e.topic == 'artifacts')
            curve.append((round(elapsed - OUTAGE[1]), status.total_bytes))
            mc_curve.append((round(elapsed - OUTAGE[1]), mc))
    drained = next((s for s, b in curve if b == 0), None)
    first_minute = [b for s, b in curve if s <= 60]
    return {'curve': curve, 'mc_curve': mc_curve, 'peak': max(b for _, b in curve),
            'mc_peak': max(b for _, b in mc_curve),
            'mean_60s': sum(first_minute) / max(1, len(first_minute)),
            'drained_after_s': drained, 'resends': robot.counters.get('resends', 0),
            'duplicates_at_base': base.counters.get('duplicates', 0),
            'held_at_base': base.counters.get('held', 0)}


def main() -> int:
    """Run both variants with the same seed and print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--loss', type=float, default=0.05)
    args = parser.parse_args()
    print(f'seed {args.seed}, datagram loss {args.loss:.0%} each way, link {RATE / 1000:.0f} '
          f'kB/s, outage {OUTAGE[0]:.0f}-{OUTAGE[1]:.0f} s')
    results = {name: run(ordered=ordered, seed=args.seed, loss=args.loss)
               for name, ordered in (('ordered', True), ('unordered', False))}
    print(f"{'':<34}{'ordered':>12}{'unordered':>12}")
    rows = (('peak backlog after reconnect (kB)', lambda r: f"{r['peak'] / 1000:.0f}"),
            ('mean backlog, 60 s after (kB)', lambda r: f"{r['mean_60s'] / 1000:.0f}"),
            ('peak MC backlog after reconnect (kB)', lambda r: f"{r['mc_peak'] / 1000:.0f}"),
            ('drained after (s)', lambda r: str(r['drained_after_s'])),
            ('resends (robot)', lambda r: str(r['resends'])),
            ('duplicates at the base', lambda r: str(r['duplicates_at_base'])),
            ('held at the base', lambda r: str(r['held_at_base'])))
    for label, fmt in rows:
        print(f'{label:<34}' + ''.join(f'{fmt(r):>12}' for r in results.values()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
