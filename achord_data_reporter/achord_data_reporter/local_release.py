"""
Local delivery paced by the local subscribers' acknowledgements (pure; no rclpy).

A received message is acknowledged end to end once it is committed, so the base must not
lose it afterwards to its own local subscribers. Each republisher has a bounded history
(keep last N), and a DDS writer with a full keep-last history drops its oldest sample even if
a slow reader has not acknowledged it yet. So per republisher at most `max_unacked`
deliveries are out unacknowledged (N, the history depth): the rest wait here, pending in the
reporter's store (published after a restart if the process dies first). Each tick, an
outlet whose published samples every matched reliable subscriber has acknowledged (rclpy
`Publisher.wait_for_all_acked` with a zero timeout) publishes the next ones. A delivery is
confirmed (its pending row cleared) as soon as it is published, as before: waiting for the
acknowledgement too would republish, after a kill -9, what the subscriber already got.
Work per tick is proportional to the outlets with something waiting or unacknowledged, not
to the number of topics.
"""

from __future__ import annotations

from collections import deque
from typing import Callable, Generic, Hashable, TypeVar

from achord_data_reporter.records import Delivery

K = TypeVar('K', bound=Hashable)


class _Outlet:
    __slots__ = ('waiting', 'unacked', 'unacked_bytes', 'window')

    def __init__(self, window: int) -> None:
        self.waiting: deque[Delivery] = deque()
        self.unacked: list[Delivery] = []
        self.unacked_bytes = 0
        self.window = window


class LocalRelease(Generic[K]):
    """Deliveries per republisher: waiting, and published but not yet acknowledged."""

    def __init__(self, max_unacked: int) -> None:
        if max_unacked < 1:
            raise ValueError(f'max_unacked = {max_unacked} must be >= 1')
        self.max_unacked = max_unacked
        self._outlets: dict[K, _Outlet] = {}
        self._active: dict[K, None] = {}
        self.waiting = 0
        self.unacked = 0
        self.peak_waiting = 0
        self.peak_unacked = 0
        # Payload bytes waiting or out unacknowledged: what this holds in RAM.
        self.bytes = 0
        self.peak_bytes = 0

    def _outlet(self, key: K) -> _Outlet:
        outlet = self._outlets.get(key)
        if outlet is None:
            outlet = self._outlets[key] = _Outlet(self.max_unacked)
        return outlet

    def set_window(self, key: K, history_depth: int) -> None:
        """
        Bound one republisher's unacknowledged deliveries by its own keep-last history.

        A topic may keep fewer samples than `max_unacked` (an explicit qos.depth): more out
        unacknowledged would let its writer drop one a subscriber has not read.
        """
        self._outlet(key).window = max(1, min(self.max_unacked, history_depth))

    def add(self, key: K, delivery: Delivery) -> None:
        """Queue a delivery for the republisher `key` (published by the next `pump`)."""
        outlet = self._outlet(key)
        outlet.waiting.append(delivery)
        self._active[key] = None
        self.waiting += 1
        self.peak_waiting = max(self.peak_waiting, self.waiting)
        self.bytes += len(delivery.payload)
        self.peak_bytes = max(self.peak_bytes, self.bytes)

    def pump(self, publish: Callable[[K, Delivery], bool],
             all_acked: Callable[[K], bool]) -> list[Delivery]:
        """
        Publish what the acknowledgements allow; return the deliveries published (done).

        `publish` returns False when a delivery cannot be published at all (no republisher
        for its type): it counts as done too, and is not retried.
        """
        confirmed: list[Delivery] = []
        for key in list(self._active):
            outlet = self._outlets[key]
            if outlet.unacked and all_acked(key):
                self.unacked -= len(outlet.unacked)
                self.bytes -= outlet.unacked_bytes
                outlet.unacked = []
                outlet.unacked_bytes = 0
            while outlet.waiting and len(outlet.unacked) < outlet.window:
                delivery = outlet.waiting.popleft()
                self.waiting -= 1
                confirmed.append(delivery)
                if publish(key, delivery):
                    outlet.unacked.append(delivery)
                    outlet.unacked_bytes += len(delivery.payload)
                    self.unacked += 1
                    self.peak_unacked = max(self.peak_unacked, self.unacked)
                else:
                    self.bytes -= len(delivery.payload)
            if not outlet.waiting and not outlet.unacked:
                del self._active[key]
        return confirmed

    def __len__(self) -> int:
        """Return the deliveries waiting or out unacknowledged."""
        return self.waiting + self.unacked
