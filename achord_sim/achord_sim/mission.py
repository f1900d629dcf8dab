"""
Run a simulated multi-robot mission on this machine and say whether it succeeded.

    ros2 run achord_sim mission --params-file config/mission_loopback.yaml

Starts the simulated world, then each robot and the base as its own bring-up process (its
own DDS participant, as on real robots), waits for the base's mission monitor to see every
report arrive, prints its delivery table and exits 0 only if every stream arrived complete,
exactly once, in order where required.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import tempfile
import time

from achord_sim.mission_plan import monitor_name, plan, store_params
from achord_sim.process_group import ProcessGroup


def _install_dir() -> pathlib.Path:
    # .../install/achord_sim/lib/python3.X/site-packages/achord_sim/mission.py -> .../install
    here = pathlib.Path(__file__).resolve()
    for parent in here.parents:
        if (parent / 'achord_sim' / 'lib' / 'achord_sim').is_dir():
            return parent
    raise FileNotFoundError(f'cannot find the colcon install directory above {here}')


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run the mission, return its exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--params-file', type=pathlib.Path, required=True,
                        help='deployment parameter YAML with a block for every node')
    parser.add_argument('--base', default='base', help='robot id of the base station')
    parser.add_argument('--robots', default='spot1,spot2', help='comma-separated robot ids')
    parser.add_argument('--timeout', type=float, default=180.0,
                        help='seconds to wait for every report before the mission fails')
    parser.add_argument('--run-dir', type=pathlib.Path, default=None,
                        help='directory for this run (queue stores); default: a new temporary one')
    args = parser.parse_args(argv)
    robots = [r for r in args.robots.split(',') if r]
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                           'LOCALHOST')}
    run_dir = args.run_dir or pathlib.Path(tempfile.mkdtemp(prefix='achord-mission-'))
    run_dir.mkdir(parents=True, exist_ok=True)
    stores = run_dir / 'stores.yaml'
    stores.write_text(store_params(run_dir.resolve(), [args.base] + robots))
    try:
        specs = plan(install=_install_dir(), params_file=args.params_file.resolve(),
                     base=args.base, robots=robots, env=env,
                     extra_params=[stores])
    except (FileNotFoundError, ValueError) as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    print(f'[mission] base {args.base}, robots {", ".join(robots)}: '
          f'{len(specs)} processes, timeout {args.timeout:.0f} s, run directory {run_dir}',
          flush=True)
    started = time.monotonic()
    try:
        with ProcessGroup(specs) as group:
            code = group.wait(monitor_name(args.base), args.timeout)
            crashed = {n: c for n, c in group.exited().items() if c not in (0, None)}
    except KeyboardInterrupt:
        print('[mission] interrupted', flush=True)
        return 130
    elapsed = time.monotonic() - started
    if code is None:
        print(f'[mission] FAILED: not every report arrived within {args.timeout:.0f} s',
              flush=True)
        return 1
    if crashed:
        print(f'[mission] processes that failed: {crashed}', flush=True)
    print(f'[mission] {"OK" if code == 0 else "FAILED"} after {elapsed:.1f} s', flush=True)
    return code


if __name__ == '__main__':
    sys.exit(main())
