"""
Whether a data_reporter is matched with its transport (an mm_bridge) on the transport topics.

A reporter without a bridge queues forever and says nothing else is wrong, so /diagnostics
names what is unmatched: a sender needs outbox (Envelopes out) and ack_in (Acks back);
any reporter with nothing matched at all has no bridge.
"""

from __future__ import annotations

from typing import Mapping

SENDER_TOPICS = ('achord/outbox', 'achord/ack_in')


def missing_transport(counts: Mapping[str, int], *, sending: bool) -> list[str]:
    """Return the transport topics that lack the bridge's endpoint, given matched counts."""
    if not any(counts.values()):
        return list(counts)
    if sending:
        return [name for name in SENDER_TOPICS if not counts.get(name)]
    return []
