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

The run directory also gets the raw logs (`run_log`), the paper's Table I computed from them
(`report.json` key `table_i`, and `report.md`), the plots and `mission.mcap`. While it runs a
terminal shows one refreshing status block; a log that is not a terminal gets a status line
every 10 s; `--quiet` shows only the result. `--replay RUN_DIR` drives the team along an
earlier run's recorded goals and radio drops (`world_events`). `--compare ordered` runs the
same seeded mission twice on one radio channel: first with mission-critical data unordered
(the team drives itself), then ordered with the first run replayed, into `unordered/` and
`ordered/` of the run directory, and writes one report comparing the backlog after
reconnection.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import signal
import sys
import tempfile
import time
from typing import Any

from achord_common.domain_claim import claim_domain, DOMAIN_ENV, DomainError

from achord_sim import (deployment, mission_metrics, mission_report, progress, report_md,
                        run_isolation, run_log, tunnel_world)
from achord_sim.mission_plan import monitor_name, plan
from achord_sim.process_group import ProcessGroup

STOP_GRACE_S = 8.0
# Artifact reports of a comparison: the template's 400 B are at most 5 kB of a robot's queue,
# too little for ordering to move the backlog; an image crop is tens of kB.
COMPARE_ARTIFACT_BYTES = 24_000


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
                        help='first UDP port of the run (uses port-base .. port-base+200; '
                             "default: the template's, or 1000 up while any port is taken)")
    parser.add_argument('--domain-id', type=int, default=None,
                        help='DDS domain of the run (default: ROS_DOMAIN_ID if set, else a '
                             'free one of 1..100 claimed for the run)')
    parser.add_argument('--timeout', type=float, default=None,
                        help="seconds to wait for every report before the mission fails "
                             "(default: the template's timeout_s per four robots)")
    parser.add_argument('--run-dir', type=pathlib.Path, default=None,
                        help='directory for this run (deployment, stores, report.json); '
                             'default: a new temporary one')
    parser.add_argument('--compare', choices=('ordered',), default=None,
                        help='run the mission twice, mission-critical data ordered and '
                             'unordered, and report both side by side')
    parser.add_argument('--artifact-bytes', type=int, default=None,
                        help="size of each mission-critical artifact report (default: the "
                             f"template's; with --compare, {COMPARE_ARTIFACT_BYTES} B, an "
                             'artifact with an image crop)')
    parser.add_argument('--replay', type=pathlib.Path, default=None, metavar='RUN_DIR',
                        help="drive the team along an earlier run's goals and radio drops "
                             f'(RUN_DIR/{run_log.WORLD_EVENTS}, or that file)')
    parser.add_argument('--quiet', action='store_true',
                        help='no progress and no process output (the run directory has '
                             'mission.log); only the result')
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
    """Return the world's base position; the whole file is checked before anything starts."""
    return tunnel_world.load_world(world_file).base


Prepared = tuple[deployment.Layout, pathlib.Path, float, str]


def replay_file(path: pathlib.Path) -> pathlib.Path:
    """Return the world_events.jsonl a --replay value names (a run directory or the file)."""
    events = path / run_log.WORLD_EVENTS if path.is_dir() else path
    if not events.is_file():
        raise deployment.DeploymentError(f'--replay {path}: {events} does not exist')
    return events.resolve()


