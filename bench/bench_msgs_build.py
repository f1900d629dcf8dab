#!/usr/bin/env python3
"""
Build achord_msgs from scratch with every generator and with the workspace's colcon.meta.

Run: ./achord bench msgs_build   (or, with the env sourced: python3 bench/bench_msgs_build.py)

The two builds run one after the other (--parallel: at the same time, so both see the same
machine load) into a temporary directory, and it prints each one's wall time and CPU time
(user + system of colcon and the compilers it ran). CPU time is the figure to compare on a
shared machine; wall time is what a user waits for. Nothing here asserts.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import resource
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
VARIANTS = {
    'all generators (C, C++, Python)': ['--metas', '{tmp}/none.meta', '--cmake-args',
                                        '-DBUILD_TESTING=ON',
                                        f'-DPython3_EXECUTABLE={sys.executable}'],
    'colcon.meta (C and Python only)': ['--metas', str(ROOT / 'colcon.meta')],
}


def _command(tmp: pathlib.Path, name: str, extra: list[str]) -> list[str]:
    tag = 'all' if name.startswith('all') else 'meta'
    return ['colcon', '--log-base', str(tmp / f'log_{tag}'), 'build', '--packages-select',
            'achord_msgs', '--build-base', str(tmp / f'build_{tag}'), '--install-base',
            str(tmp / f'install_{tag}')] + [e.format(tmp=tmp) for e in extra]


def main() -> int:
    """Run both builds and print their times."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--parallel', action='store_true',
                        help='run both builds at once (same load; each one slower)')
    options = parser.parse_args()
    print(f'machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}')
    with tempfile.TemporaryDirectory(prefix='achord_msgs_build_') as name:
        tmp = pathlib.Path(name)
        (tmp / 'none.meta').write_text('{}\n')
        commands = {n: _command(tmp, n, extra) for n, extra in VARIANTS.items()}
        results: dict[str, tuple[float, float]] = {}
        if options.parallel:
            procs = {n: (subprocess.Popen(c, cwd=ROOT, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.STDOUT), time.monotonic())
                     for n, c in commands.items()}
            for n, (proc, t0) in procs.items():
                _, status, usage = os.wait4(proc.pid, 0)
                proc.returncode = os.waitstatus_to_exitcode(status)
                if proc.returncode != 0:
                    print(f'{n}: build failed ({proc.returncode})')
                    return 1
                results[n] = (time.monotonic() - t0, usage.ru_utime + usage.ru_stime)
        else:
            for n, command in commands.items():
                before = resource.getrusage(resource.RUSAGE_CHILDREN)
                t0 = time.monotonic()
                done = subprocess.run(command, cwd=ROOT, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.STDOUT)
                wall = time.monotonic() - t0
                after = resource.getrusage(resource.RUSAGE_CHILDREN)
                if done.returncode != 0:
                    print(f'{n}: build failed ({done.returncode}); rerun {" ".join(command)}')
                    return 1
                results[n] = (wall, after.ru_utime + after.ru_stime
                              - before.ru_utime - before.ru_stime)
    (full_wall, full_cpu), (meta_wall, meta_cpu) = results.values()
    for n, (wall, cpu) in results.items():
        print(f'{n:34s} wall {wall:6.0f} s   CPU {cpu:6.0f} s')
    print(f'colcon.meta / all generators: wall {meta_wall / full_wall:.2f}, '
          f'CPU {meta_cpu / full_cpu:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
