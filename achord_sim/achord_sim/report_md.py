"""
report.md: the mission's figures in the layout of the paper's Table I.

One row per metric, one column for the run and one per robot, and the reference column: what
the project's design brief (/work/shared/DESIGN.md, section 1) says of the paper's field
results. The brief does not give the paper's Table I values per run, so the column says so
rather than inventing them. Pure: takes report.json's content, returns text.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

# (key, label, unit formatter, the design brief's summary of the paper's field results)
ROWS: Sequence[tuple[str, str, Callable[[Any], str], str]] = (
    ('time_exploring_s', 'Time exploring', lambda v: f'{v:.0f} s', 'not given'),
    ('exploring_robots', 'Exploring robots', lambda v: f'{v}', 'up to 6'),
    ('radios_deployed', 'Radios deployed', lambda v: f'{v}', 'up to 13'),
    ('max_delay_s', 'Max delay (publish to base)', lambda v: f'{v:.1f} s', 'not given'),
    ('max_outage_s', 'Longest time data could not reach the base', lambda v: f'{v:.1f} s',
     'not given'),
    ('effective_range_m', 'Effective comms range', lambda v: f'{v:.0f} m',
     'comms kept over 150+ m of exploration'),
    ('effective_range_direct_m', '... direct (1 hop)', lambda v: f'{v:.0f} m', 'not given'),
    ('effective_range_through_hops_m', '... through hops', lambda v: f'{v:.0f} m',
     'not given'),
    ('up_time_fraction', 'Up time (route to base)', lambda v: f'{100 * v:.0f} %', 'not given'),
    ('peak_rate_robots_to_base_mbit_s', 'Peak rate robots -> base', lambda v: f'{v:.2f} Mbit/s',
     'around 20 Mbit/s at the base'),
    ('peak_rate_base_to_robots_mbit_s', 'Peak rate base -> robots', lambda v: f'{v:.2f} Mbit/s',
     'not given'),
    ('mean_rate_robots_to_base_mbit_s', 'Mean rate robots -> base', lambda v: f'{v:.3f} Mbit/s',
     'not given'),
    ('mean_rate_base_to_robots_mbit_s', 'Mean rate base -> robots', lambda v: f'{v:.3f} Mbit/s',
     'not given'),
    ('peak_backlog_after_reconnect_bytes', 'Peak backlog after reconnect',
     lambda v: f'{v / 1000:.0f} kB', 'not given'),
)

DIFFERENCES = (
    'The paper\'s column is what the design brief summarises of the field results (teams of '
    'up to 6 robots, up to 13 radios, peak rates around 20 Mbit/s at the base, comms over '
    '150+ m); the brief does not give the paper\'s Table I per run, so no per-run value is '
    'quoted. What differs in the setup: a simulated tunnel world on one machine instead of a '
    'mine or cave; every radio a simulated channel (log-distance path loss, 1 MHz Shannon '
    'capacity at half MAC efficiency, capped at 2 Mbit/s a link) instead of real mesh radios, '
    'so rates are about ten times lower than the field\'s; synthetic traffic (telemetry as key '
    'data, artifact reports as mission-critical) instead of maps and detections; a mission of '
    'minutes, not an hour.')


def _cell(row: tuple[str, str, Callable[[Any], str], str], values: Mapping[str, Any]) -> str:
    value = values.get(row[0])
    return '' if value is None else row[2](value)


def table(columns: Mapping[str, Mapping[str, Any]], *, reference: bool = True) -> list[str]:
    """Return Table I's Markdown lines: a row per metric, a column per run/robot."""
    names = list(columns)
    tail = ' | paper (design brief) |' if reference else ' |'
    head = '| metric | ' + ' | '.join(names) + tail
    lines = [head, '|' + '---|' * (len(names) + 1 + int(reference))]
    for row in ROWS:
        cells = [_cell(row, columns[n]) for n in names]
        if not any(cells):
            continue
        lines.append(f'| {row[1]} | ' + ' | '.join(cells)
                     + (f' | {row[3]} |' if reference else ' |'))
    return lines