def prepare(args: argparse.Namespace, run_dir: pathlib.Path, *,
            mc_ordered: bool | None = None, replay: pathlib.Path | None = None) -> Prepared:
    """Write the run's key and deployment; return the layout, deployment path and timeout."""
    template = deployment.load_template(args.template)
    mission = template['mission']
    if mc_ordered is not None:
        for entry in (mission.get('shared_topics') or {}).values():
            if isinstance(entry, dict) and entry.get('data_class') == 'mission-critical':
                entry['ordered'] = mc_ordered
    if args.seed is not None:
        mission['seed'] = args.seed
    if args.artifact_bytes is not None:
        template['robot'].setdefault('traffic_generator', {})['artifact_bytes'] = \
            args.artifact_bytes
    count = args.robots if args.robots is not None else int(mission.get('robots', 4))
    base = str(mission.get('base_id', 'base'))
    robots = deployment.robot_ids(count, str(mission.get('robot_prefix', 'spot')))
    port_base = run_isolation.choose_port_base(
        lambda first: deployment.Layout(base, robots, first),
        args.port_base if args.port_base is not None else int(mission.get('port_base', 7400)),
        explicit=args.port_base is not None, domain_id=args.domain_id,
        start=args.domain_id - 1 if args.domain_claimed else 0)
    layout = deployment.Layout(base=base, robots=robots, port_base=port_base)
    world_file = _world_file(args.template.resolve(), mission, args.world)
    key_file = deployment.fresh_key(run_dir)
    replay = replay or args.replay
    doc = deployment.expand(template, layout, run_dir=run_dir, key_file=key_file,
                            world_file=world_file, base_position=_base_position(world_file),
                            replay_events=replay_file(replay) if replay else None)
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


def _wait(group: ProcessGroup, monitor: str, timeout_s: float, display: progress.Display
          ) -> int | None:
    """Wait for the monitor's exit code; None on timeout or when another process died."""
    started = time.monotonic()
    deadline = started + timeout_s
    while time.monotonic() < deadline:
        code = group.wait(monitor, min(0.5, max(0.0, deadline - time.monotonic())))
        display.tick(time.monotonic() - started)
        if code is not None:
            return code
        dead = {name: c for name, c in group.exited().items() if name != monitor}
        if dead:
            display.say(f'[mission] FAILED: {", ".join(sorted(dead))} stopped early: {dead}',
                        always=True)
            for name in sorted(dead):
                for line in display.recent(name):
                    display.say(f'[mission]   {name}: {line}', always=True)
            return None
    return None


def topic_classes(template: pathlib.Path) -> dict[str, str]:
    """Return each shared topic's data class, as the mission template declares it."""
    topics = deployment.shared_topics(deployment.load_template(template)['mission'])
    return {t.name: t.data_class for t in topics}


def write_report(run_dir: pathlib.Path, report: dict[str, Any], robots: tuple[str, ...],
                 classes: dict[str, str], *, title: str = 'Simulated mission') -> dict[str, Any]:
    """Add the metrics and plots computed from the run's logs; write report.json and .md."""
    from achord_sim import mission_plots  # matplotlib only when a report is written
    logs = mission_metrics.load(run_dir, robots)
    metrics = mission_metrics.compute(logs, robots, classes)
    report['table_i'] = metrics.pop('table_i')
    report['metrics'] = metrics
    plots = {}
    for key, draw in (
            ('backlog', lambda p: mission_plots.backlog(logs.track, logs.robots_log, robots, p)),
            ('network', lambda p: mission_plots.network_snapshots(logs.track, p)),
            ('connectivity', lambda p: mission_plots.connectivity_map(logs.track, p)),
            ('rates', lambda p: mission_plots.rates(logs.track, logs.deliveries, p))):
        try:
            plots[key] = draw(run_dir / f'{key}.png').name
        except (ValueError, KeyError, IndexError, TypeError) as error:
            report.setdefault('plot_errors', {})[key] = str(error)
    report['plots'] = plots
    (run_dir / 'report.json').write_text(json.dumps(report, indent=1))
    (run_dir / 'report.md').write_text(report_md.render(report, title=title))
    return report


