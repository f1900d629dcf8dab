"""The report writer: report.json's table_i, report.md in Table I's layout, the plots."""

import json

from achord_sim import mission, report_md, run_log
from achord_sim.mission_recorder import bag_counts, McapBag
from achord_sim.msgdef import dependencies, full_text
from achord_sim.progress import Board, Display, redraw
import pytest

ROBOTS = ('spot1', 'spot2')
CLASSES = {'artifacts': 'mission-critical', 'telemetry': 'key'}


def _synthetic_run(run_dir):
    """Two robots for 20 s: spot2 loses its route 8..12 s and delivers late after it."""
    track, deliveries, robots_log = [], [], []
    for k in range(21):
        t = 1000.0 + k
        up2 = not 8 <= k < 12
        track.append({'t': t, 't_s': float(k), 'base_id': 'base', 'base': [0.0, 0.0],
                      'positions': {'spot1': [2.0 * k, 0.0], 'spot2': [0.0, 3.0 * k]},
                      'routes': {'spot1': {'hops': 1, 'snr_db': 30.0},
                                 'spot2': {'hops': 2 if up2 else 0,
                                           'snr_db': 12.0 if up2 else None}},
                      'radios': {'spot2/radio0': [0.0, 20.0]} if k >= 5 else {},
                      'links': [['base', 'spot1', 30.0]],
                      'behaviors': {}, 'base_rx_bytes': 50_000 * k, 'base_tx_bytes': 500 * k})
        for robot in ROBOTS:
            robots_log.append({'t': t, 'robot': robot, 'kind': 'buffer',
                               'total_bytes': 40_000 if robot == 'spot2' and 8 <= k < 14
                               else 1000, 'by_class': {}})
        deliveries.append({'t': t + 0.5, 'robot': 'spot1', 'topic': 'telemetry', 'index': k,
                           'stamp': t + 0.2, 'bytes': 6000, 'dup': False})
        if up2:
            stamp = t + 0.3 if k != 12 else 1008.0  # published at 8 s, delivered at 12.5 s
            deliveries.append({'t': t + 0.5, 'robot': 'spot2', 'topic': 'artifacts',
                               'index': k, 'stamp': stamp, 'bytes': 400, 'dup': False})
    robots_log.append({'t': 1000.0, 'robot': 'spot1', 'kind': 'behavior',
                       'state': 'EXPLORING', 'reason': ''})
    for name, rows in ((run_log.WORLD_TRACK, track), (run_log.DELIVERIES, deliveries),
                       (run_log.ROBOTS, robots_log)):
        (run_dir / name).write_text(''.join(json.dumps(r) + '\n' for r in rows))
    for robot in ROBOTS:
        run_log.write_json(run_dir / run_log.traffic_file(robot), {
            'robot': robot, 'topics': {'telemetry': {'generated': 21 if robot == 'spot1'
                                                     else 0},
                                       'artifacts': {'generated': 0 if robot == 'spot1'
                                                     else 17}}})
    run_log.write_json(run_dir / 'world_stats.json',
                       {'radios': [{'id': 'spot2/radio0', 'by': 'spot2'}]})


def test_report_json_has_table_i_and_md_has_its_rows_and_the_plots(tmp_path):
    _synthetic_run(tmp_path)
    report = mission.write_report(tmp_path, {'ok': True, 'elapsed_s': 20.0}, ROBOTS, CLASSES)
    t = json.loads((tmp_path / 'report.json').read_text())['table_i']
    for key in ('time_exploring_s', 'exploring_robots', 'radios_deployed', 'max_delay_s',
                'effective_range_m', 'up_time_fraction', 'peak_rate_robots_to_base_mbit_s',
                'peak_rate_base_to_robots_mbit_s'):
        assert key in t
    assert t['radios_deployed'] == 1 and t['exploring_robots'] == 1
    assert abs(t['max_delay_s'] - 4.5) < 1e-6
    assert t['max_outage_s'] == 4.5  # published at 8 s, nothing arrived until 12.5 s
    assert abs(t['up_time_fraction'] - (1 + 17 / 21) / 2) < 1e-3
    assert t['effective_range_through_hops_m'] == 60.0  # spot2's last sample (no extrapolation)
    assert t['peak_rate_robots_to_base_mbit_s'] == 0.4
    assert t['peak_backlog_after_reconnect_bytes'] == 40_000
    md = (tmp_path / 'report.md').read_text()
    assert '| Radios deployed | 1 | 0 | 1 | up to 13 |' in md
    assert 'does not give the paper\'s Table I' in md
    for key in ('backlog', 'network', 'connectivity', 'rates'):
        assert (tmp_path / f'{key}.png').stat().st_size > 1000
        assert f'![{key}]({key}.png)' in md
    assert report['metrics']['messages_by_class']['mission-critical']['lost'] == 0


