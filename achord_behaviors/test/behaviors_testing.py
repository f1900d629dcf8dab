"""Shared pieces of the behaviour tests: a small IRM corridor and a settable clock."""

import math

from achord_comms_model.irm import Irm, IrmConfig, IrmNodeType

CP = IrmNodeType.COMMS_CHECKPOINT
BC = IrmNodeType.BREADCRUMB
FRONTIER = IrmNodeType.FRONTIER


class Clock:
    """A settable clock for `now`, in seconds."""

    def __init__(self, t=1000.0):
        self.t = t

    def __call__(self):
        return self.t

    def ns(self):
        return int(self.t * 1e9)


def corridor(clock=None, *, with_base=True):
    """
    Return an IRM of a straight corridor along x, edges along it.

    base 0, near 30 (22 dB), mid 80 (30 dB), far 120 (25 dB), weak 125 (12 dB), then the
    breadcrumb bc/end at 140.
    """
    clock = clock or Clock()
    irm = Irm(origin='test', now_ns=clock.ns, config=IrmConfig(max_future_skew_s=1e8))
    chain = []
    if with_base:
        irm.upsert_node('base', IrmNodeType.BASE, (0.0, 0.0, 0.0))
        chain.append('base')
    for name, x, snr in (('near', 30.0, 22.0), ('mid', 80.0, 30.0), ('far', 120.0, 25.0),
                         ('weak', 125.0, 12.0)):
        irm.upsert_node(name, CP, (x, 0.0, 0.0), snr_db=snr)
        chain.append(name)
    irm.upsert_node('bc/end', BC, (140.0, 0.0, 0.0))
    chain.append('bc/end')
    for a, b in zip(chain, chain[1:]):
        irm.upsert_edge(a, b)
    return irm


def frontier(irm, node_id, position, *, attach=None, label=''):
    """Add a live frontier, joined to `attach` when given."""
    irm.upsert_node(node_id, FRONTIER, position, label=label)
    if attach is not None:
        irm.upsert_edge(node_id, attach)


NAN = math.nan
