"""
A behaviour's own replica of the robot's IRM, fed by merging every `irm/delta` of the server.

The behaviours read the IRM on every decision; asking the server each time would put a service
round trip in every callback. Merging is idempotent and order-free, so the replica converges on
the server's graph whatever it missed or received twice; one `irm/get_graph` at start fills in
what went out before this node subscribed (beyond the KEY history depth). The replica's origin
is `<robot>/<role>-replica` and it never writes.
"""

from __future__ import annotations

from typing import Callable

from achord_common import qos
from achord_common.counters import Counters
from achord_comms_model import convert as irm_convert
from achord_comms_model.irm import Irm, IrmConfig
from achord_msgs.msg import IrmDelta as IrmDeltaMsg
from achord_msgs.srv import IrmGetGraph
from rclpy.node import Node
from rclpy.task import Future


class IrmReplica:
    """Subscribes `irm/delta` on a node and keeps `irm` up to date; calls on_change after."""

    def __init__(self, node: Node, *, origin: str, config: IrmConfig,
                 on_change: Callable[[], None]) -> None:
        self._node = node
        self._on_change = on_change
        self.irm = Irm(origin=origin, now_ns=lambda: node.get_clock().now().nanoseconds,
                       config=config)
        self.counters = Counters()
        self._bootstrapped = False
        self._pending: Future | None = None
        node.create_subscription(IrmDeltaMsg, 'irm/delta', self._on_delta, qos.KEY,
                                 qos_overriding_options=qos.overriding_options())
        self._get_graph = node.create_client(IrmGetGraph, 'irm/get_graph')

    def bootstrap(self) -> None:
        """Ask the server for its whole graph once, asynchronously (call from a timer)."""
        if self._bootstrapped or self._pending is not None:
            return
        if not self._get_graph.service_is_ready():
            return
        self._pending = self._get_graph.call_async(IrmGetGraph.Request(since_version=0))
        self._pending.add_done_callback(self._on_graph)

    def _on_graph(self, future: Future) -> None:
        self._pending = None
        response = future.result()
        if response is None:
            self.counters.inc('bootstrap_failed')
            return
        self._bootstrapped = True
        self.counters.inc('bootstraps')
        self._merge(response.delta)

    def _on_delta(self, msg: IrmDeltaMsg) -> None:
        self.counters.inc('deltas')
        self._merge(msg)

    def _merge(self, msg: IrmDeltaMsg) -> None:
        conversion = irm_convert.delta_from_msg(msg)
        self.counters.inc('records_unreadable', len(conversion.rejections))
        before = self.irm.version
        result = self.irm.merge(conversion.delta)
        self.counters.inc('records_applied', result.applied)
        for reason, count in result.rejected.items():
            self.counters.inc(f'records_rejected_{reason}', count)
        if self.irm.version != before:
            self._on_change()
