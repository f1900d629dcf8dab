"""
The simulated mission of `./achord mission`, shortened, delivers every report exactly once.

It runs the real executables (world with simulated radio links, bridges, reporters, traffic
generators, monitor) as separate processes from the same deployment file as the main job,
with faster robots and fewer reports, and on other ports so it can run beside a mission.
spot1 still drives beyond the 0 dB boundary, so its link goes down; its tunnel is long enough
that only its return-to-comms behaviour brings it back (the world makes it obey RETURNING).
"""

import os
import pathlib
import re
import subprocess

import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
MISSION = ROOT / 'install' / 'achord_sim' / 'lib' / 'achord_sim' / 'mission'
PORT_SHIFT = 300


def _shortened(tmp_path: pathlib.Path) -> pathlib.Path:
    doc = yaml.safe_load((ROOT / 'config' / 'mission_loopback.yaml').read_text())
    for block in doc.values():
        params = block['ros__parameters']
        for key, value in list(params.items()):
            if key.endswith(('port', 'bridge_port', 'relay_port')) and isinstance(value, int):
                params[key] = value + PORT_SHIFT
    world = doc['/world']['ros__parameters']
    world['routes.spot1.waypoints'] = [0.0, 0.0, 160.0, 0.0]  # the far end only at 13 s
    world['routes.spot1.speed_m_s'] = 12.0
    world['routes.spot2.speed_m_s'] = 10.0
    world['routes.spot1.start_s'] = world['routes.spot2.start_s'] = 0.0  # out of comms 8-12 s
    for name in ('/spot1/traffic_generator', '/spot2/traffic_generator',
                 '/base/mission_monitor'):
        params = doc[name]['ros__parameters']
        params['artifact_count'] = 10
        params['telemetry_count'] = 200  # 2-12 s: sent before, during and after the outage
        if 'artifact_period_s' in params:
            params['artifact_period_s'] = 0.5
            params['telemetry_period_s'] = 0.05
            params['start_delay_s'] = 2.0
    path = tmp_path / 'mission.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_shortened_mission_delivers_everything_exactly_once(tmp_path):
    assert MISSION.is_file(), f'{MISSION} is not installed: run ./achord setup'
    done = subprocess.run([str(MISSION), '--params-file', str(_shortened(tmp_path)),
                           '--timeout', '100', '--run-dir', str(tmp_path / 'run')],
                          env=dict(os.environ), capture_output=True, text=True, timeout=160)
    out = done.stdout + done.stderr
    assert done.returncode == 0, out[-6000:]
    assert 'MISSION OK' in out
    assert 'link spot1-base: none comms' in out, 'spot1 never lost its link: ' + out[-3000:]
    table = [line for line in out.splitlines() if 'telemetry' in line and ' ok' in line]
    assert len(table) == 2, out[-3000:]
    # The world logs every mode change of spot1 with what it does and its distance from base.
    turns = re.findall(r'spot1 \w+ -> (RETURNING|EXPLORING): (.*) at (\d+) m from the base', out)
    returns = [i for i, (mode, _, _) in enumerate(turns) if mode == 'RETURNING']
    assert returns, 'spot1 never went RETURNING: ' + out[-3000:]
    assert turns[returns[0]][1] == 'turns back towards the base', turns
    for i in returns:
        if i + 1 < len(turns):
            assert int(turns[i + 1][2]) < int(turns[i][2]), \
                f'spot1 did not drive back towards the base while RETURNING: {turns}'

