"""
The mission's figures in the paper's terms, computed from the raw logs of the run.

Every function takes what the run measured (`run_log`'s rows: arrivals at the base with their
publish stamps, the world's track of positions, routes and base traffic, the robots' buffer
status and behaviour states) and nothing from the settings. Pure: no rclpy, no files (`load`
reads a run directory into `RunLogs`).

Definitions:
- delay of a message: arrival at the base minus its publish stamp (first copies only); the
  largest per data class.
- outage of a robot: the longest time in which nothing of it arrived although some of its data
  was already published (from the later of the last arrival and that publish stamp to the
  next arrival): the longest time its reliable data could not reach the base.
- effective range: the farthest a robot was from the base at an arrival of its data; direct
  when the world's route had one hop at that moment, through hops when more.
- up time: the share of the world's samples in which a robot had a route to the base.
- rates: datagram bytes the mesh delivered to (from) the base in each 1 s sample of the world's
  track, in Mbit/s; and the report payload bytes that arrived in each 1 s window.
- backlog after reconnect: a robot's queued bytes (its buffer_status) from the moment its route
  to the base comes back until `window_s` later; the peak of each such curve.
"""

from __future__ import annotations

import bisect
from collections import defaultdict
from dataclasses import dataclass, field
import math
import pathlib
from typing import Any, Iterable, Mapping, Sequence

from achord_sim import run_log

EXPLORING = 'EXPLORING'
RECONNECT_WINDOW_S = 60.0

Row = Mapping[str, Any]


@dataclass
class RunLogs:
    """The raw logs of one run, as rows."""

    deliveries: list[Row] = field(default_factory=list)
    track: list[Row] = field(default_factory=list)
    robots_log: list[Row] = field(default_factory=list)
    traffic: dict[str, Row] = field(default_factory=dict)
    world: Row = field(default_factory=dict)


def load(run_dir: str | pathlib.Path, robots: Iterable[str]) -> RunLogs:
    """Read a run directory's logs (missing files give empty logs)."""
    run_dir = pathlib.Path(run_dir)
    return RunLogs(
        deliveries=list(run_log.read_lines(run_dir / run_log.DELIVERIES)),
        track=sorted(run_log.read_lines(run_dir / run_log.WORLD_TRACK), key=lambda r: r['t']),
        robots_log=sorted(run_log.read_lines(run_dir / run_log.ROBOTS), key=lambda r: r['t']),
        traffic={r: run_log.read_json(run_dir / run_log.traffic_file(r)) for r in robots},
        world=run_log.read_json(run_dir / 'world_stats.json'))


def first_copies(deliveries: Iterable[Row]) -> list[Row]:
    """Return the arrivals that were not duplicates, in arrival order."""
    return sorted((d for d in deliveries if not d.get('dup')), key=lambda d: d['t'])


def max_delay_by_class(deliveries: Iterable[Row], classes: Mapping[str, str]
                       ) -> dict[str, float]:
    """Return the largest publish-to-arrival delay (s) per data class."""
    out: dict[str, float] = {}
    for d in first_copies(deliveries):
        name = classes.get(d['topic'], d['topic'])
        out[name] = max(out.get(name, 0.0), float(d['t']) - float(d['stamp']))
    return out


def longest_outage_s(deliveries: Iterable[Row]) -> dict[str, float]:
    """Return, per robot, the longest gap between arrivals while its older data was waiting."""
    by_robot: dict[str, list[Row]] = defaultdict(list)
    for d in first_copies(deliveries):
        by_robot[d['robot']].append(d)
    out = {}
    for robot, rows in by_robot.items():
        # suffix[i]: the oldest stamp among arrivals i.. (data that was still on its way).
        suffix = [math.inf] * (len(rows) + 1)
        for i in range(len(rows) - 1, -1, -1):
            suffix[i] = min(float(rows[i]['stamp']), suffix[i + 1])
        best = 0.0
        for i in range(len(rows) - 1):
            # Nothing arrived in (a_i, a_i+1) although data published at suffix[i+1] was on
            # its way: it could not reach the base from max(a_i, that stamp) on.
            waited_from = max(float(rows[i]['t']), suffix[i + 1])
            best = max(best, float(rows[i + 1]['t']) - waited_from)
        out[robot] = best
    return out


