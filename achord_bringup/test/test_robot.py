"""The robot bring-up runs several nodes in one process and stops on any bad parameter."""

import os
import pathlib
import socket
import subprocess
import sys

from achord_bringup.robot import main


def test_unknown_node_exits_2_naming_it(capsys):
    assert main(['robot', '--nodes', 'mm_bridge,warp_drive']) == 2
    assert "unknown node 'warp_drive'" in capsys.readouterr().err


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def _run(tmp_path: pathlib.Path, nodes: str, yaml_text: str) -> subprocess.CompletedProcess:
    params = tmp_path / 'robot.yaml'
    params.write_text(yaml_text)
    code = ('import sys; from achord_bringup.robot import main; sys.exit(main(sys.argv))')
    return subprocess.run([sys.executable, '-c', code, '--nodes', nodes, '--ros-args',
                           '--params-file', str(params), '-r', '__ns:=/bringup_test'],
                          env=dict(os.environ), capture_output=True, text=True, timeout=60)


def test_a_bad_parameter_of_the_second_node_stops_the_bringup(tmp_path):
    done = _run(tmp_path, 'mm_bridge,data_reporter', f"""
/bringup_test/mm_bridge:
  ros__parameters:
    robot_id: spot9
    bind_host: 127.0.0.1
    bind_port: {_free_udp_port()}
    allow_unauthenticated: true
/bringup_test/data_reporter:
  ros__parameters:
    robot_id: spot9
    allow_unauthenticated: true
    store_dir: '{tmp_path / 'store'}'
    status_period_s: -1.0
""")
    assert done.returncode == 2, done.stdout + done.stderr
    assert "parameter 'status_period_s' = -1.0 is out of range" in done.stderr
