"""
The team loop of `./achord mission`, shortened: radios dropped into a multi-hop mesh, a
teammate's intent respected, a return to a comms checkpoint, every report exactly once.

It runs the real executables (world with the simulated mesh radio channel, a bring-up process
per robot with the whole node set, the base) from the shipped mission template, with fewer
reports, on a DDS domain and ports of its own (the mission claims them: ROS_DOMAIN_ID is left
out) so it can run beside a mission. Every assertion reads report.json, which the mission
writes from what the run measured (the world's account of radios, hops and behaviour states;
the base's account of deliveries).
"""

import json
import os
import pathlib
import subprocess

from achord_sim.mission_recorder import bag_counts
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
MISSION = ROOT / 'install' / 'achord_sim' / 'lib' / 'achord_sim' / 'mission'
TEMPLATE = ROOT / 'config' / 'mission.yaml'
# The default mission's data rates over a shorter mission.
SHORT_TRAFFIC = {'telemetry_count': 450, 'artifact_count': 30}


def _own_domain_env():
    """Return this environment without ROS_DOMAIN_ID: the mission claims a domain itself."""
    return {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}


def _shortened(tmp_path: pathlib.Path) -> pathlib.Path:
    doc = yaml.safe_load(TEMPLATE.read_text())
    mission = doc['mission']
    mission['world'] = str((TEMPLATE.parent / mission['worlds_dir'] /
                            f"{mission['world']}.yaml").resolve())
    traffic = doc['robot']['traffic_generator']
    traffic.update(SHORT_TRAFFIC)
    doc['robot']['explorer']['explore_for_s'] = 95.0  # telemetry ends at ~94 s
    # A deeper hysteresis than the paper's 200 kB: in a mission this short, most returns
    # drained below 200 kB on the way (the link comes back before the checkpoint) and only a
    # third of them waited; resuming at 100 kB makes a wait at the checkpoint the rule.
    doc['robot']['return_to_comms']['lower_bytes'] = 100000
    path = tmp_path / 'mission.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_short_mission_runs_the_whole_team_loop(tmp_path):
    assert MISSION.is_file(), f'{MISSION} is not installed: run ./achord setup'
    run_dir = tmp_path / 'run'
    done = subprocess.run([str(MISSION), '--template', str(_shortened(tmp_path)),
                           '--robots', '4', '--timeout', '150',
                           '--run-dir', str(run_dir)],
                          env=_own_domain_env(), capture_output=True, text=True, timeout=210)
    out = done.stdout + done.stderr
    (tmp_path / 'mission.log').write_text(out)  # the whole run, for a failure's post-mortem
    report_file = run_dir / 'report.json'
    assert report_file.is_file(), out[-6000:]
    report = json.loads(report_file.read_text())
    summary = '\n'.join(line for line in out.splitlines() if line.startswith('[mission]'))
    robots = report['robots']
    assert done.returncode == 0 and report['ok'], summary + out[-4000:]
    for robot, r in robots.items():
        assert r['delivered'] == r['expected'] > 0 and r['duplicates'] == 0, (robot, summary)
        assert r['key_out_of_order'] == 0, (robot, summary)
    assert sum(r['radios_dropped'] for r in robots.values()) >= 2, summary
    assert max(r['max_hops'] for r in robots.values()) >= 3, summary
    assert sum(r['skipped_drops_for_teammate'] for r in robots.values()) >= 1, summary
    # Robots went back for comms, reached a checkpoint and WAITED there, and came out of it
    # because the backlog drained (checkpoints are recorded only where the bridge hears the
    # base, and robots do not relay, so a checkpoint is a place that keeps its comms).
    returned = [e for r in robots.values() for e in r['rtc_episodes']
                if e['ended_by'] == 'backlog_low']
    print(f"{sum(e['reached_waiting'] for e in returned)} of {len(returned)} returns waited")
    assert any(e['reached_waiting'] for e in returned), summary
    _check_report_against_the_raw_logs(run_dir, report)


