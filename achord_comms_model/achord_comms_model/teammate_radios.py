"""
Teammates' dropped radios, learnt from the IRM, for this robot's comms model.

A robot's comms model hears of radios only on its own `mesh/nodes`, where its own NCDS
announces what it drops; radios a teammate dropped reach this robot only as DROPPED_RADIO IRM
records inside merged deltas. The irm_server announces those on `mesh/nodes` so the bottleneck
SNR counts teammates' relays too: once per radio, again when it moved, and as removed when its
record is tombstoned. It also remembers what it announced, so its own `mesh/nodes`
subscription can tell its echo from news and not rewrite the teammate's record with a new stamp.
"""

from __future__ import annotations

from collections import Counter
from typing import Iterable

from achord_comms_model.geometry import Position
from achord_comms_model.irm import Irm, IrmNodeType, NodeId, RADIO_NODE_PREFIX

# What was announced of one radio: its position, or None once announced as removed.
RadioState = Position | None


class TeammateRadios:
    """Decides which merged radio records go out on mesh/nodes (pure: no rclpy)."""

    def __init__(self, origin: str) -> None:
        self.origin = origin
        self.counters: Counter[str] = Counter()
        self._announced: dict[str, RadioState] = {}

    def changes(self, irm: Irm, node_ids: Iterable[NodeId]) -> list[tuple[str, RadioState]]:
        """
        Return (radio id, position or None = removed) to announce after records were merged.

        node_ids are the ids of the records just merged; only DROPPED_RADIO records written by
        another origin count (our own ones came from our mesh/nodes or drop claims already).
        """
        out: list[tuple[str, RadioState]] = []
        for node_id in dict.fromkeys(node_ids):
            record = irm.record(node_id)
            if record is None or record.type is not IrmNodeType.DROPPED_RADIO or \
                    record.origin == self.origin:
                continue
            if not node_id.startswith(RADIO_NODE_PREFIX) or \
                    len(node_id) == len(RADIO_NODE_PREFIX):
                self.counters['radio_records_without_prefix'] += 1
                continue
            radio = node_id[len(RADIO_NODE_PREFIX):]
            state: RadioState = None if record.deleted else record.position
            if state is None and radio not in self._announced:
                continue  # never announced: there is nothing to take back
            if radio in self._announced and self._announced[radio] == state:
                continue
            self._announced[radio] = state
            out.append((radio, state))
            self.counters['radios_removed' if state is None else 'radios_announced'] += 1
        return out

    def is_echo(self, radio: str, state: RadioState) -> bool:
        """Return whether a mesh/nodes message is what we announced ourselves (not news)."""
        return radio in self._announced and self._announced[radio] == state
