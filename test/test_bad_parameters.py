"""
A wrong parameter stops an installed executable at start-up, naming the parameter.

Runs the real executables as `ros2 run` would, with a parameter file that has one bad value,
and expects exit code 2 and the parameter's name in the message, well before any timeout.
"""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
INSTALL = ROOT / 'install'

CASES = [
    ('achord_sim', 'traffic_generator', 'artifact_period_s: -1.0',
     "parameter 'artifact_period_s' = -1.0 is out of range"),
    ('achord_sim', 'traffic_generator', 'telemetry_count: many',
     "parameter 'telemetry_count' = 'many' has type str, expected int"),
    ('achord_sim', 'mission_monitor', 'report_period_s: 0.0',
     "parameter 'report_period_s' = 0.0 is out of range"),
    # Authenticated by default: no key_file, no start (unless allow_unauthenticated).
    ('achord_mm_bridge', 'mm_bridge', 'robot_id: spot1', "parameter 'key_file' is not set"),
    ('achord_data_reporter', 'data_reporter', 'robot_id: spot1',
     "parameter 'key_file' is not set"),
]


@pytest.mark.parametrize('package, name, line, message', CASES,
                         ids=[f'{c[1]}-{c[2].split(":")[0]}' for c in CASES])
def test_bad_parameter_stops_the_executable_naming_it(tmp_path, package, name, line, message):
    exe = INSTALL / package / 'lib' / package / name
    if not exe.is_file():
        pytest.fail(f'{exe} is not installed: run ./achord setup')
    params = tmp_path / 'bad.yaml'
    params.write_text(f'/bad_params/{name}:\n  ros__parameters:\n    {line}\n')
    done = subprocess.run([str(exe), '--ros-args', '--params-file', str(params),
                           '-r', '__ns:=/bad_params'],
                          env=dict(os.environ), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert message in done.stderr


def test_misspelt_parameter_stops_the_executable_with_a_suggestion(tmp_path):
    exe = INSTALL / 'achord_sim' / 'lib' / 'achord_sim' / 'traffic_generator'
    params = tmp_path / 'typo.yaml'
    params.write_text('/bad_params/traffic_generator:\n  ros__parameters:\n'
                      '    artifact_perod_s: 1.0\n')
    done = subprocess.run([str(exe), '--ros-args', '--params-file', str(params),
                           '-r', '__ns:=/bad_params'],
                          env=dict(os.environ), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert ("parameter 'artifact_perod_s' is not a parameter of /bad_params/traffic_generator "
            "(did you mean 'artifact_period_s'?)") in done.stderr


def _node_executables():
    found = []
    for exe in sorted(INSTALL.glob('*/lib/*/*')):
        package, name = exe.parent.name, exe.name
        not_nodes = ('mission', 'robot', 'keygen', 'fit')  # command-line tools, not nodes
        if exe.is_file() and os.access(exe, os.X_OK) and name not in not_nodes:
            found.append((package, name))
    return found


@pytest.mark.parametrize('package, name', _node_executables(),
                         ids=[n for _, n in _node_executables()])
def test_every_node_executable_stops_on_an_unknown_parameter(tmp_path, package, name):
    """Each node refuses a file entry it does not declare (or first a required one missing)."""
    params = tmp_path / 'unknown.yaml'
    params.write_text(f'/bad_params/{name}:\n  ros__parameters:\n'
                      '    no_such_parameter_xyz: 1\n')
    done = subprocess.run([str(INSTALL / package / 'lib' / package / name), '--ros-args',
                           '--params-file', str(params), '-r', '__ns:=/bad_params'],
                          env=dict(os.environ), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "parameter '" in done.stderr, done.stderr


# Bad configurations that only show in several parameters together (issue 15).
_BRIDGE = ('robot_id: base\n    bind_host: 127.0.0.1\n    bind_port: {port}\n'
           '    peer_ids: [spot1, spot2]\n')
BAD_CONFIGS = [
    ('achord_data_reporter', 'data_reporter',
     'robot_id: base\n    store_dir: ""\n    topic_names: [map]\n'
     '    topics.map.type: nope_msgs/msg/Nothing\n    topics.map.destinations: [spot1]\n',
     "parameter 'topics.map.type' = 'nope_msgs/msg/Nothing': type 'nope_msgs/msg/Nothing': "
     "package 'nope_msgs' is not installed"),
    ('achord_data_reporter', 'data_reporter',
     'robot_id: base\n    store_dir: ""\n    topic_names: [map]\n'
     '    topics.map.type: std_msgs/msg/NoSuchMessage\n',
     "parameter 'topics.map.type' = 'std_msgs/msg/NoSuchMessage'"),
    ('achord_mm_bridge', 'mm_bridge',
     _BRIDGE + '    peers.spot1.host: 10.0.0.7\n    peers.spot1.port: 47400\n'
     '    peers.spot2.host: 10.0.0.7\n    peers.spot2.port: 47400\n',
     "parameter 'peers.spot2.host' = '10.0.0.7' with port 47400 is the address of peer "
     "'spot1' too"),
    ('achord_mm_bridge', 'mm_bridge',
     _BRIDGE + '    peers.spot1.host: localhost\n    peers.spot1.port: {port}\n'
     '    peers.spot2.host: 10.0.0.8\n',
     "parameter 'peers.spot1.host' = 'localhost' with port {port} is this bridge's own "
     'address'),
    ('achord_mm_bridge', 'mm_bridge',
     'robot_id: base\n    max_message_bytes: 134217728\n',
     "parameter 'max_message_bytes' = 134217728 needs max_queued_bytes >="),
]


@pytest.mark.parametrize('package, name, body, message', BAD_CONFIGS,
                         ids=['unknown-type-package', 'unknown-type-name',
                              'duplicate-peer-address', 'peer-at-own-address',
                              'message-limit-above-queue'])
def test_bad_configuration_stops_the_executable_naming_it(tmp_path, package, name, body,
                                                          message):
    port = 10400 + os.getpid() % 50
    exe = INSTALL / package / 'lib' / package / name
    params = tmp_path / 'bad.yaml'
    params.write_text(f'/bad_params/{name}:\n  ros__parameters:\n    '
                      + body.format(port=port))
    done = subprocess.run([str(exe), '--ros-args', '--params-file', str(params),
                           '-r', '__ns:=/bad_params'],
                          env=dict(os.environ), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert message.format(port=port) in done.stderr, done.stderr


def test_a_bring_up_whose_reporter_accepts_more_than_its_bridge_carries_stops(tmp_path):
    port = 10450 + os.getpid() % 50
    params = tmp_path / 'limits.yaml'
    params.write_text(
        '/bad_params/mm_bridge:\n  ros__parameters:\n    robot_id: base\n'
        f'    bind_host: 127.0.0.1\n    bind_port: {port}\n'
        '    max_message_bytes: 1048576\n    allow_unauthenticated: true\n'
        '/bad_params/data_reporter:\n  ros__parameters:\n    robot_id: base\n'
        '    store_dir: ""\n    allow_unauthenticated: true\n')
    done = subprocess.run([str(INSTALL / 'achord_bringup' / 'lib' / 'achord_bringup' / 'robot'),
                           '--nodes', 'mm_bridge,data_reporter', '--ros-args',
                           '--params-file', str(params), '-r', '__ns:=/bad_params'],
                          env=dict(os.environ), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert ("parameter 'max_message_bytes' = 67108864 of /bad_params/data_reporter exceeds "
            'max_message_bytes = 1048576 of /bad_params/mm_bridge') in done.stderr, done.stderr


def test_installed_keygen_makes_a_key_once(tmp_path):
    exe = INSTALL / 'achord_mm_bridge' / 'lib' / 'achord_mm_bridge' / 'keygen'
    key = tmp_path / 'team.key'
    first = subprocess.run([str(exe), str(key)], capture_output=True, text=True, timeout=60)
    assert first.returncode == 0 and len(key.read_text().strip()) == 64, first.stderr
    again = subprocess.run([str(exe), str(key)], capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and 'refusing to overwrite' in again.stderr
