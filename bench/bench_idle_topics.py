"""
CPU share of an idle data_reporter and mm_bridge against the number of topics (issue 15).

Starts the installed `data_reporter` with N sending topics and the installed `mm_bridge`
with the same N topics (a peer on loopback that never answers), nothing published, waits
for them to settle, and reads each one's CPU time from /proc over the same window: idle cost
must not grow with the number of topics (work proportional to what is queued and arriving).
Prints PASS/FAIL per process against 2 % of a core at the largest N.

    python bench/bench_idle_topics.py                  # N = 2, 50, 200; 20 s windows
    python bench/bench_idle_topics.py --topics 200 --window-s 30
    python bench/bench_idle_topics.py --exe /path/to/other/install/.../data_reporter
    python bench/bench_idle_topics.py --no-bridge      # the reporter alone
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
BRIDGE = ROOT / 'install' / 'achord_mm_bridge' / 'lib' / 'achord_mm_bridge' / 'mm_bridge'
TARGET_SHARE = 0.02  # of one core, per process, at the largest N


def _params(n: int, store: str, key_file: str) -> str:
    names = [f't{i:03d}' for i in range(n)]
    lines = ['/bench_idle/data_reporter:', '  ros__parameters:', '    robot_id: spot1',
             f'    store_dir: {store}', f'    key_file: {key_file}',
             f"    topic_names: [{', '.join(names)}]"]
    for name in names:
        lines += [f'    topics.{name}.type: std_msgs/msg/String',
                  f'    topics.{name}.destinations: [base]']
    # The bridge: the same topics, one peer on loopback where nothing listens.
    lines += ['/bench_idle/mm_bridge:', '  ros__parameters:', '    robot_id: spot1',
              '    bind_host: 127.0.0.1', '    bind_port: 47391', f'    key_file: {key_file}',
              '    peer_ids: [base]', '    peers.base.host: 127.0.0.1',
              '    peers.base.port: 47392', '    announce_period_s: 0.0',
              f"    topic_names: [{', '.join(names)}]"]
    lines += [f'    topics.{name}.data_class: key' for name in names]
    return '\n'.join(lines) + '\n'


def _cpu_s(pid: int) -> float:
    fields = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def measure(n: int, settle_s: float, window_s: float, exe: pathlib.Path = EXE,
            bridge: pathlib.Path | None = BRIDGE) -> dict[str, float]:
    """Return the idle CPU share (of one core) of each process, with n topics."""
    with tempfile.TemporaryDirectory() as tmp:
        key = pathlib.Path(tmp) / 'team.key'
        key.write_text('7d' * 32)
        params = pathlib.Path(tmp) / 'p.yaml'
        params.write_text(_params(n, tmp, str(key)))
        exes = {'data_reporter': exe, **({'mm_bridge': bridge} if bridge else {})}
        procs = {name: subprocess.Popen([str(path), '--ros-args', '--params-file', str(params),
                                         '-r', '__ns:=/bench_idle'], stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL)
                 for name, path in exes.items()}
        try:
            time.sleep(settle_s)
            for name, proc in procs.items():
                if proc.poll() is not None:
                    raise RuntimeError(f'{name} exited with {proc.returncode}')
            c0, t0 = {k: _cpu_s(p.pid) for k, p in procs.items()}, time.monotonic()
            time.sleep(window_s)
            c1, t1 = {k: _cpu_s(p.pid) for k, p in procs.items()}, time.monotonic()
        finally:
            for proc in procs.values():
                proc.terminate()
            for proc in procs.values():
                proc.wait(timeout=20)
    return {k: (c1[k] - c0[k]) / (t1 - t0) for k in procs}


def main(argv: list[str] | None = None) -> int:
    """Print the idle CPU share per topic count."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--topics', default='2,50,200')
    parser.add_argument('--settle-s', type=float, default=8.0)
    parser.add_argument('--window-s', type=float, default=20.0)
    parser.add_argument('--exe', type=pathlib.Path, default=EXE,
                        help='data_reporter executable (another build, for a baseline)')
    parser.add_argument('--no-bridge', action='store_true', help='the data_reporter alone')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    model = next((line.split(':', 1)[1].strip() for line in
                  pathlib.Path('/proc/cpuinfo').read_text().splitlines()
                  if line.startswith('model name')), '?')
    print(f'machine: {os.cpu_count()} x {model}, load average {os.getloadavg()[0]:.2f}')
    names = ['data_reporter'] + ([] if args.no_bridge else ['mm_bridge'])
    print(f"{'topics':>7}" + ''.join(f'{n + " CPU %":>20}' for n in names))
    shares: dict[str, float] = {}
    for n in (int(x) for x in args.topics.split(',')):
        shares = measure(n, args.settle_s, args.window_s, args.exe,
                         None if args.no_bridge else BRIDGE)
        print(f'{n:>7}' + ''.join(f'{100 * shares[k]:>19.2f}%' for k in names), flush=True)
    verdicts = [f"{k} {100 * v:.2f} % {'PASS' if v < TARGET_SHARE else 'FAIL'}"
                for k, v in shares.items()]
    print(f'target: each process below {100 * TARGET_SHARE:g} % of a core at the largest N: '
          + ', '.join(verdicts))
    print(f'load average at the end {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
