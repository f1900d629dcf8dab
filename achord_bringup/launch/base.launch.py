"""
The base station's ACHORD nodes in one process, from a deployment file.

    ros2 launch achord_bringup base.launch.py deployment:=/path/to/file.yaml

Arguments: deployment, robot_id (base), nodes, executor, overrides
(`ros2 launch achord_bringup base.launch.py --show-args`).
"""

from achord_bringup.launch_description import robot_launch_description


def generate_launch_description():
    """Return the base bring-up (robot_id defaults to base)."""
    return robot_launch_description(default_robot_id='base')
