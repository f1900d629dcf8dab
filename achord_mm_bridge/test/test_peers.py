"""The peer table: static peers, announcements, collisions and bad entries."""

from achord_mm_bridge.peers import Change, Peer, PeerError, PeerTable, sender_id_of
import pytest


def _table(**kw):
    args = dict(default_rate_bytes_per_s=1000.0, accept_announced=True)
    args.update(kw)
    return PeerTable('spot1', [Peer('base', '10.0.0.1', 7400, 5e5)], **args)


def test_static_peer_is_known_by_name_and_wire_id():
    table = _table()
    assert table.get('base').port == 7400
    assert table.robot_of(sender_id_of('base')) == 'base'
    assert table.robot_of(sender_id_of('spot1')) is None
    assert table.robot_of(12345) is None


def test_announcements_add_and_move_peers():
    table = _table()
    assert table.announce('spot2', '10.0.0.3', 7401) is Change.ADDED
    assert table.get('spot2').rate_bytes_per_s == 1000.0 and not table.get('spot2').static
    assert table.announce('base', '10.0.0.9', 7400) is Change.MOVED
    assert table.get('base').host == '10.0.0.9' and table.get('base').rate_bytes_per_s == 5e5
    assert table.announce('base', '10.0.0.9', 7400) is Change.NONE
    assert table.announce('spot1', 'x', 1) is Change.NONE
    assert table.announce('spot3', 'x', 0) is Change.IGNORED


def test_unknown_announcements_ignored_when_closed():
    assert _table(accept_announced=False).announce('spot2', 'h', 1) is Change.IGNORED


def test_bad_entries_are_refused_with_the_reason():
    table = _table()
    with pytest.raises(PeerError, match='out of range'):
        table.add(Peer('x', 'h', 70000, 1.0))
    with pytest.raises(PeerError, match='own id'):
        table.add(Peer('spot1', 'h', 1, 1.0))
    with pytest.raises(PeerError, match='empty host'):
        table.add(Peer('y', '', 1, 1.0))


def test_a_new_budget_replaces_the_peer_and_an_unknown_or_equal_one_changes_nothing():
    table = PeerTable('alpha', [Peer('bravo', '10.0.0.2', 47400, 1000.0)],
                      default_rate_bytes_per_s=500.0, accept_announced=True)
    updated = table.set_rate('bravo', 2000.0)
    assert updated == Peer('bravo', '10.0.0.2', 47400, 2000.0)
    assert table.get('bravo') == updated
    assert table.set_rate('bravo', 2000.0) is None
    assert table.set_rate('charlie', 2000.0) is None