def _lines(path):
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _check_report_against_the_raw_logs(run_dir, report):
    """Recompute delay, rates and range from the raw logs, here, and compare with table_i."""
    import numpy as np
    table = report['table_i']
    arrivals = _lines(run_dir / 'deliveries.jsonl')
    track = sorted(_lines(run_dir / 'world_track.jsonl'), key=lambda r: r['t'])
    firsts = [a for a in arrivals if not a['dup']]
    assert len(firsts) == sum(r['expected'] for r in report['robots'].values())
    delay = max(a['t'] - a['stamp'] for a in firsts)
    assert abs(table['max_delay_s'] - delay) < 0.01, (table, delay)
    assert delay > 0
    # Datagram bytes the mesh delivered to / from the base per world sample (1 s).
    for key, field in (('peak_rate_robots_to_base_mbit_s', 'base_rx_bytes'),
                       ('peak_rate_base_to_robots_mbit_s', 'base_tx_bytes')):
        peak = max((b[field] - a[field]) * 8 / (b['t'] - a['t']) / 1e6
                   for a, b in zip(track, track[1:]))
        assert abs(table[key] - peak) < 0.001, (key, table[key], peak)
    assert table['peak_rate_robots_to_base_mbit_s'] > table['peak_rate_base_to_robots_mbit_s']
    # Effective range: the robot's distance from the base when its data arrived.
    times = np.array([r['t'] for r in track])
    base = np.array(track[0]['base'])
    farthest = 0.0
    for a in firsts:
        xs = np.array([r['positions'][a['robot']][0] for r in track])
        ys = np.array([r['positions'][a['robot']][1] for r in track])
        at = np.array([np.interp(a['t'], times, xs), np.interp(a['t'], times, ys)])
        i = int(np.argmin(np.abs(times - a['t'])))
        if track[i]['routes'][a['robot']]['hops'] > 0:
            farthest = max(farthest, float(np.linalg.norm(at - base)))
    assert abs(table['effective_range_m'] - farthest) < 2.0, (table, farthest)
    assert table['effective_range_through_hops_m'] > 0
    assert table['radios_deployed'] == len(report['radios']) >= 2
    assert table['exploring_robots'] == 4
    # Up time: the share of world samples in which a robot had a route, averaged over robots.
    up = [sum(1 for r in track if r['routes'][robot]['hops'] > 0) / len(track)
          for robot in report['robots']]
    assert abs(table['up_time_fraction'] - sum(up) / len(up)) < 0.002, (table, up)
    assert 0 < table['up_time_fraction'] <= 1
    rx = [(b['base_rx_bytes'] - a['base_rx_bytes']) * 8 / (b['t'] - a['t']) / 1e6
          for a, b in zip(track, track[1:])]
    assert abs(table['mean_rate_robots_to_base_mbit_s'] - sum(rx) / len(rx)) < 0.001
    for plot in ('backlog', 'network', 'connectivity', 'rates'):
        assert (run_dir / f'{plot}.png').stat().st_size > 1000, plot
        assert f'({plot}.png)' in (run_dir / 'report.md').read_text()
    counts = bag_counts(run_dir / 'mission.mcap')
    robots_log = _lines(run_dir / 'robots.jsonl')
    for robot in report['robots']:
        for topic in ('artifacts', 'telemetry'):
            logged = sum(1 for a in arrivals if (a['robot'], a['topic']) == (robot, topic))
            assert counts.get(f'/base/{robot}/{topic}') == logged, (robot, topic, counts)
        for topic, kind in (('buffer_status', 'buffer'), ('behavior/state', 'behavior'),
                            ('ncds/status', 'ncds')):
            logged = sum(1 for r in robots_log if (r['robot'], r['kind']) == (robot, kind))
            assert counts.get(f'/{robot}/{topic}') == logged > 0, (robot, topic, counts)
        assert counts.get(f'/{robot}/pose', 0) > 10
    _check_the_bag_decodes_as_ros2(run_dir / 'mission.mcap', arrivals)


def _check_the_bag_decodes_as_ros2(path, arrivals):
    """Read the bag back with mcap-ros2-support's decoder, as Foxglove and ros2 bag would."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    seen: dict[str, int] = {}
    telemetry = set()
    with open(path, 'rb') as stream:
        for _schema, channel, _message, msg in make_reader(
                stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
            if channel.topic.endswith('/telemetry'):
                telemetry.add(msg.data)
            elif channel.topic.endswith('/buffer_status'):
                assert msg.total_bytes >= 0
    assert seen == bag_counts(path)
    sent = sum(1 for a in arrivals if a['topic'] == 'telemetry' and not a['dup'])
    assert len(telemetry) == sent  # every report's payload, decoded from the bag


def test_a_robot_that_cannot_start_fails_the_mission_at_once_saying_why(tmp_path):
    """A node stopped by a wrong parameter: the mission ends then and shows its error line."""
    doc = yaml.safe_load(TEMPLATE.read_text())
    doc['mission']['world'] = str((TEMPLATE.parent / doc['mission']['worlds_dir'] /
                                   f"{doc['mission']['world']}.yaml").resolve())
    doc['robot']['data_reporter']['commit_period_s'] = -1.0
    template = tmp_path / 'mission.yaml'
    template.write_text(yaml.safe_dump(doc, sort_keys=False))
    done = subprocess.run([str(MISSION), '--template', str(template), '--robots', '1',
                           '--quiet', '--run-dir', str(tmp_path / 'run')],
                          env=_own_domain_env(), capture_output=True, text=True, timeout=120)
    out = done.stdout + done.stderr
    assert done.returncode == 1, out
    assert 'spot1 stopped early' in out, out
    shown = [line for line in out.splitlines() if line.startswith('[mission]   spot1: ')]
    assert any('commit_period_s' in line for line in shown), out
    assert 'not every report arrived' not in out, out