def messages_table(by_class: Mapping[str, Mapping[str, int]]) -> list[str]:
    """Return the messages-per-class table."""
    lines = ['| class | generated | delivered | lost | duplicated |', '|---|---|---|---|---|']
    for name, m in sorted(by_class.items()):
        lines.append(f"| {name} | {m['generated']} | {m['delivered']} | {m['lost']} | "
                     f"{m['duplicated']} |")
    return lines


def render(report: Mapping[str, Any], *, title: str = 'Simulated mission') -> str:
    """Return report.md for one run's report.json content."""
    metrics = report.get('metrics', {})
    columns: dict[str, Mapping[str, Any]] = {'this run': report.get('table_i', {})}
    columns.update(metrics.get('per_robot', {}))
    out = [f'# {title}', '',
           f"Result: **{'OK' if report.get('ok') else 'FAILED'}** after "
           f"{report.get('elapsed_s', 0)} s; every figure is computed from the run's raw logs "
           '(arrivals at the base with their publish stamps, the world\'s track, the robots\' '
           'buffer status and behaviour states).', '',
           '## Table I', '', *table(columns), '', DIFFERENCES, '',
           '## Messages per class', '', *messages_table(metrics.get('messages_by_class', {})),
           '', 'Largest delay per class: ' + ', '.join(
               f'{k} {v:.2f} s' for k, v in sorted(metrics.get('max_delay_by_class_s',
                                                               {}).items())) + '.', '']
    out += _plots(report.get('plots', {}))
    if report.get('compare'):
        out += compare_section(report['compare'])
    return '\n'.join(out) + '\n'


def _plots(plots: Mapping[str, str]) -> list[str]:
    captions = {'backlog': 'Backlog per robot, comms state shaded',
                'network': 'Network snapshots (links coloured by SNR)',
                'connectivity': 'Connectivity map with robot tracks',
                'rates': 'Data rates at the base',
                'backlog_after_reconnect': 'Backlog after reconnection, ordered vs unordered'}
    out = ['## Plots', ''] if plots else []
    for key, name in plots.items():
        out += [f'### {captions.get(key, key)}', '', f'![{key}]({name})', '']
    return out


def compare_section(compare: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Return the ordered-vs-unordered section of a compare run."""
    names = [n for n in ('ordered', 'unordered') if n in compare]
    out = ['## Ordered vs unordered mission-critical data', '',
           'The same seeded mission twice on one radio channel: the ordered run replays the '
           'unordered run\'s goals and radio drops (the same tracks over the same mesh), so '
           'only the base\'s Data Reporter differs: with `ordered`, mission-critical data is '
           'delivered in order and acknowledged only once delivered, so what arrives after a '
           'loss stays queued at the robot until the gap fills. Backlog is the robots\' '
           'measured buffer_status.', '',
           '| | ' + ' | '.join(names) + ' |', '|---|' + '---|' * len(names)]
    rows = (('peak_backlog_after_reconnect_bytes', 'peak backlog after reconnect',
             lambda v: f'{v / 1000:.0f} kB'),
            ('mean_backlog_after_reconnect_bytes', 'mean backlog in the 60 s after reconnect',
             lambda v: f'{v / 1000:.0f} kB'),
            ('peak_mc_backlog_after_reconnect_bytes',
             'peak mission-critical backlog after reconnect', lambda v: f'{v / 1000:.1f} kB'),
            ('peak_mc_backlog_bytes', 'peak mission-critical backlog',
             lambda v: f'{v / 1000:.1f} kB'),
            ('mean_mc_backlog_bytes', 'mean mission-critical backlog',
             lambda v: f'{v / 1000:.1f} kB'),
            ('reconnects', 'reconnects', lambda v: f'{v}'),
            ('max_delay_mission_critical_s', 'max delay, mission-critical',
             lambda v: f'{v:.1f} s'),
            ('ok', 'every report exactly once', lambda v: 'yes' if v else 'NO'))
    for key, label, fmt in rows:
        if any(key in compare[n] for n in names):
            out.append(f'| {label} | ' + ' | '.join(
                '' if key not in compare[n] else 'no reconnect' if compare[n][key] is None
                else fmt(compare[n][key]) for n in names) + ' |')
    out.append('')
    return out
