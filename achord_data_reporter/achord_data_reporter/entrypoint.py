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
    return run_nodes([make_node], args, threads=threads)


def run_nodes(makers: Sequence[Callable[[], Node]], args: Sequence[str] | None = None,
              *, threads: int | None = None) -> int:
    """
    Create several nodes in one process (one DDS participant) and spin them together.

    A robot's bring-up runs all of its nodes this way. Nodes are destroyed in reverse order
    of creation; the exit code is the largest `exit_code` any node set (0 by default).
    """
    rclpy.init(args=args)
    nodes: list[Node] = []
    warn_only = files_have_wildcards(sys.argv if args is None else args)
    try:
        for make in makers:
            nodes.append(make())
            reject_unknown(nodes[-1], warn_only=warn_only)
        workers = threads if threads is not None else len(nodes) + 1
        if len(nodes) == 1 and workers <= 1:
            rclpy.spin(nodes[0])
        else:
            executor = MultiThreadedExecutor(num_threads=max(2, workers))
            for node in nodes:
                executor.add_node(node)
            executor.spin()
    except ParameterError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as error:  # noqa: B902 - only after shutdown began
        # rclpy's executor can fail to take a message that was ready when SIGINT shut the
        # context down (seen once here, in a benchmark; ros/joint_state_publisher#117): that
        # is a shutdown, not a crash. While the context runs, errors propagate.
        if all(node.context.ok() for node in nodes):
            raise
        print(f'shutdown: ignored {type(error).__name__} from the executor: {error}',
              file=sys.stderr)
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    return max((int(getattr(node, 'exit_code', 0)) for node in nodes), default=0)