def run_once(args: argparse.Namespace, run_dir: pathlib.Path, display: progress.Display, *,
             mc_ordered: bool | None = None, replay: pathlib.Path | None = None,
             title: str = 'Simulated mission') -> dict[str, Any] | int:
    """Run one mission into run_dir; return its report (or an exit code when it cannot)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                           'LOCALHOST'),
           DOMAIN_ENV: str(args.domain_id)}
    try:
        layout, params, timeout, executor = prepare(args, run_dir, mc_ordered=mc_ordered,
                                                    replay=replay)
        specs = plan(install=_install_dir(), params_file=params, base=layout.base,
                     robots=list(layout.robots), env=env, executor=executor)
        classes = topic_classes(args.template)
    except (FileNotFoundError, ValueError) as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    display.say(f'[mission] base {layout.base}, robots {", ".join(layout.robots)}: '
                f'{len(specs)} processes, timeout {timeout:.0f} s, run directory {run_dir}')
    display.say(f'[mission] DDS domain {args.domain_id} (watch it with '
                f'ROS_DOMAIN_ID={args.domain_id}), ports {layout.port_base}..'
                f'{layout.radio_api_port}')
    started = time.monotonic()
    display.follow(progress.Board(run_dir, layout.robots))
    try:
        with ProcessGroup(specs, grace_s=STOP_GRACE_S, output=display.process_output) as group:
            code = _wait(group, monitor_name(layout.base), timeout, display)
            crashed = {n: c for n, c in group.exited().items() if c not in (0, None)}
    except KeyboardInterrupt:
        display.say('[mission] interrupted', always=True)
        return 130
    finally:
        display.follow(None)
    elapsed = time.monotonic() - started
    report = mission_report.compose(
        world=_read_json(run_dir / 'world_stats.json'),
        deliveries=_read_json(run_dir / 'deliveries.json'), robots=layout.robots,
        elapsed_s=elapsed, finished=code == 0)
    report = write_report(run_dir, report, layout.robots, classes, title=title)
    for line in mission_report.table_lines(report):
        display.say(f'[mission] {line}')
    t = report['table_i']
    display.say(f"[mission] Table I: exploring {t['time_exploring_s']:.0f} s by "
                f"{t['exploring_robots']} robots, {t['radios_deployed']} radios, max delay "
                f"{t['max_delay_s']:.1f} s, range {t['effective_range_m']:.0f} m, up time "
                f"{100 * t['up_time_fraction']:.0f} %, peak "
                f"{t['peak_rate_robots_to_base_mbit_s']:.2f} / "
                f"{t['peak_rate_base_to_robots_mbit_s']:.2f} Mbit/s to / from the base")
    if code is None and not crashed:
        display.say(f'[mission] FAILED: not every report arrived within {timeout:.0f} s',
                    always=True)
    if crashed:
        display.say(f'[mission] processes that failed: {crashed}', always=True)
    display.say(f'[mission] {"OK" if report["ok"] else "FAILED"} after {elapsed:.1f} s; '
                f'report: {run_dir / "report.md"}', always=True)
    return report


def compare_ordered(args: argparse.Namespace, run_dir: pathlib.Path,
                    display: progress.Display) -> int:
    """
    Run the mission with mission-critical data unordered, then ordered; report both.

    The second run replays the first one's goals and radio drops (`world_events`): the same
    tracks over the same mesh, so the two runs differ only in what ordering does to the data.
    """
    from achord_sim import mission_plots
    if args.artifact_bytes is None:
        args.artifact_bytes = COMPARE_ARTIFACT_BYTES
    runs: dict[str, dict[str, Any]] = {}
    events: dict[str, list[dict[str, Any]]] = {}
    for name, ordered in (('unordered', False), ('ordered', True)):
        replay = run_dir / 'unordered' if ordered else args.replay
        result = run_once(args, run_dir / name, display, mc_ordered=ordered, replay=replay,
                          title=f'Simulated mission, mission-critical data {name}'
                          + (', the unordered run replayed' if ordered else ''))
        if isinstance(result, int):
            return result
        runs[name] = result
        logs = mission_metrics.load(run_dir / name, tuple(result['robots']))
        events[name] = mission_metrics.backlog_after_reconnect(
            logs.track, logs.robots_log, tuple(result['robots']))['events']
        mc = mission_metrics.backlog_after_reconnect(
            logs.track, logs.robots_log, tuple(result['robots']), data_class='2')
        series = mission_metrics.backlog_series(logs.robots_log, data_class='2')
        values = [b for points in series.values() for _, b in points]
        result['mc'] = {'peak_mc_backlog_after_reconnect_bytes': int(mc['peak_bytes'])
                        if mc['events'] else None,
                        'peak_mc_backlog_bytes': max(values, default=0),
                        'mean_mc_backlog_bytes': int(sum(values) / len(values)) if values
                        else 0}
    compare = {}
    for name, report in runs.items():
        curves = [b for e in events[name] for _, b in e['curve']]
        compare[name] = {
            'peak_backlog_after_reconnect_bytes':
                report['table_i']['peak_backlog_after_reconnect_bytes'],
            'mean_backlog_after_reconnect_bytes': int(sum(curves) / len(curves)) if curves
            else None,
            'reconnects': len(events[name]),
            'max_delay_mission_critical_s':
                report['metrics']['max_delay_by_class_s'].get('mission-critical', 0.0),
            **report['mc'],
            'ok': report['ok'], 'table_i': report['table_i'], 'run_dir': name,
            'replays': 'unordered' if name == 'ordered' else None}
    plot = mission_plots.backlog_after_reconnect(events, run_dir / 'backlog_after_reconnect.png')
    # Table I of the shipped setting (unordered, the team driving itself); both are in compare.
    doc = {'ok': all(r['ok'] for r in runs.values()), 'compare': compare,
           'table_i': runs['unordered']['table_i'],
           'plots': {'backlog_after_reconnect': plot.name},
           'machine': machine()}
    (run_dir / 'report.json').write_text(json.dumps(doc, indent=1))
    columns = {n: r['table_i'] for n, r in runs.items()}
    md = ['# Ordered vs unordered mission-critical data', '',
          f"Machine: {doc['machine']}.", '',
          *report_md.compare_section(compare), '## Table I of both runs', '',
          *report_md.table(columns, reference=False), '',
          '![backlog after reconnect](backlog_after_reconnect.png)', '',
          'Each run\'s own report: `ordered/report.md`, `unordered/report.md`.', '']
    (run_dir / 'report.md').write_text('\n'.join(md))
    for name, c in compare.items():
        peak = c['peak_backlog_after_reconnect_bytes']
        display.say(f"[mission] {name}: peak backlog after reconnect "
                    f"{'-' if peak is None else round(peak / 1000)} kB, mean "
                    f"{round((c['mean_backlog_after_reconnect_bytes'] or 0) / 1000)} kB over "
                    f"{c['reconnects']} reconnects", always=True)
    display.say(f'[mission] compare report: {run_dir / "report.md"}', always=True)
    return 0 if doc['ok'] else 1


def machine() -> str:
    """Return the machine a run was on: CPU model and cores (lscpu's model name, nproc)."""
    model = ''
    try:
        for line in pathlib.Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    usable = len(os.sched_getaffinity(0))
    return f'{model or "unknown CPU"}, {os.cpu_count()} cores (nproc {usable})'


def _interrupt(signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt(f'signal {signum}')


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run the mission (or the comparison), return its exit code."""
    args = _parser().parse_args(argv)
    # A closed terminal (SIGHUP) or a supervisor's SIGTERM stops the mission as Ctrl-C does:
    # every process of the run is stopped, none is left behind.
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _interrupt)
    run_dir = (args.run_dir or pathlib.Path(tempfile.mkdtemp(prefix='achord-mission-'))).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    display = progress.Display(quiet=args.quiet, tty=sys.stdout.isatty(),
                               log_file=run_dir / 'mission.log')
    try:
        claim = claim_domain(os.environ, args.domain_id)
    except DomainError as error:
        print(f'error: {error}', file=sys.stderr)
        display.close()
        return 2
    args.domain_id, args.domain_claimed = claim.domain_id, claim.claimed
    try:
        if args.compare == 'ordered':
            return compare_ordered(args, run_dir, display)
        result = run_once(args, run_dir, display)
        if isinstance(result, int):
            return result
        return 0 if result['ok'] else 1
    finally:
        claim.release()
        display.close()


if __name__ == '__main__':
    sys.exit(main())
