"""
One robot's ACHORD nodes in one process, from a deployment file.

    ros2 launch achord_bringup robot.launch.py robot_id:=spot1 deployment:=/path/to/file.yaml

Arguments: deployment, robot_id (spot1), nodes, executor, overrides
(`ros2 launch achord_bringup robot.launch.py --show-args`).
"""

from achord_bringup.launch_description import robot_launch_description


def generate_launch_description():
    """Return the robot bring-up (robot_id defaults to spot1)."""
    return robot_launch_description(default_robot_id='spot1')
