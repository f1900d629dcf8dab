#!/usr/bin/env python3
"""
What protecting the bridge's datagrams costs: HMAC-SHA256 next to AEAD encryption.

Runs bench_mm_bridge.py's loopback scenario (two bridge transports, each in its own
process, 1 MB messages over 127.0.0.1, 1200-byte datagrams, no compression) once per mode
and round, interleaved (none, hmac, chacha20-poly1305, aes-256-gcm, then again), so every
mode sees the same machine load; prints per mode the median goodput (Mbit/s) and CPU
seconds per GB (sender + receiver), and each as a ratio to HMAC measured in the same run.

Usage: python3 bench/bench_datagram_security.py [--rounds N] [--messages N] [--json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import statistics
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_mm_bridge  # noqa: E402

MODES = ('none', 'hmac', 'chacha20-poly1305', 'aes-256-gcm')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--messages', type=int, default=200)
    parser.add_argument('--size', type=int, default=1_000_000)
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    runs: dict[str, list[dict]] = {mode: [] for mode in MODES}
    for round_ in range(args.rounds):
        for mode in MODES:
            run_args = argparse.Namespace(messages=args.messages, size=args.size,
                                          datagram=1200, window=2048, timeout=120.0,
                                          security=mode)
            result = bench_mm_bridge.bench_loopback(run_args)
            runs[mode].append(result)
            print(f"# round {round_ + 1} {mode:18} {result['goodput_mbit_s']:8.1f} Mbit/s "
                  f"{result['cpu_s_per_gb']:6.2f} CPU s/GB  delivered "
                  f"{result['delivered']}/{args.messages}  load {result['load_average']}",
                  flush=True)
    summary = {}
    for mode, results in runs.items():
        summary[mode] = {
            'goodput_mbit_s': statistics.median(r['goodput_mbit_s'] for r in results),
            'cpu_s_per_gb': statistics.median(r['cpu_s_per_gb'] for r in results),
            'delivered': min(r['delivered'] for r in results)}
    base = summary['hmac']
    print(f"{'mode':18} {'goodput Mbit/s':>15} {'x hmac':>7} {'CPU s/GB':>9} {'x hmac':>7}")
    for mode, row in summary.items():
        row['goodput_vs_hmac'] = round(row['goodput_mbit_s'] / base['goodput_mbit_s'], 2)
        row['cpu_vs_hmac'] = round(row['cpu_s_per_gb'] / base['cpu_s_per_gb'], 2)
        print(f"{mode:18} {row['goodput_mbit_s']:15.1f} {row['goodput_vs_hmac']:7.2f} "
              f"{row['cpu_s_per_gb']:9.2f} {row['cpu_vs_hmac']:7.2f}")
    if args.json:
        print(json.dumps({'summary': summary, 'runs': runs}, indent=2))
    ok = all(row['delivered'] == args.messages for row in summary.values())
    return 0 if ok else 1


if __name__ == '__main__':
    raise SystemExit(main())
