"""The one entry-point shape every ACHORD executable uses (Jazzy: init / spin / try_shutdown)."""

from __future__ import annotations

import os
import sys
import traceback
from typing import Callable, MutableMapping, Sequence

import rclpy
from rclpy.event_handler import EventHandler
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.executors import (Executor, ExternalShutdownException, MultiThreadedExecutor,
                             SingleThreadedExecutor)
from rclpy.node import Node

from achord_common.param_spec import ParameterError
from achord_common.params import files_have_wildcards, reject_unknown


def run_node(make_node: Callable[[], Node], args: Sequence[str] | None = None,
             *, threads: int = 1) -> int:
    """
    Create a node, spin it until shutdown, and turn a bad parameter into exit code 2.

    So is a command line rcl cannot parse (a malformed `-p` rule, a missing params file).

    Parameter-file entries the node did not declare are errors too (a typo must not pass).

    A node whose constructor fails otherwise (a core refusing a value, a port in use) is one
    `error:` line naming it and exit code 1; the traceback follows only with ACHORD_DEBUG=1.

    A node may set an integer `exit_code` attribute (a mission monitor that saw a failure);
    it becomes the process's exit code.
    """
    return run_nodes([make_node], args, threads=threads)


DISCOVERY_RANGE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'


def confine_discovery(environ: MutableMapping[str, str]) -> str | None:
    """
    Keep DDS discovery on this host unless the deployment chose otherwise; return a warning.

    DDS stays inside the robot: the radio carries only the MM bridge's authenticated UDP.
    rcl reads ROS_AUTOMATIC_DISCOVERY_RANGE when rclpy.init runs, so this must run before
    it; an unset (or empty) range becomes LOCALHOST. A range the deployment set is kept,
    with a warning when it lets discovery leave the host (SUBNET, SYSTEM_DEFAULT, or static
    peers).
    """
    value = environ.get(DISCOVERY_RANGE, '').strip()
    if not value:
        environ[DISCOVERY_RANGE] = value = 'LOCALHOST'
    problems = []
    if value.upper() not in ('LOCALHOST', 'OFF'):
        problems.append(f'{DISCOVERY_RANGE}={value}')
    if environ.get('ROS_STATIC_PEERS', '').strip():
        problems.append(f"ROS_STATIC_PEERS={environ['ROS_STATIC_PEERS']}")
    if not problems:
        return None
    return (f"{' and '.join(problems)}: DDS discovery may leave this robot (only the MM "
            f'bridge should cross the radio); unset it or set {DISCOVERY_RANGE}=LOCALHOST')


EXECUTORS = ('multi', 'single')
"""How a bring-up spins its nodes: rclpy's MultiThreadedExecutor or SingleThreadedExecutor.
Jazzy's experimental EventsExecutor would cost less CPU but refuses guard conditions
("Guard conditions not supported"), which rclpy's own nodes use, so it is not offered."""


def drop_default_event_handlers(node: Node) -> int:
    """
    Remove rclpy's default QoS-event handlers from a node's endpoints; return how many.

    rclpy gives every publisher and subscription two event handlers (incompatible QoS and
    incompatible type) that only log a warning, and rebuilds the wait set with all of them on
    every executor wake-up. A robot's bring-up holds about a hundred endpoints: profiled in
    the simulated mission, those handlers took about a third of each robot process's CPU
    (`py-spy record`, EventHandler.add_to_wait_set and its context managers). The suite's
    endpoints share one set of profiles (achord_common.qos), and the Data Reporter
    reports bridge matches in /diagnostics, so the warnings are not worth that CPU. Handlers
    a node registered itself keep working.
    """
    dropped = 0
    for endpoint in list(node.publishers) + list(node.subscriptions):
        handlers = getattr(endpoint, 'event_handlers', None)
        if not isinstance(handlers, list):
            continue
        for handler in list(handlers):
            name = getattr(getattr(handler, 'callback', None), '__name__', '')
            if isinstance(handler, EventHandler) and name.startswith('_default_'):
                # The endpoint's list too: destroying it later removes what it still lists.
                handlers.remove(handler)
                node.remove_waitable(handler)
                handler.destroy()
                dropped += 1
    return dropped


