"""
The launch description behind launch/robot.launch.py and launch/base.launch.py.

    CONFIG=$(ros2 pkg prefix achord_bringup)/share/achord_bringup/config
    ros2 launch achord_bringup robot.launch.py robot_id:=spot1 \
        deployment:=$CONFIG/example_deployment.yaml

is the same process as

    ros2 run achord_bringup robot --nodes <the nodes the deployment has for /spot1/> \
        --ros-args --params-file <deployment> -r __ns:=/spot1

one bring-up process for the robot (one DDS participant), so everything the bring-up does
(exit 2 on a bad parameter, the executor choice) holds under launch too. Needs the `launch`
and `launch_ros` packages (ROS 2 from apt; the PyPI wheels have neither): import this module
only from a launch file.
"""

from __future__ import annotations

import os

from achord_bringup.node_registry import deployment_nodes
from achord_common.entrypoint import EXECUTORS
from ament_index_python.packages import get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
import yaml

PACKAGE = 'achord_bringup'


def example_deployment() -> str:
    """Return the installed example deployment (share/achord_bringup/config/)."""
    return os.path.join(get_package_share_directory(PACKAGE), 'config',
                        'example_deployment.yaml')


def robot_launch_description(*, default_robot_id: str) -> LaunchDescription:
    """Return the description of one robot's (or the base's) bring-up."""
    return LaunchDescription([
        DeclareLaunchArgument(
            'deployment', default_value=example_deployment(),
            description='Deployment parameter file (node_name: ros__parameters: blocks)'),
        DeclareLaunchArgument(
            'robot_id', default_value=default_robot_id,
            description='Robot id: the namespace, and the /<robot_id>/ blocks of the file'),
        DeclareLaunchArgument(
            'nodes', default_value='',
            description='Comma-separated nodes to run (short names or module:Class); empty: '
                        'every known node the deployment has a block for under /<robot_id>/'),
        DeclareLaunchArgument(
            'executor', default_value='multi', choices=list(EXECUTORS),
            description='How the nodes are spun (see `robot --help`)'),
        DeclareLaunchArgument(
            'overrides', default_value='',
            description='Optional second parameter file applied over the deployment'),
        OpaqueFunction(function=_bringup),
    ])


def _bringup(context: LaunchContext) -> list:
    deployment = LaunchConfiguration('deployment').perform(context)
    robot_id = LaunchConfiguration('robot_id').perform(context)
    nodes = LaunchConfiguration('nodes').perform(context)
    overrides = LaunchConfiguration('overrides').perform(context)
    actions: list = []
    if not nodes:
        with open(deployment, encoding='utf-8') as stream:
            doc = yaml.safe_load(stream) or {}
        known, other = deployment_nodes(doc, robot_id)
        nodes = ','.join(known)
        if other:
            actions.append(LogInfo(msg=f"{deployment}: not started (no short name; pass "
                                       f"nodes:=... with module:Class): {', '.join(other)}"))
    params = [deployment] + ([overrides] if overrides else [])
    actions.append(Node(
        package=PACKAGE, executable='robot', namespace=robot_id, output='screen',
        arguments=['--nodes', nodes, '--executor',
                   LaunchConfiguration('executor').perform(context)],
        parameters=params))
    return actions