def test_compare_section_shows_both_runs():
    lines = report_md.compare_section({
        'ordered': {'peak_backlog_after_reconnect_bytes': 400_000, 'reconnects': 3, 'ok': True},
        'unordered': {'peak_backlog_after_reconnect_bytes': 250_000, 'reconnects': 3,
                      'ok': True}})
    assert '| peak backlog after reconnect | 400 kB | 250 kB |' in lines


def test_message_definition_text_lists_each_dependency_once_after_the_main_type():
    files = {('p', 'A'): 'std_msgs/Header header\nB[] bs\nB other\nuint8 X=1\nstring s\n',
             ('p', 'B'): 'builtin_interfaces/Time t\nfloat64[<=3] v\n',
             ('std_msgs', 'Header'): 'builtin_interfaces/Time stamp\nstring frame_id\n',
             ('builtin_interfaces', 'Time'): 'int32 sec\nuint32 nanosec\n'}
    assert dependencies('p', files[('p', 'A')]) == [('std_msgs', 'Header'), ('p', 'B')]
    text = full_text('p/msg/A', lambda pkg, name: files[(pkg, name)])
    assert text.count('MSG: builtin_interfaces/Time') == 1
    assert text.index('MSG: std_msgs/Header') < text.index('MSG: p/B')
    assert text.startswith('std_msgs/Header header')


def test_the_bag_counts_messages_per_topic(tmp_path):
    bag = McapBag(tmp_path / 'x.mcap', find=lambda pkg, name: 'string data\n')
    for i in range(3):
        bag.write('/a', 'std_msgs/msg/String', b'\x00\x01\x00\x00\x02\x00\x00\x00x\x00',
                  log_time_ns=i)
    bag.write('/b', 'std_msgs/msg/String', b'\x00\x01\x00\x00\x01\x00\x00\x00\x00',
              log_time_ns=5)
    bag.close()
    assert bag_counts(tmp_path / 'x.mcap') == {'/a': 3, '/b': 1}


def test_the_status_block_follows_the_logs_and_redraws_in_place(tmp_path):
    _synthetic_run(tmp_path)
    board = Board(tmp_path, ROBOTS)
    board.update()
    lines = board.lines(12.0)
    assert 'spot1' in lines[2] and 'EXPLORING' in lines[2] and '30.0 dB' in lines[2]
    assert redraw(lines, 4).startswith('\x1b[4F')
    assert board.state['spot2']['delivered'] == 17


@pytest.mark.parametrize('quiet, tty', [(True, False), (False, False), (False, True)])
def test_the_display_shows_what_its_mode_promises_and_logs_everything(
        tmp_path, capsys, quiet, tty):
    _synthetic_run(tmp_path)
    display = Display(quiet=quiet, tty=tty, log_file=tmp_path / 'mission.log')
    display.follow(Board(tmp_path, ROBOTS))
    display.process_output('spot1', 'a node line')
    for elapsed in (0.5, 5.0, 10.6, 12.0):
        display.tick(elapsed)
    display.say('[mission] progress')
    display.say('[mission] OK after 12.0 s', always=True)
    display.close()
    out = capsys.readouterr().out
    log = (tmp_path / 'mission.log').read_text()
    assert '[spot1] a node line' in log and '[mission] progress' in log  # always the whole run
    assert '[mission] OK after 12.0 s' in out  # the result, in every mode
    if quiet:
        assert out == '[mission] OK after 12.0 s\n'
    elif tty:  # the block redrawn in place, no scrolling process lines
        assert '[spot1] a node line' not in out and out.count('\x1b[2K') > len(ROBOTS)
        assert '\x1b[' in out.split('[mission] progress')[0]
    else:  # CI: process lines scroll, one status line per 10 s (at 0.5 s and 10.6 s)
        assert '[spot1] a node line' in out and '\x1b[' not in out
        status = [line for line in out.splitlines() if line.startswith('[mission] ')
                  and ' s: ' in line]
        assert len(status) == 2, out
