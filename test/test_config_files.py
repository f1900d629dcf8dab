"""
The deployment files in config/ are accepted by the nodes they configure.

The example deployment is started for real, the base and both robots with every node of
theirs (one bring-up process each, as on robots), and must come up without an error, its
bridges must find each other, and every process must stop cleanly on SIGINT.
"""

import os
import pathlib
import subprocess
import time

from achord_common import qos
from achord_common.testing import interrupt_all, team_key
from achord_msgs.msg import LinkStatus
import rclpy
from rclpy.executors import SingleThreadedExecutor
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
ROBOT = ROOT / 'install' / 'achord_bringup' / 'lib' / 'achord_bringup' / 'robot'
EXAMPLE = ROOT / 'config' / 'example_deployment.yaml'


def _nodes_of(doc: dict, robot: str) -> list[str]:
    return [key.split('/')[2] for key in doc if key.startswith(f'/{robot}/')]


def test_every_config_file_is_a_parameter_file_by_full_node_name():
    for path in sorted((ROOT / 'config').glob('*.yaml')):
        doc = yaml.safe_load(path.read_text())
        assert isinstance(doc, dict) and doc, path
        if 'mission' in doc:
            continue  # a mission template: achord_sim/test/test_deployment.py expands it
        for key, block in doc.items():
            assert key.startswith('/') and 'ros__parameters' in block, f'{path.name}: {key}'


def test_example_deployment_starts_connects_and_stops_cleanly(tmp_path):
    doc = yaml.safe_load(EXAMPLE.read_text())
    robots = sorted({key.split('/')[1] for key in doc})
    assert robots == ['base', 'spot1', 'spot2']
    # The example's stores and key (~/.ros/achord/team.key) are replaced by the test's.
    key = team_key(tmp_path)
    stores = tmp_path / 'stores.yaml'
    stores.write_text(''.join(f'/{r}/data_reporter:\n  ros__parameters:\n'
                              f"    store_dir: '{tmp_path / r}'\n    key_file: '{key}'\n"
                              f"/{r}/mm_bridge:\n  ros__parameters:\n    key_file: '{key}'\n"
                              for r in robots))
    for block in doc.values():
        if 'key_file' in block['ros__parameters']:
            assert block['ros__parameters']['key_file'] == '~/.ros/achord/team.key'
    procs = {r: subprocess.Popen(
        [str(ROBOT), '--nodes', ','.join(_nodes_of(doc, r)), '--ros-args', '--params-file',
         str(EXAMPLE), '--params-file', str(stores), '-r', f'__ns:=/{r}'],
        env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        for r in robots}
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('config_probe', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        latest = {}
        node.create_subscription(LinkStatus, '/base/link_status',
                                 lambda m: latest.update({p.peer: p.connected for p in m.peers}),
                                 qos.STATUS)
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline and not (
                latest.get('spot1') and latest.get('spot2')):
            executor.spin_once(timeout_sec=0.1)
            assert all(p.poll() is None for p in procs.values()), _outputs(procs)
        assert latest.get('spot1') and latest.get('spot2'), (
            f'base link status {latest}\n' + _outputs(procs))
    finally:
        context.try_shutdown()
        codes = interrupt_all(procs, timeout_s=20)
    out = _outputs(procs)
    assert codes == {r: 0 for r in robots}, out
    assert 'Traceback' not in out and 'error:' not in out, out


def _outputs(procs: dict) -> str:
    text = []
    for robot, proc in procs.items():
        if proc.poll() is not None and proc.stdout and not proc.stdout.closed:
            text.append(f'--- {robot}\n{proc.stdout.read()}')
    return '\n'.join(text)