def check_message_limits(nodes: Sequence[Node]) -> None:
    """
    Refuse a bring-up whose Data Reporter accepts messages its MM bridge would refuse.

    Nodes say what they take with integer attributes: `sends_up_to_bytes` (a reporter's
    `max_message_bytes`: the largest message it queues) and `carries_up_to_bytes` (a bridge's:
    the largest it carries). One limit holds for the whole path only if every sender's is at
    most every carrier's; otherwise a message between them would be queued and then refused
    by the bridge on every resend, blocking its stream for good.
    """
    senders = [(n, int(n.sends_up_to_bytes)) for n in nodes
               if isinstance(getattr(n, 'sends_up_to_bytes', None), int)]
    carriers = [(n, int(n.carries_up_to_bytes)) for n in nodes
                if isinstance(getattr(n, 'carries_up_to_bytes', None), int)]
    for sender, sends in senders:
        for carrier, carries in carriers:
            if sends > carries:
                raise ParameterError(
                    f"parameter 'max_message_bytes' = {sends} of "
                    f'{sender.get_fully_qualified_name()} exceeds max_message_bytes = '
                    f'{carries} of {carrier.get_fully_qualified_name()}: messages between '
                    'the two would be refused by the bridge; give both the same value')


DEBUG = 'ACHORD_DEBUG'


class StartUpError(Exception):
    """A node's constructor failed with something other than a ParameterError."""


def _make(make: Callable[[], Node]) -> Node:
    try:
        return make()
    except ParameterError:
        raise
    except Exception as error:  # noqa: B902 - any start-up failure is one error line
        if not rclpy.ok():
            # SIGINT shut the context down while this node was being made (a robot stopped
            # during its start-up): rcl refuses the node; that is a shutdown, not a failure.
            raise ExternalShutdownException() from error
        name = getattr(make, '__qualname__', None) or repr(make)
        raise StartUpError(f'{name} did not start: {type(error).__name__}: {error}') from error


def _executor(kind: str, workers: int) -> Executor:
    if kind == 'single':
        return SingleThreadedExecutor()
    if kind != 'multi':
        raise ParameterError(f"executor '{kind}' is not one of {', '.join(EXECUTORS)}")
    return MultiThreadedExecutor(num_threads=max(2, workers))


def run_nodes(makers: Sequence[Callable[[], Node]], args: Sequence[str] | None = None,
              *, threads: int | None = None, executor_kind: str = 'multi') -> int:
    """
    Create several nodes in one process (one DDS participant) and spin them together.

    A robot's bring-up runs all of its nodes this way. Nodes are destroyed in reverse order
    of creation; the exit code is the largest `exit_code` any node set (0 by default).
    DDS discovery is confined to the host first (`confine_discovery`).
    """
    warning = confine_discovery(os.environ)
    if warning:
        print(f'warning: {warning}', file=sys.stderr)
    try:
        rclpy.init(args=args)
    except _rclpy.RCLError as error:  # a malformed -p rule or --params-file: rcl names it
        print(f'error: {error}', file=sys.stderr)
        return 2
    nodes: list[Node] = []
    warn_only = files_have_wildcards(sys.argv if args is None else args)
    try:
        for make in makers:
            nodes.append(_make(make))
            reject_unknown(nodes[-1], warn_only=warn_only)
            drop_default_event_handlers(nodes[-1])
        check_message_limits(nodes)
        workers = threads if threads is not None else len(nodes) + 1
        if len(nodes) == 1 and workers <= 1 and executor_kind == 'multi':
            rclpy.spin(nodes[0])
        else:
            executor = _executor(executor_kind, workers)
            for node in nodes:
                executor.add_node(node)
            executor.spin()
    except ParameterError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    except StartUpError as error:
        debug = os.environ.get(DEBUG, '').strip() not in ('', '0')
        if debug and error.__cause__ is not None:
            traceback.print_exception(error.__cause__, file=sys.stderr)
        print(f'error: {error}' + ('' if debug else f' ({DEBUG}=1 shows the traceback)'),
              file=sys.stderr)
        return 1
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
