"""A store whose commits fail (SQLite's own 'database or disk is full') bounds unsaved data."""

from achord_data_reporter.records import EnvelopeData
from achord_data_reporter.store import StoreError
import pytest
from reporter_harness import FakeClock, Pair

TOPICS = [{'name': 'artifacts', 'type': 'std_msgs/msg/String', 'data_class': 'mission-critical',
           'destinations': ['base'], 'codec': 'none'}]
BOUND = 65536


def _fill(store):
    """Let the file grow no further: the next commit that needs a page fails as on a full disk."""
    pages = store._db.execute('PRAGMA page_count').fetchone()[0]
    store._db.execute(f'PRAGMA max_page_count = {pages}')


def _tick_failing(reporter, now):
    with pytest.raises(StoreError, match='full'):
        reporter.tick(now)


def test_a_full_disk_refuses_and_counts_beyond_the_bound_and_recovers(tmp_path):
    clock = FakeClock()
    pair = Pair(clock, paths=(str(tmp_path / 's.sqlite3'), str(tmp_path / 'r.sqlite3')),
                topics=TOPICS, max_unsaved_bytes=BOUND)
    sender = pair.sender
    _fill(sender.store)
    for i in range(200):  # 200 kB offered, three times the bound
        sender.on_local('artifacts', b'%05d' % i + bytes(995), None, clock())
        if i % 10 == 9:
            _tick_failing(sender, clock.advance(0.01))
    assert sender.store.failing and 'full' in sender.store.failing
    accepted, refused = sender.counters['local_messages'], sender.counters['refused_unsaved_local']
    assert accepted + refused == 200 and refused > 100
    assert sender.store.staged_bytes <= BOUND
    assert sender.buffer_status(clock()).total_messages == accepted
    sender.store._db.execute('PRAGMA max_page_count = 1073741823')  # space comes back
    pair.run(3.0)
    assert not sender.store.failing and sender.store.staged_bytes == 0
    for i in range(200, 210):
        sender.on_local('artifacts', b'%05d' % i + bytes(995), None, clock())
    pair.run(3.0)
    assert sender.counters['refused_unsaved_local'] == refused  # nothing refused any more
    got = sorted(int(d.payload[:5]) for d in pair.delivered)
    assert len(got) == accepted + 10 and got[-10:] == list(range(200, 210))


def test_envelopes_over_the_bound_are_left_unacknowledged_and_resent(tmp_path):
    clock = FakeClock()
    pair = Pair(clock, paths=('', str(tmp_path / 'r.sqlite3')), topics=TOPICS,
                max_unsaved_bytes=BOUND)
    receiver = pair.receiver
    envelopes = [EnvelopeData('spot1', 'base', 'artifacts', 'std_msgs/msg/String', 2, seq, 0,
                              1000, b'%05d' % seq + bytes(995), 1.0, 77, 1)
                 for seq in range(1, 151)]
    _fill(receiver.store)
    for env in envelopes:  # a source's first send, into a receiver that cannot commit
        receiver.on_envelope(env, clock())
    refused = receiver.counters['refused_unsaved_envelopes']
    assert refused == 150 - BOUND // 1000 and receiver.store.staged_bytes <= BOUND
    _tick_failing(receiver, clock.advance(0.01))
    receiver.store._db.execute('PRAGMA max_page_count = 1073741823')
    out = receiver.tick(clock.advance(0.1))
    acked = out.acks[-1]
    assert acked.cumulative == 150 - refused  # only what was taken is acknowledged
    delivered = list(out.deliveries)
    for _ in range(3):  # the source resends what was not acknowledged, a tick's worth at most
        for env in envelopes:
            receiver.on_envelope(env, clock())
        delivered += receiver.tick(clock.advance(0.1)).deliveries
    assert sorted(int(d.payload[:5]) for d in delivered) == list(range(1, 151))  # once each


def test_messages_above_the_bound_cross_while_the_store_commits(tmp_path):
    """
    Messages above the bound cross while the store commits (the bound is for a full disk).

    A message larger than max_unsaved_bytes (a 20 MB map under the 16 MiB default, issue 15)
    is taken, and a burst that passes the bound within one tick is committed early, not
    refused. Such a message was refused at intake on every try (counted, never sent), or, at
    a receiver, never acknowledged and resent forever.
    """
    clock = FakeClock()
    pair = Pair(clock, paths=(str(tmp_path / 's.sqlite3'), str(tmp_path / 'r.sqlite3')),
                topics=TOPICS, max_unsaved_bytes=BOUND)
    sender, receiver = pair.sender, pair.receiver
    big = [bytes([i]) * (3 * BOUND + i) for i in range(4)]
    assert sender.on_local('artifacts', big[0], None, clock())  # alone, three times the bound
    pair.run(2.0)
    for payload in big[1:]:  # three within one tick: 9 x the bound staged at once
        assert sender.on_local('artifacts', payload, None, clock())
    pair.run(5.0)
    for reporter in (sender, receiver):
        assert reporter.counters['refused_unsaved_local'] == 0
        assert reporter.counters['refused_unsaved_envelopes'] == 0
        assert not reporter.store.failing
    assert sender.counters['early_commits'] == 2  # the 2nd and 3rd of the burst
    assert receiver.counters['early_commits'] >= 1  # the burst reached it within a tick
    assert sorted(d.payload for d in pair.delivered) == big  # intact, once each
    assert sender.buffer_status(clock()).total_messages == 0  # all acknowledged