def _interp(track: Sequence[Row], times: Sequence[float], robot: str, t: float
            ) -> tuple[float, float] | None:
    i = bisect.bisect_left(times, t)
    rows = [track[j] for j in (i - 1, i) if 0 <= j < len(track)
            and robot in track[j].get('positions', {})]
    if not rows:
        return None
    if len(rows) == 1 or rows[1]['t'] == rows[0]['t']:
        return tuple(rows[0]['positions'][robot])  # type: ignore[return-value]
    a, b = rows
    w = min(1.0, max(0.0, (t - a['t']) / (b['t'] - a['t'])))
    pa, pb = a['positions'][robot], b['positions'][robot]
    return (pa[0] + w * (pb[0] - pa[0]), pa[1] + w * (pb[1] - pa[1]))


def _hops_at(track: Sequence[Row], times: Sequence[float], robot: str, t: float) -> int:
    """Return the route's hops in the track sample nearest t (the larger on a tie)."""
    i = bisect.bisect_left(times, t)
    near = [j for j in (i - 1, i) if 0 <= j < len(track)]
    if not near:
        return 0
    best = min(abs(times[j] - t) for j in near)
    return max(int(track[j].get('routes', {}).get(robot, {}).get('hops', 0))
               for j in near if abs(times[j] - t) <= best + 1e-9)


def effective_range_m(deliveries: Iterable[Row], track: Sequence[Row]) -> dict[str, Any]:
    """Return the farthest distance from the base at an arrival: per robot, direct, hops."""
    times = [float(r['t']) for r in track]
    out: dict[str, Any] = {'direct_m': 0.0, 'through_hops_m': 0.0, 'per_robot_m': {},
                           'unrouted_arrivals': 0}
    if not track:
        return out
    base = track[0].get('base', [0.0, 0.0])
    for d in first_copies(deliveries):
        robot, t = d['robot'], float(d['t'])
        position = _interp(track, times, robot, t)
        if position is None:
            continue
        distance = math.dist(position, base)
        per = out['per_robot_m']
        per[robot] = max(per.get(robot, 0.0), distance)
        hops = _hops_at(track, times, robot, t)
        if hops == 1:
            out['direct_m'] = max(out['direct_m'], distance)
        elif hops > 1:
            out['through_hops_m'] = max(out['through_hops_m'], distance)
        else:
            out['unrouted_arrivals'] += 1
    return out


def up_time_fraction(track: Sequence[Row], robots: Iterable[str]) -> dict[str, float]:
    """Return, per robot, the share of track samples in which it had a route to the base."""
    out = {}
    for robot in robots:
        samples = [r['routes'][robot] for r in track if robot in r.get('routes', {})]
        up = sum(1 for s in samples if int(s.get('hops', 0)) > 0)
        out[robot] = up / len(samples) if samples else 0.0
    return out


def radio_rates_mbit_s(track: Sequence[Row]) -> dict[str, float]:
    """Return peak and mean datagram rates into and out of the base over the track's samples."""
    rx: list[float] = []
    tx: list[float] = []
    for a, b in zip(track, track[1:]):
        dt = float(b['t']) - float(a['t'])
        if dt <= 0:
            continue
        rx.append((int(b['base_rx_bytes']) - int(a['base_rx_bytes'])) * 8 / dt / 1e6)
        tx.append((int(b['base_tx_bytes']) - int(a['base_tx_bytes'])) * 8 / dt / 1e6)
    return {'peak_robots_to_base': max(rx, default=0.0),
            'mean_robots_to_base': sum(rx) / len(rx) if rx else 0.0,
            'peak_base_to_robots': max(tx, default=0.0),
            'mean_base_to_robots': sum(tx) / len(tx) if tx else 0.0}


