"""
The team loop of `./achord mission`, shortened: radios dropped into a multi-hop mesh, a
teammate's intent respected, a return to a comms checkpoint, every report exactly once.

It runs the real executables (world with the simulated mesh radio channel, a bring-up process
per robot with the whole node set, the base) from the shipped mission template, with fewer
reports, on other ports so it can run beside a mission. Every assertion reads report.json,
which the mission writes from what the run measured (the world's account of radios, hops and
behaviour states; the base's account of deliveries).
"""

import json
import os
import pathlib
import subprocess

import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
MISSION = ROOT / 'install' / 'achord_sim' / 'lib' / 'achord_sim' / 'mission'
TEMPLATE = ROOT / 'config' / 'mission.yaml'
# The default mission's data rates over a shorter mission.
SHORT_TRAFFIC = {'telemetry_count': 450, 'artifact_count': 30}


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
                           '--robots', '4', '--port-base', '8400', '--timeout', '150',
                           '--run-dir', str(run_dir)],
                          env=dict(os.environ), capture_output=True, text=True, timeout=175)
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
    waited = [e for r in robots.values() for e in r['rtc_episodes']
              if e['reached_waiting'] and e['ended_by'] == 'backlog_low']
    assert waited, summary
