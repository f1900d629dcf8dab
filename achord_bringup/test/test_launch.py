"""
The installed launch files and configs are found by name under share/.

Where `launch_ros` is importable (ROS 2 from apt), robot.launch.py also starts the deployment's
nodes in one process, for real.
"""

import filecmp
import os
import pathlib
import subprocess
import sys
import time

from achord_bringup.node_registry import deployment_nodes
from achord_common.testing import interrupt_all
from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
import pytest
import yaml

SOURCE = pathlib.Path(__file__).resolve().parents[1]
try:
    SHARE = pathlib.Path(get_package_share_directory('achord_bringup'))
except PackageNotFoundError:  # pragma: no cover - only when the workspace is not built
    SHARE = None
needs_install = pytest.mark.skipif(SHARE is None, reason='achord_bringup is not installed '
                                   '(colcon build, then source install/setup.bash)')
try:
    import launch_ros  # noqa: F401
    LAUNCH_ROS = None
except ImportError as error:
    LAUNCH_ROS = f'launch_ros is not importable ({error}): the PyPI wheels have no launch'


@needs_install
def test_every_config_and_launch_file_is_installed_under_share():
    sources = sorted(p.relative_to(SOURCE) for p in (SOURCE / 'config').rglob('*')
                     if p.is_file()) + sorted(p.relative_to(SOURCE) for p in
                                              (SOURCE / 'launch').glob('*.launch.py'))
    assert pathlib.Path('config/example_deployment.yaml') in sources
    assert pathlib.Path('config/worlds/compact.yaml') in sources
    assert {pathlib.Path('launch/robot.launch.py'), pathlib.Path('launch/base.launch.py')} \
        <= set(sources)
    for relative in sources:
        installed = SHARE / relative
        assert installed.is_file(), f'{relative} is not installed under {SHARE}'
        assert filecmp.cmp(SOURCE / relative, installed, shallow=False), \
            f'{installed} differs from its source {relative}: rebuild (colcon build)'


def test_the_workspace_config_folder_is_the_package_one():
    workspace_config = SOURCE.parent / 'config'
    assert workspace_config.resolve() == (SOURCE / 'config').resolve()


def test_the_default_node_set_is_what_the_deployment_has_for_the_robot():
    doc = yaml.safe_load((SOURCE / 'config' / 'example_deployment.yaml').read_text())
    assert deployment_nodes(doc, 'base') == (
        ['mm_bridge', 'data_reporter', 'comms_model', 'irm_server'], [])
    known, other = deployment_nodes(doc, 'spot1')
    assert sorted(known) == sorted(['mm_bridge', 'data_reporter', 'comms_model', 'irm_server',
                                    'return_to_comms', 'ncds_driver', 'explorer',
                                    'goal_arbiter'])
    assert other == []
    with pytest.raises(ValueError, match="no block for robot 'spot9'.*base, spot1, spot2"):
        deployment_nodes(doc, 'spot9')


def test_nodes_without_a_short_name_are_reported_not_started():
    doc = {'/spot1/mm_bridge': {}, '/spot1/traffic_generator': {}, '/spot2/explorer': {},
           '/**': {}}
    assert deployment_nodes(doc, 'spot1') == (['mm_bridge'], ['traffic_generator'])


_LAUNCH = """
import sys
from launch import LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
service = LaunchService()
service.include_launch_description(IncludeLaunchDescription(
    PythonLaunchDescriptionSource(sys.argv[1]),
    launch_arguments=[tuple(a.split(':=', 1)) for a in sys.argv[2:]]))
sys.exit(service.run())
"""


@needs_install
@pytest.mark.skipif(LAUNCH_ROS is not None, reason=LAUNCH_ROS or '')
def test_robot_launch_file_starts_the_deployments_nodes_in_one_process(tmp_path):
    import rclpy
    robot = f'launch_test_{os.getpid()}'
    key = tmp_path / 'key'  # without a team key both nodes refuse to start (key_file)
    key.write_text('5a' * 32)
    deployment = tmp_path / 'deployment.yaml'
    # The bridge binds any free port (bind_port 0; it announces itself on 127.0.0.1): a port
    # picked here and closed could be taken before the launched process bound it.
    deployment.write_text(f"""
/{robot}/mm_bridge:
  ros__parameters:
    robot_id: {robot}
    bind_host: 127.0.0.1
    bind_port: 0
    key_file: '{key}'
/{robot}/data_reporter:
  ros__parameters:
    robot_id: {robot}
    store_dir: '{tmp_path / 'store'}'
    key_file: '{key}'
""")
    proc = subprocess.Popen(
        [sys.executable, '-c', _LAUNCH, str(SHARE / 'launch' / 'robot.launch.py'),
         f'deployment:={deployment}', f'robot_id:={robot}', 'executor:=single'],
        env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    found: set = set()
    try:
        probe = rclpy.create_node('launch_probe', context=context)
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline and found != {'mm_bridge', 'data_reporter'}:
            assert proc.poll() is None, proc.communicate()[0]
            found = {n for n, ns in probe.get_node_names_and_namespaces() if ns == f'/{robot}'}
            time.sleep(0.2)
    finally:
        context.try_shutdown()
        codes = interrupt_all({'launch': proc}, timeout_s=20)
    out = proc.communicate()[0]
    assert found == {'mm_bridge', 'data_reporter'}, out
    assert codes == {'launch': 0}, out
    assert 'Traceback' not in out and 'error:' not in out, out
    assert '[robot-1]: process started' in out and '[robot-2]' not in out, out  # one process
