"""The one entry-point shape every ACHORD executable uses (Jazzy: init / spin / try_shutdown)."""

from __future__ import annotations

import sys
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from achord_data_reporter.param_spec import ParameterError
from achord_data_reporter.params import files_have_wildcards, reject_unknown


def run_node(make_node: Callable[[], Node], args: Sequence[str] | None = None,
             *, threads: int = 1) -> int:
    """
    Create a node, spin it until shutdown, and turn a bad parameter into exit code 2.

    Parameter-file entries the node did not declare are errors too (a typo must not pass).

    A node may set an integer `exit_code` attribute (a mission monitor that saw a failure);
    it becomes the process's exit code.
    """
    rclpy.init(args=args)
    node: Node | None = None
    try:
        node = make_node()
        reject_unknown(node, warn_only=files_have_wildcards(sys.argv if args is None else args))
        if threads > 1:
            executor = MultiThreadedExecutor(num_threads=threads)
            executor.add_node(node)
            executor.spin()
        else:
            rclpy.spin(node)
    except ParameterError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return int(getattr(node, 'exit_code', 0))
