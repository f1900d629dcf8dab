"""
Run a simulated multi-robot mission on this machine and say whether it succeeded.

    ros2 run achord_sim mission --template config/mission.yaml --robots 4

Generates the deployment for the team from the mission template (ids, ports, peers, key),
starts the simulated world, then each robot and the base as its own bring-up process (its own
DDS participant, as on real robots), waits until the base has every report, then writes
`report.json` in the run directory and prints what each robot did: radios dropped, jams
retried, teammates' drops it skipped, checkpoints that reached the base, the deepest hop count
its data took, its return-to-comms episodes and its delivery. Exit 0 only when every reliable
message arrived exactly once (key data in order).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import tempfile
import time
from typing import Any

import yaml

from achord_sim import deployment, mission_report
from achord_sim.mission_plan import monitor_name, plan
from achord_sim.process_group import ProcessGroup

STOP_GRACE_S = 8.0


def _install_dir() -> pathlib.Path:
    # .../install/achord_sim/lib/python3.X/site-packages/achord_sim/mission.py -> .../install
    here = pathlib.Path(__file__).resolve()
    for parent in here.parents:
        if (parent / 'achord_sim' / 'lib' / 'achord_sim').is_dir():
            return parent
    raise FileNotFoundError(f'cannot find the colcon install directory above {here}')


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--template', type=pathlib.Path, required=True,
                        help='mission template YAML (config/mission.yaml)')
    parser.add_argument('--robots', type=int, default=None,
                        help=f'number of robots, 1..{deployment.MAX_ROBOTS} '
                             '(default: the template\'s)')
    parser.add_argument('--world', default=None,
                        help="tunnel world: a name in the template's worlds directory "
                             "(compact, multi_branch) or a path (default: the template's)")
    parser.add_argument('--seed', type=int, default=None, help='seed of the whole run')
    parser.add_argument('--port-base', type=int, default=None,
                        help='first UDP port of the run (uses port-base .. port-base+200)')
    parser.add_argument('--timeout', type=float, default=None,
                        help="seconds to wait for every report before the mission fails "
                             "(default: the template's timeout_s per four robots)")
    parser.add_argument('--run-dir', type=pathlib.Path, default=None,
                        help='directory for this run (deployment, stores, report.json); '
                             'default: a new temporary one')
    return parser


def _world_file(template_path: pathlib.Path, mission: dict[str, Any], world: str | None
                ) -> pathlib.Path:
    name = world or str(mission.get('world', 'compact'))
    candidate = pathlib.Path(name)
    if candidate.suffix in ('.yaml', '.yml') or candidate.is_absolute() or '/' in name:
        path = candidate if candidate.is_absolute() else template_path.parent / candidate
    else:
        path = template_path.parent / str(mission.get('worlds_dir', 'worlds')) / f'{name}.yaml'
    if not path.is_file():
        raise deployment.DeploymentError(f'world {name!r}: {path} does not exist')
    return path.resolve()


def _base_position(world_file: pathlib.Path) -> tuple[float, float]:
    doc = yaml.safe_load(world_file.read_text()) or {}
    base = doc.get('base', [0.0, 0.0]) if isinstance(doc, dict) else [0.0, 0.0]
    try:
        return float(base[0]), float(base[1])
    except (TypeError, ValueError, IndexError):
        raise deployment.DeploymentError(
            f"world {world_file}: 'base' must be [x, y], got {base!r}") from None


Prepared = tuple[deployment.Layout, pathlib.Path, float, str]


def prepare(args: argparse.Namespace, run_dir: pathlib.Path) -> Prepared:
    """Write the run's key and deployment; return the layout, deployment path and timeout."""
    template = deployment.load_template(args.template)
    mission = template['mission']
    if args.seed is not None:
        mission['seed'] = args.seed
    count = args.robots if args.robots is not None else int(mission.get('robots', 4))
    layout = deployment.Layout(
        base=str(mission.get('base_id', 'base')),
        robots=deployment.robot_ids(count, str(mission.get('robot_prefix', 'spot'))),
        port_base=args.port_base if args.port_base is not None
        else int(mission.get('port_base', 7400)))
    world_file = _world_file(args.template.resolve(), mission, args.world)
    key_file = deployment.fresh_key(run_dir)
    doc = deployment.expand(template, layout, run_dir=run_dir, key_file=key_file,
                            world_file=world_file, base_position=_base_position(world_file))
    params = run_dir / 'deployment.yaml'
    params.write_text(deployment.dump(doc))
    # One radio channel carries the whole team's data: a larger team needs longer to deliver.
    per_four = float(mission.get('timeout_s', 300)) * max(1.0, count / 4)
    timeout = args.timeout if args.timeout is not None else per_four
    return layout, params, timeout, str(mission.get('executor', 'multi'))


def _read_json(path: pathlib.Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def _wait(group: ProcessGroup, monitor: str, timeout_s: float) -> int | None:
    """Wait for the monitor's exit code; None on timeout or when another process died."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        code = group.wait(monitor, min(0.5, max(0.0, deadline - time.monotonic())))
        if code is not None:
            return code
        dead = {name: c for name, c in group.exited().items() if name != monitor}
        if dead:
            print(f'[mission] FAILED: {", ".join(sorted(dead))} stopped early: {dead}',
                  flush=True)
            return None
    return None


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run the mission, return its exit code."""
    args = _parser().parse_args(argv)
    run_dir = (args.run_dir or pathlib.Path(tempfile.mkdtemp(prefix='achord-mission-'))).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                           'LOCALHOST')}
    try:
        layout, params, timeout, executor = prepare(args, run_dir)
        specs = plan(install=_install_dir(), params_file=params, base=layout.base,
                     robots=list(layout.robots), env=env, executor=executor)
    except (FileNotFoundError, ValueError) as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    print(f'[mission] base {layout.base}, robots {", ".join(layout.robots)}: '
          f'{len(specs)} processes, timeout {timeout:.0f} s, run directory {run_dir}',
          flush=True)
    started = time.monotonic()
    try:
        with ProcessGroup(specs, grace_s=STOP_GRACE_S) as group:
            code = _wait(group, monitor_name(layout.base), timeout)
            crashed = {n: c for n, c in group.exited().items() if c not in (0, None)}
    except KeyboardInterrupt:
        print('[mission] interrupted', flush=True)
        return 130
    elapsed = time.monotonic() - started
    report = mission_report.compose(
        world=_read_json(run_dir / 'world_stats.json'),
        deliveries=_read_json(run_dir / 'deliveries.json'), robots=layout.robots,
        elapsed_s=elapsed, finished=code == 0)
    (run_dir / 'report.json').write_text(json.dumps(report, indent=1))
    for line in mission_report.table_lines(report):
        print(f'[mission] {line}', flush=True)
    if code is None:
        print(f'[mission] FAILED: not every report arrived within {timeout:.0f} s', flush=True)
    if crashed:
        print(f'[mission] processes that failed: {crashed}', flush=True)
    print(f'[mission] {"OK" if report["ok"] else "FAILED"} after {elapsed:.1f} s; report: '
          f'{run_dir / "report.json"}', flush=True)
    return 0 if report['ok'] else 1


if __name__ == '__main__':
    sys.exit(main())
