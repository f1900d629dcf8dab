"""The robot bring-up runs several nodes in one process and stops on any bad parameter."""

import os
import pathlib
import subprocess
import sys

from achord_bringup.robot import main


def test_unknown_node_exits_2_naming_it(capsys):
    assert main(['robot', '--nodes', 'mm_bridge,warp_drive']) == 2
    assert "unknown node 'warp_drive'" in capsys.readouterr().err


def _run(tmp_path: pathlib.Path, nodes: str, yaml_text: str) -> subprocess.CompletedProcess:
    params = tmp_path / 'robot.yaml'
    params.write_text(yaml_text)
    code = ('import sys; from achord_bringup.robot import main; sys.exit(main(sys.argv))')
    return subprocess.run([sys.executable, '-c', code, '--nodes', nodes, '--ros-args',
                           '--params-file', str(params), '-r', '__ns:=/bringup_test'],
                          env=dict(os.environ), capture_output=True, text=True, timeout=60)


def test_a_bad_parameter_of_the_second_node_stops_the_bringup(tmp_path):
    # The bridge starts first and binds any free port (bind_port 0; it announces itself on
    # 127.0.0.1): a port picked here and closed could be taken before it bound it.
    done = _run(tmp_path, 'mm_bridge,data_reporter', f"""
/bringup_test/mm_bridge:
  ros__parameters:
    robot_id: spot9
    bind_host: 127.0.0.1
    bind_port: 0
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
