"""
CPU share of an idle data_reporter against the number of configured topics (issue 15).

Starts the installed `data_reporter` with N sending topics and nothing published, waits for
it to settle, and reads its CPU time from /proc over a window: idle cost must not grow with
the number of topics (work proportional to what is queued and arriving).

    python bench/bench_idle_topics.py                  # N = 2, 50, 200; 20 s windows
    python bench/bench_idle_topics.py --topics 200 --window-s 30
    python bench/bench_idle_topics.py --exe /path/to/other/install/.../data_reporter
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXE = ROOT / 'install' / 'achord_data_reporter' / 'lib' / 'achord_data_reporter' / 'data_reporter'


def _params(n: int, store: str) -> str:
    names = [f't{i:03d}' for i in range(n)]
    lines = ['/bench_idle/data_reporter:', '  ros__parameters:', '    robot_id: spot1',
             f'    store_dir: {store}', f"    topic_names: [{', '.join(names)}]"]
    for name in names:
        lines += [f'    topics.{name}.type: std_msgs/msg/String',
                  f'    topics.{name}.destinations: [base]']
    return '\n'.join(lines) + '\n'


def _cpu_s(pid: int) -> float:
    fields = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def measure(n: int, settle_s: float, window_s: float, exe: pathlib.Path = EXE) -> float:
    """Return the idle CPU share (of one core) of a reporter with n topics."""
    with tempfile.TemporaryDirectory() as tmp:
        params = pathlib.Path(tmp) / 'p.yaml'
        params.write_text(_params(n, tmp))
        proc = subprocess.Popen([str(exe), '--ros-args', '--params-file', str(params),
                                 '-r', '__ns:=/bench_idle'], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        try:
            time.sleep(settle_s)
            if proc.poll() is not None:
                raise RuntimeError(f'data_reporter exited with {proc.returncode}')
            c0, t0 = _cpu_s(proc.pid), time.monotonic()
            time.sleep(window_s)
            c1, t1 = _cpu_s(proc.pid), time.monotonic()
        finally:
            proc.terminate()
            proc.wait(timeout=20)
    return (c1 - c0) / (t1 - t0)


def main(argv: list[str] | None = None) -> int:
    """Print the idle CPU share per topic count."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--topics', default='2,50,200')
    parser.add_argument('--settle-s', type=float, default=8.0)
    parser.add_argument('--window-s', type=float, default=20.0)
    parser.add_argument('--exe', type=pathlib.Path, default=EXE,
                        help='data_reporter executable (another build, for a baseline)')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    print(f"{'topics':>7} {'idle CPU (% of a core)':>24}")
    for n in (int(x) for x in args.topics.split(',')):
        share = measure(n, args.settle_s, args.window_s, args.exe)
        print(f'{n:>7} {100 * share:>23.2f}%', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
