"""Test helper: IRMs holding a robot's trail, teammates' intents and radios."""

from achord_comms_model.irm import Irm, IrmNodeType

NOW_NS = 1_000_000 * 10**9


def irm_of(origin, now_ns=NOW_NS):
    """Return an IRM writing as origin at a fixed clock."""
    return Irm(origin=origin, now_ns=lambda: now_ns)


def add_trail(irm, robot, points, *, kind='bc', start=0):
    """
    Write a chain of trail nodes `<robot>/<kind>/<n>` linked in order; return their ids.

    points: (x, snr_db) or (x, snr_db, 'junction'), all on y = 0.
    """
    ids = []
    node_type = IrmNodeType.BREADCRUMB if kind == 'bc' else IrmNodeType.COMMS_CHECKPOINT
    for n, point in enumerate(points, start):
        x, snr = point[0], point[1]
        label = point[2] if len(point) > 2 else ''
        node_id = f'{robot}/{kind}/{n}'
        irm.upsert_node(node_id, node_type, (x, 0.0, 0.0), snr_db=snr, label=label)
        if ids:
            irm.upsert_edge(ids[-1], node_id)
        ids.append(node_id)
    return ids


def merged(replica, *writers):
    """Merge every writer's whole IRM into the replica; return the replica."""
    for writer in writers:
        replica.merge(writer.delta_since(0))
    return replica
