"""
Run all of one robot's ACHORD nodes in one process: one DDS participant per robot.

    ros2 run achord_bringup robot --nodes mm_bridge,data_reporter,comms_model \
        --ros-args --params-file config/example_deployment.yaml -r __ns:=/spot1

Every node reads its own block of the parameter file (`/spot1/data_reporter`, ...) and lives
in the robot's namespace; a bad parameter in any of them stops the whole bring-up (exit 2).
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from achord_bringup.node_registry import KNOWN_NODES, parse_list, resolve, UnknownNodeError
from achord_common.entrypoint import EXECUTORS, run_nodes
from rclpy.utilities import remove_ros_args

DEFAULT_NODES = 'mm_bridge,data_reporter'


def main(args: Sequence[str] | None = None) -> int:
    """Parse the node list, then run those nodes together."""
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(prog='robot', description=__doc__.split('\n\n')[0])
    parser.add_argument('--nodes', default=DEFAULT_NODES,
                        help=f"comma-separated: {', '.join(KNOWN_NODES)} or module:Class "
                             f'(default: {DEFAULT_NODES})')
    parser.add_argument('--executor', choices=EXECUTORS, default='multi',
                        help='how the nodes are spun (single: less CPU; default: multi)')
    options = parser.parse_args(remove_ros_args(argv)[1:])
    try:
        classes = [resolve(name) for name in parse_list(options.nodes)]
    except UnknownNodeError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    return run_nodes(classes, argv, executor_kind=options.executor)


if __name__ == '__main__':
    sys.exit(main())
