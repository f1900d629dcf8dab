"""
Which node classes a bring-up can start, by short name or as `module:Class`.

Classes are imported only when asked for, so a robot without a dispenser never imports the
NCDS driver, and a bring-up can run any rclpy node class (a simulator's, a user's own).
"""

from __future__ import annotations

import importlib
from typing import Any, Mapping

from rclpy.node import Node

KNOWN_NODES = {
    'mm_bridge': 'achord_mm_bridge.node:BridgeNode',
    'data_reporter': 'achord_data_reporter.node:DataReporterNode',
    'comms_model': 'achord_comms_model.comms_model_node:CommsModelNode',
    'irm_server': 'achord_comms_model.irm_server_node:IrmServerNode',
    'return_to_comms': 'achord_behaviors.node:ReturnToCommsNode',
    'goal_arbiter': 'achord_behaviors.goal_arbiter_node:GoalArbiterNode',
    'explorer': 'achord_behaviors.explorer_node:ExplorerNode',
    'ncds_driver': 'achord_ncds.node:NcdsDriverNode',
}


class UnknownNodeError(ValueError):
    """A requested node is neither a known short name nor an importable `module:Class`."""


def resolve(name: str) -> Any:
    """Return the node class for a short name or a `module:Class` path."""
    path = KNOWN_NODES.get(name, name)
    module_name, sep, class_name = path.partition(':')
    if not sep or not module_name or not class_name:
        raise UnknownNodeError(
            f"unknown node '{name}': use one of {', '.join(KNOWN_NODES)} or module:Class")
    try:
        module = importlib.import_module(module_name)
    except (ImportError, TypeError) as error:  # TypeError: a relative name such as '.x'
        raise UnknownNodeError(f"node '{name}': cannot import {module_name}: {error}") from None
    try:
        cls = getattr(module, class_name)
    except AttributeError:
        raise UnknownNodeError(f"node '{name}': {module_name} has no {class_name}") from None
    if not (isinstance(cls, type) and issubclass(cls, Node)):
        raise UnknownNodeError(f"node '{name}': {module_name}.{class_name} is not an rclpy "
                               'Node class')
    return cls


def parse_list(text: str) -> list[str]:
    """Split a comma-separated node list, refusing empty and repeated entries."""
    names = [part.strip() for part in text.split(',')]
    if not names or any(not n for n in names):
        raise UnknownNodeError(f"node list '{text}' has an empty entry")
    if len(set(names)) != len(names):
        raise UnknownNodeError(f"node list '{text}' names a node twice")
    return names


def deployment_nodes(doc: Mapping[str, Any], robot_id: str) -> tuple[list[str], list[str]]:
    """
    Return (known, other): the nodes a deployment file has a block for in /robot_id/.

    `known` are short names of KNOWN_NODES, in the file's order: what a bring-up of that robot
    starts when not told otherwise (the launch files' default). `other` are the remaining
    node names of that namespace (a simulator's traffic generator, a user's own node), which
    a bring-up can start only by `module:Class`. ValueError when the robot has no block.
    """
    prefix = f'/{robot_id}/'
    names = [key[len(prefix):] for key in doc if isinstance(key, str) and key.startswith(prefix)]
    names = [n for n in names if n and '/' not in n]
    if not names:
        blocks = sorted({k.split('/')[1] for k in doc if isinstance(k, str) and k.count('/') == 2})
        raise ValueError(f"no block for robot '{robot_id}' (/{robot_id}/<node>:) in the "
                         f"deployment; it has: {', '.join(blocks) or 'none'}")
    return [n for n in names if n in KNOWN_NODES], [n for n in names if n not in KNOWN_NODES]
