#!/usr/bin/env python3
"""Measure the comms model against the figures of issue 6 and print them.

Run: PYTHONPATH=achord_comms_model python3 bench/bench_comms_model.py   (from the repo root)
Prints one line per figure: measured value, target, and whether the target is met. The
numbers depend on the machine; nothing here asserts.
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import statistics
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / 'achord_comms_model'))

import numpy as np  # noqa: E402

from achord_comms_model.connectivity_map import (bottleneck_grid, GridSpec,  # noqa: E402
                                                 MapScaling)
from achord_comms_model.fit import fit_from_snr  # noqa: E402
from achord_comms_model.irm import Irm, IrmNodeType  # noqa: E402
from achord_comms_model.mesh import Mesh  # noqa: E402
from achord_comms_model.propagation import PathLossModel  # noqa: E402

S = 1_000_000_000


def _report(name: str, value: float, unit: str, target: float, better: str = 'lower',
            extra: str = '') -> None:
    ok = value <= target if better == 'lower' else value >= target
    sign = '<=' if better == 'lower' else '>='
    print(f'{name:<58} {value:10.3f} {unit:<4} (target {sign} {target:g} {unit}) '
          f"{'OK' if ok else 'MISSED'}{extra}")


def _timed(fn, repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def bench_map(rng: np.random.Generator, repeats: int) -> None:
    mesh = Mesh(now=lambda: 0.0)
    mesh.set_node('base', 'base', (20.0, 500.0))
    # 20 radios along a winding tunnel, 40-60 m apart, as dropped in the field.
    x, y = 20.0, 500.0
    for k in range(20):
        x += rng.uniform(40, 60)
        y += rng.uniform(-15, 15)
        mesh.set_node(f'r{k}', 'radio', (x, y))
    grid = GridSpec(0.0, 0.0, 1.0, 1000, 1000)
    scaling = MapScaling()

    def once() -> None:
        pos, bottleneck, tx, noise = mesh.relay_bottlenecks()
        snr = bottleneck_grid(grid, pos, bottleneck, relay_tx_power_dbm=tx,
                              relay_noise_dbm=noise)
        scaling.to_occupancy(snr)

    times = _timed(once, repeats)
    _report('connectivity map 1000x1000 cells, 20 radios (+ int8 cells)',
            statistics.median(times), 's', 0.5, extra=f'  max {max(times):.3f} s')


def bench_mesh(rng: np.random.Generator, repeats: int) -> None:
    clock = [0.0]
    mesh = Mesh(now=lambda: clock[0])
    mesh.set_node('base', 'base', (0.0, 0.0))
    for k in range(500):
        mesh.set_node(f'r{k}', 'radio', tuple(rng.uniform(0, 2000, 2)))
    robots = [f'spot{k}' for k in range(6)]
    positions = {r: rng.uniform(0, 2000, 2) for r in robots}
    for r in robots:
        mesh.set_node(r, 'robot', tuple(positions[r]))
    # Some fresh measured links, as the bridges report them.
    for k in range(0, 100, 2):
        mesh.report_link(f'r{k}', f'r{k + 1}', float(rng.uniform(0, 40)), clock[0])
    mesh.routes()

    def tick() -> None:
        for r in robots:
            positions[r] = positions[r] + rng.uniform(-1, 1, 2)
            mesh.set_node(r, 'robot', tuple(positions[r]))
        mesh.routes()

    times = _timed(tick, repeats)
    _report('bottleneck SNR, every robot (6), 500-radio mesh, robots moved',
            statistics.median(times) * 1e3, 'ms', 10.0, extra=f'  max {max(times) * 1e3:.2f} ms')
    t0 = time.perf_counter()
    mesh.set_node('r_new', 'radio', (1000.0, 1000.0))
    mesh.routes()
    _report('  same, right after a radio was added (one matrix row appended)',
            (time.perf_counter() - t0) * 1e3, 'ms', 10.0)
    t0 = time.perf_counter()
    mesh.remove_node('r_new')
    mesh.routes()
    _report('  same, right after a radio was lost (row and column deleted)',
            (time.perf_counter() - t0) * 1e3, 'ms', 10.0)


def _lattice_irm(origin: str, side: int, clock_ns: int, rng: np.random.Generator,
                 strong_share: float, offset_ns: int) -> Irm:
    irm = Irm(origin=origin, now_ns=lambda: clock_ns + offset_ns)
    spacing = 5.0
    irm.upsert_node('base', 'base', (0.0, 0.0))
    for i in range(side):
        for j in range(side):
            if i == 0 and j == 0:
                continue
            node_id = f'n{i}_{j}'
            # Strong checkpoints only near the base (the first rows), weak ones elsewhere.
            if (i + j) < side * strong_share * 2 and rng.random() < 0.3:
                irm.upsert_node(node_id, IrmNodeType.COMMS_CHECKPOINT,
                                (i * spacing, j * spacing), snr_db=float(rng.uniform(20, 35)))
            elif rng.random() < 0.1:
                irm.upsert_node(node_id, IrmNodeType.COMMS_CHECKPOINT,
                                (i * spacing, j * spacing), snr_db=float(rng.uniform(0, 19)))
            else:
                irm.upsert_node(node_id, IrmNodeType.BREADCRUMB, (i * spacing, j * spacing))
    name = (lambda i, j: 'base' if i == 0 and j == 0 else f'n{i}_{j}')
    for i in range(side):
        for j in range(side):
            if i + 1 < side:
                irm.upsert_edge(name(i, j), name(i + 1, j), cost_m=spacing)
            if j + 1 < side:
                irm.upsert_edge(name(i, j), name(i, j + 1), cost_m=spacing)
    return irm


def bench_irm(rng: np.random.Generator, repeats: int) -> None:
    side = 100
    clock = 1_700_000_000 * S
    a = _lattice_irm('spot1', side, clock, rng, 0.05, 0)
    b = _lattice_irm('spot2', side, clock, rng, 0.05, 1)
    delta = b.delta_since(0)
    print(f'IRM graphs: {len(a.nodes())} nodes and {len(a.edges())} edges each')

    def merge() -> None:
        target = Irm(origin='base', now_ns=lambda: clock + 10 * S)
        target.merge(a.delta_since(0))
        t0 = time.perf_counter()
        result = target.merge(delta)
        merge.elapsed = time.perf_counter() - t0  # type: ignore[attr-defined]
        merge.applied = result.applied  # type: ignore[attr-defined]

    merge_times = []
    for _ in range(repeats):
        merge()
        merge_times.append(merge.elapsed)  # type: ignore[attr-defined]
    _report('IRM merge: 10,000-node graph into a 10,000-node graph',
            statistics.median(merge_times), 's', 0.5,
            extra=f'  ({merge.applied} records applied)')  # type: ignore[attr-defined]
    query_times = []
    far = []
    for _ in range(max(repeats, 20)):
        pos = (float(rng.uniform(0, side * 5)), float(rng.uniform(0, side * 5)))
        t0 = time.perf_counter()
        found = a.nearest_strong_checkpoint(position=pos)
        query_times.append(time.perf_counter() - t0)
        far.append(found is not None)
    t0 = time.perf_counter()
    a.nearest_strong_checkpoint(position=(side * 5.0, side * 5.0))
    worst = time.perf_counter() - t0
    _report('IRM nearest strong checkpoint, 10,000 nodes (random start)',
            statistics.median(query_times) * 1e3, 'ms', 20.0,
            extra=f'  max {max(query_times) * 1e3:.2f} ms, {sum(far)}/{len(far)} found')
    _report('  same, from the far corner (explores almost everything)', worst * 1e3, 'ms', 20.0)
    t0 = time.perf_counter()
    a.strong_checkpoint_closer_to_base('n99_99')
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    a.strong_checkpoint_closer_to_base('n99_99')
    _report('  closer-to-base query (first: with base distances)', first * 1e3, 'ms', 20.0,
            extra=f'  then {(time.perf_counter() - t0) * 1e3:.2f} ms')


def bench_irm_messages(rng: np.random.Generator) -> None:
    """The message path of a whole-graph delta (needs the built workspace sourced)."""
    try:
        from achord_comms_model import convert
        from achord_comms_model.comms_class import CommsThresholds
        from achord_msgs.msg import IrmDelta
        from rclpy.serialization import deserialize_message, serialize_message
    except ImportError as error:
        print(f'IRM message path: skipped ({error}; source scripts/env.sh to include it)')
        return
    delta = _lattice_irm('spot1', 100, 1_700_000_000 * S, rng, 0.05, 0).delta_since(0)
    t0 = time.perf_counter()
    msg = convert.delta_to_msg(delta, CommsThresholds(), convert.ns_to_time(0), 'map')
    t1 = time.perf_counter()
    data = serialize_message(msg)
    t2 = time.perf_counter()
    back = deserialize_message(data, IrmDelta)
    t3 = time.perf_counter()
    convert.delta_from_msg(back)
    t4 = time.perf_counter()
    print(f'IRM whole-graph delta as a message (10,000 nodes, {len(data) / 1e6:.1f} MB CDR): '
          f'to msg {t1 - t0:.3f} s, serialize {t2 - t1:.3f} s, deserialize {t3 - t2:.3f} s, '
          f'from msg {t4 - t3:.3f} s (no target; periodic deltas are small)')


def bench_fit(seeds: int) -> None:
    """Distances log-uniform over 1-150 m, as a robot driving away from a radio samples them."""
    truth = PathLossModel(34.0, 3.83)
    eta_err, ref_err = [], []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        d = 10.0 ** rng.uniform(0.0, math.log10(150.0), 500)
        snr = truth.predicted_snr_db(d) + rng.normal(0.0, 4.0, 500)
        fit = fit_from_snr(d, snr)
        eta_err.append(abs(fit.exponent / truth.exponent - 1) * 100)
        ref_err.append(abs(fit.reference_loss_db / truth.reference_loss_db - 1) * 100)
    for name, errors in (('exponent', eta_err), ('reference loss', ref_err)):
        within = sum(e <= 2.0 for e in errors)
        _report(f'fit, 500 samples, 4 dB shadowing: {name} error, median of {seeds}',
                statistics.median(errors), '%', 2.0,
                extra=f'  95th pct {np.percentile(errors, 95):.2f} %, max {max(errors):.2f} %, '
                f'{within}/{seeds} fits within 2 %')
    print(f'  (last fit: R^2 {fit.r_squared:.3f}, residual std {fit.residual_std_db:.2f} dB, '
          f'stderr eta {fit.exponent_stderr:.3f}, stderr PL(d0) '
          f'{fit.reference_loss_stderr_db:.2f} dB)')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=7)
    parser.add_argument('--seed', type=int, default=6)
    args = parser.parse_args()
    print(f'seed={args.seed} repeats={args.repeats} numpy={np.__version__} '
          f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs '
          '(figures scale with load: compare on a quiet machine)')
    rng = np.random.default_rng(args.seed)
    bench_map(rng, args.repeats)
    bench_mesh(rng, max(args.repeats, 20))
    bench_irm(rng, args.repeats)
    bench_irm_messages(rng)
    bench_fit(200)
    print(f'load average at the end: {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