def delivered_rate_windows(deliveries: Iterable[Row], *, window_s: float = 1.0
                           ) -> list[tuple[float, float]]:
    """Return (window start, Mbit/s) of report bytes arriving at the base, every window."""
    rows = sorted(deliveries, key=lambda d: d['t'])
    if not rows:
        return []
    t0 = float(rows[0]['t'])
    bins: dict[int, int] = defaultdict(int)
    for d in rows:
        bins[int((float(d['t']) - t0) // window_s)] += int(d.get('bytes', 0))
    last = max(bins)
    return [(t0 + k * window_s, bins.get(k, 0) * 8 / window_s / 1e6) for k in range(last + 1)]


def messages_by_class(deliveries: Iterable[Row], traffic: Mapping[str, Row],
                      classes: Mapping[str, str]) -> dict[str, dict[str, int]]:
    """Return generated / delivered / lost / duplicated messages per data class."""
    out: dict[str, dict[str, int]] = defaultdict(
        lambda: {'generated': 0, 'delivered': 0, 'lost': 0, 'duplicated': 0})
    for account in traffic.values():
        for topic, t in (account.get('topics') or {}).items():
            out[classes.get(topic, topic)]['generated'] += int(t.get('generated', 0))
    unique: set[tuple[str, str, int]] = set()
    for d in deliveries:
        row = out[classes.get(d['topic'], d['topic'])]
        key = (d['robot'], d['topic'], int(d['index']))
        if d.get('dup') or key in unique:
            row['duplicated'] += 1
        else:
            unique.add(key)
            row['delivered'] += 1
    for row in out.values():
        row['lost'] = max(0, row['generated'] - row['delivered'])
    return dict(out)


def behaviour_intervals(robots_log: Iterable[Row], end_t: float
                        ) -> dict[str, list[tuple[float, float, str]]]:
    """Return, per robot, its behaviour states as (start, end, state) intervals."""
    changes: dict[str, list[tuple[float, str]]] = defaultdict(list)
    for row in robots_log:
        if row.get('kind') != 'behavior':
            continue
        mine = changes[row['robot']]
        if not mine or mine[-1][1] != row['state']:
            mine.append((float(row['t']), str(row['state'])))
    out = {}
    for robot, mine in changes.items():
        ends = [t for t, _ in mine[1:]] + [max(end_t, mine[-1][0])]
        out[robot] = [(t, e, s) for (t, s), e in zip(mine, ends)]
    return out


def _union_length(intervals: Iterable[tuple[float, float]]) -> float:
    total, cur_a, cur_b = 0.0, None, None
    for a, b in sorted(intervals):
        if cur_b is None or a > cur_b:
            if cur_b is not None:
                total += cur_b - cur_a
            cur_a, cur_b = a, b
        else:
            cur_b = max(cur_b, b)
    if cur_b is not None:
        total += cur_b - cur_a
    return total


def exploring(robots_log: Iterable[Row], end_t: float) -> dict[str, Any]:
    """Return time exploring per robot, the team's (any robot exploring) and who explored."""
    spans = behaviour_intervals(robots_log, end_t)
    per = {r: sum(b - a for a, b, s in iv if s == EXPLORING) for r, iv in spans.items()}
    team = _union_length((a, b) for iv in spans.values() for a, b, s in iv if s == EXPLORING)
    return {'per_robot_s': per, 'team_s': team,
            'robots': sorted(r for r, t in per.items() if t > 0)}


def backlog_series(robots_log: Iterable[Row], *, data_class: str | None = None
                   ) -> dict[str, list[tuple[float, int]]]:
    """Return, per robot, (time, queued bytes) from its buffer_status (of one class: '1', '2')."""
    out: dict[str, list[tuple[float, int]]] = defaultdict(list)
    for row in robots_log:
        if row.get('kind') == 'buffer':
            queued = int(row['total_bytes']) if data_class is None \
                else int(row.get('by_class', {}).get(data_class, 0))
            out[row['robot']].append((float(row['t']), queued))
    return dict(out)


def reconnects(track: Sequence[Row], robot: str) -> list[float]:
    """Return the times a robot's route to the base came back after being down."""
    out = []
    was_up: bool | None = None
    for row in track:
        route = row.get('routes', {}).get(robot)
        if route is None:
            continue
        up = int(route.get('hops', 0)) > 0
        if up and was_up is False:
            out.append(float(row['t']))
        was_up = up
    return out


def backlog_after_reconnect(track: Sequence[Row], robots_log: Iterable[Row],
                            robots: Iterable[str], *, window_s: float = RECONNECT_WINDOW_S,
                            data_class: str | None = None) -> dict[str, Any]:
    """Return every reconnect's backlog curve (s after it, bytes) and the peak over all."""
    series = backlog_series(robots_log, data_class=data_class)
    events = []
    for robot in robots:
        points = series.get(robot, [])
        for t_r in reconnects(track, robot):
            curve = [(round(t - t_r, 3), b) for t, b in points if t_r <= t <= t_r + window_s]
            if curve:
                events.append({'robot': robot, 't': t_r, 'peak_bytes': max(b for _, b in curve),
                               'curve': curve})
    return {'events': events,
            'peak_bytes': max((e['peak_bytes'] for e in events), default=0)}


def compute(logs: RunLogs, robots: Sequence[str], classes: Mapping[str, str]) -> dict[str, Any]:
    """Return every figure of the run and Table I (`table_i`) from its logs."""
    end_t = float(logs.track[-1]['t']) if logs.track else 0.0
    start_t = float(logs.track[0]['t']) - float(logs.track[0].get('t_s', 0.0)) \
        if logs.track else 0.0
    delays = max_delay_by_class(logs.deliveries, classes)
    outage = longest_outage_s(logs.deliveries)
    rng = effective_range_m(logs.deliveries, logs.track)
    up = up_time_fraction(logs.track, robots)
    radio = radio_rates_mbit_s(logs.track)
    delivered = [r for _, r in delivered_rate_windows(logs.deliveries)]
    explore = exploring(logs.robots_log, end_t)
    after = backlog_after_reconnect(logs.track, logs.robots_log, robots)
    radios = [r for r in logs.world.get('radios', []) if isinstance(r, Mapping)]
    table = {
        'time_exploring_s': round(explore['team_s'], 1),
        'exploring_robots': len(explore['robots']),
        'radios_deployed': len(radios),
        'max_delay_s': round(max(delays.values(), default=0.0), 2),
        'max_outage_s': round(max(outage.values(), default=0.0), 2),
        'effective_range_m': round(max(rng['direct_m'], rng['through_hops_m']), 1),
        'effective_range_direct_m': round(rng['direct_m'], 1),
        'effective_range_through_hops_m': round(rng['through_hops_m'], 1),
        'up_time_fraction': round(sum(up.values()) / len(up), 3) if up else 0.0,
        'peak_rate_robots_to_base_mbit_s': round(radio['peak_robots_to_base'], 3),
        'peak_rate_base_to_robots_mbit_s': round(radio['peak_base_to_robots'], 3),
        'mean_rate_robots_to_base_mbit_s': round(radio['mean_robots_to_base'], 3),
        'mean_rate_base_to_robots_mbit_s': round(radio['mean_base_to_robots'], 3),
        'peak_delivered_rate_mbit_s': round(max(delivered, default=0.0), 3),
        # None, not 0, when the route never came back after a loss: nothing to measure.
        'peak_backlog_after_reconnect_bytes': int(after['peak_bytes']) if after['events']
        else None,
    }
    per_robot = {}
    for robot in robots:
        mine = [d for d in logs.deliveries if d['robot'] == robot]
        per_robot[robot] = {
            'time_exploring_s': round(explore['per_robot_s'].get(robot, 0.0), 1),
            'radios_deployed': sum(1 for r in radios if r.get('by') == robot),
            'max_delay_s': round(max(max_delay_by_class(mine, classes).values(), default=0.0),
                                 2),
            'max_outage_s': round(outage.get(robot, 0.0), 2),
            'effective_range_m': round(rng['per_robot_m'].get(robot, 0.0), 1),
            'up_time_fraction': round(up.get(robot, 0.0), 3),
            'peak_backlog_after_reconnect_bytes': max(
                (e['peak_bytes'] for e in after['events'] if e['robot'] == robot), default=0),
        }
    return {
        'table_i': table, 'per_robot': per_robot,
        'max_delay_by_class_s': {k: round(v, 3) for k, v in delays.items()},
        'messages_by_class': messages_by_class(logs.deliveries, logs.traffic, classes),
        'effective_range': rng, 'radio_rates_mbit_s': radio,
        'reconnect_events': [{k: v for k, v in e.items() if k != 'curve'}
                             for e in after['events']],
        'mission_span_s': round(end_t - start_t, 1) if logs.track else 0.0,
    }
