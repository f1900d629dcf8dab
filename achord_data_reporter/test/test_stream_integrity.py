"""
Nobody without the team key can forge, alter or reset a stream (reporter cores, no rclpy).

The attacks of issue 12 against two keyed reporters: a forged Envelope with a new epoch,
one with the real epoch and floor 10^9, forged Acks; then what an attacker can do with
authentic messages it recorded (replays), and the acceptance rules for epochs and floors.
"""

from dataclasses import replace

from achord_common.team_key import TeamKeys
from achord_data_reporter.envelope_auth import EndToEndAuth
from achord_data_reporter.records import AckData, EnvelopeData
from hypothesis import given, HealthCheck, settings, strategies as st
from reporter_harness import FakeClock, Pair

KEY, OTHER, NEXT = b'k' * 32, b'x' * 32, b'n' * 32
KEYED = (TeamKeys(KEY), TeamKeys(KEY))


def _publish(pair, topic, n, start=0):
    for i in range(start, start + n):
        pair.sender.on_local(topic, f'{topic}-{i}'.encode(), None, pair.clock())


def _forged(epoch, seq, floor, *, key=None, topic='map', payload=b'\x00\x01\x00\x00bogus'):
    env = EnvelopeData('spot1', 'base', topic, 'std_msgs/msg/String', 1, seq, 0,
                       len(payload), payload, 0.0, epoch, floor)
    if key is None:
        return env
    return replace(env, auth=EndToEndAuth(TeamKeys(key)).sign_envelope(env))


def _assert_exact(pair, topic, n):
    got = [d.payload for d in pair.delivered if d.topic == topic]
    assert got == [f'{topic}-{i}'.encode() for i in range(n)], got[:5]


def test_a_forged_envelope_with_a_new_epoch_changes_nothing(clock):
    pair = Pair(clock, keys=KEYED)
    _publish(pair, 'map', 20)
    pair.run(0.5)
    real_epoch = pair.sender.epoch
    for epoch in (real_epoch + 1, 2**64 - 1):
        for key in (None, OTHER):  # unsigned, and signed with some other key
            pair.receiver.on_envelope(_forged(epoch, 1, 1, key=key), clock())
    _publish(pair, 'map', 20, start=20)
    pair.run(2.0)
    _assert_exact(pair, 'map', 40)
    r = pair.receiver.counters
    assert (r['envelopes_unauthenticated'], r['envelopes_bad_auth']) == (2, 2)
    assert r['source_epochs'] == 0 and r['stale_epoch'] == 0
    assert pair.sender.buffer_status(clock()).total_messages == 0


def test_a_forged_floor_of_a_billion_loses_nothing(clock):
    pair = Pair(clock, keys=KEYED)
    _publish(pair, 'map', 20)
    _publish(pair, 'artifacts', 5)
    pair.run(0.5)
    for key in (None, OTHER):
        pair.receiver.on_envelope(_forged(pair.sender.epoch, 21, 10**9, key=key), clock())
    _publish(pair, 'map', 20, start=20)
    pair.run(2.0)
    _assert_exact(pair, 'map', 40)
    assert pair.receiver.counters['floor_advances'] == 0
    assert pair.receiver.counters['duplicates'] == 0
    assert pair.sender.counters['acks_beyond_sent'] == 0


def test_forged_acks_remove_nothing_from_the_queue(clock):
    pair = Pair(clock, keys=KEYED)
    pair.connected = False
    _publish(pair, 'map', 10)
    pair.run(0.2)
    ack = AckData('base', 'spot1', 'map', 10**9, (), 0.0, pair.sender.epoch)
    pair.sender.on_ack(ack, clock())
    pair.sender.on_ack(replace(ack, auth=EndToEndAuth(TeamKeys(OTHER)).sign_ack(ack)), clock())
    s = pair.sender.counters
    assert (s['acks_unauthenticated'], s['acks_bad_auth'], s['acked_messages']) == (1, 1, 0)
    assert pair.sender.buffer_status(clock()).total_messages == 10
    pair.connected = True
    pair.run(2.0)
    _assert_exact(pair, 'map', 10)


def test_an_authentic_floor_above_its_own_seq_is_refused(clock):
    pair = Pair(clock, keys=KEYED)
    _publish(pair, 'map', 3)
    pair.run(0.5)
    pair.receiver.on_envelope(_forged(pair.sender.epoch, 4, 10**9, key=KEY), clock())
    assert pair.receiver.counters['inconsistent_floor'] == 1
    _publish(pair, 'map', 3, start=3)
    pair.run(2.0)
    _assert_exact(pair, 'map', 6)


def test_a_replayed_envelope_of_a_former_store_cannot_reset_the_stream(tmp_path, clock):
    pair = Pair(clock, keys=KEYED, paths=(str(tmp_path / 's.sqlite3'), ''))
    recorded = []
    _publish(pair, 'map', 5)
    for _ in range(50):
        recorded.extend(pair.step()[0].envelopes)  # an attacker on the radio records them
    old = recorded[-1]
    for suffix in ('', '-wal', '-shm'):
        (tmp_path / f's.sqlite3{suffix}').unlink(missing_ok=True)
    pair.restart('sender')  # a new store: a new epoch, seqs from 1 again
    assert pair.sender.epoch > old.epoch
    _publish(pair, 'map', 5, start=100)
    pair.run(1.0)
    stream = pair.receiver._streams[('spot1', 'map')]
    stream.retired = ()  # even once the receiver no longer remembers the old epoch
    before = len(pair.delivered)
    pair.receiver.on_envelope(old, clock())
    pair.run(1.0)
    assert len(pair.delivered) == before and stream.epoch == pair.sender.epoch
    assert pair.receiver.counters['stale_epoch'] == 1
    _publish(pair, 'map', 5, start=105)
    pair.run(1.0)
    assert [d.seq for d in pair.delivered] == [1, 2, 3, 4, 5] * 2 + [6, 7, 8, 9, 10]


def test_a_store_made_while_the_clock_was_behind_moves_past_the_receivers_epoch(
        tmp_path, clock):
    pair = Pair(clock, keys=KEYED, paths=(str(tmp_path / 's.sqlite3'), ''))
    _publish(pair, 'map', 5)
    pair.run(0.5)
    for suffix in ('', '-wal', '-shm'):
        (tmp_path / f's.sqlite3{suffix}').unlink(missing_ok=True)
    pair.restart('sender')
    pair.sender.store.stage_epoch(7)  # as if made in 1970: far below the epoch followed
    pair.sender.store.flush()
    pair.restart('sender')
    assert pair.sender.epoch == 7
    _publish(pair, 'map', 5, start=100)
    pair.run(5.0)
    assert pair.receiver.counters['stale_epoch'] >= 1
    assert pair.sender.counters['epoch_moves'] == 1
    assert pair.sender.epoch > pair.receiver._streams[('spot1', 'map')].retired[-1]
    assert [d.payload for d in pair.delivered[5:]] == [f'map-{i}'.encode()
                                                       for i in range(100, 105)]
    assert pair.sender.buffer_status(clock()).total_messages == 0


def test_an_authentic_ack_beyond_what_was_sent_moves_the_epoch_not_the_queue(clock):
    pair = Pair(clock, keys=KEYED)
    pair.connected = False
    _publish(pair, 'map', 4)
    pair.run(0.2)
    epoch = pair.sender.epoch
    ack = AckData('base', 'spot1', 'map', 1000, (), 0.0, epoch)
    pair.sender.on_ack(replace(ack, auth=EndToEndAuth(TeamKeys(KEY)).sign_ack(ack)), clock())
    assert pair.sender.counters['acked_messages'] == 0 and pair.sender.epoch > epoch
    pair.connected = True
    pair.run(3.0)
    _assert_exact(pair, 'map', 4)


def test_key_rotation_in_three_steps_loses_nothing(tmp_path, clock):
    paths = (str(tmp_path / 's.sqlite3'), str(tmp_path / 'r.sqlite3'))
    pair = Pair(clock, keys=KEYED, paths=paths)
    sent = 0
    steps = [('sender', TeamKeys(KEY, NEXT)), ('receiver', TeamKeys(KEY, NEXT)),
             ('receiver', TeamKeys(NEXT, KEY)), ('sender', TeamKeys(NEXT, KEY)),
             ('sender', TeamKeys(NEXT)), ('receiver', TeamKeys(NEXT))]
    for which, keys in steps:
        _publish(pair, 'map', 10, start=sent)
        sent += 10
        pair.run(0.05)  # some in flight
        pair.keys[0 if which == 'sender' else 1] = keys
        pair.restart(which)
        pair.run(0.5)
    pair.run(3.0)
    _assert_exact(pair, 'map', sent)
    for side in (pair.sender, pair.receiver):
        assert not any(side.counters[k] for k in ('envelopes_bad_auth', 'acks_bad_auth'))


# Authentic Envelopes in any order and mix an honest source could never produce: the rules
# still hold. (epoch, seq, floor, skip) from small ranges so that they collide often.
ENVELOPES = st.lists(st.tuples(st.integers(1, 4), st.integers(1, 30), st.integers(0, 35),
                               st.booleans()), max_size=40)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ENVELOPES)
def test_epochs_only_move_forward_and_floors_never_pass_the_seq(envelopes):
    clock = FakeClock()
    pair = Pair(clock, keys=KEYED)
    r = pair.receiver
    key = ('spot1', 'map')
    followed = 0
    bound: dict[int, int] = {}  # per epoch: the most its accepted Envelopes could vouch for

    def snapshot():
        stream = r._streams.get(key)
        return None if stream is None else (stream.epoch, stream.state.received.cumulative,
                                            list(stream.state.received.ranges()))
    for epoch, seq, floor, skip in envelopes:
        env = _forged(epoch, seq, floor, key=KEY, payload=b'' if skip else b'\x00\x01\x00\x00x')
        before = snapshot()
        r.on_envelope(env, clock())
        if floor > seq + (1 if skip else 0):
            assert snapshot() == before, 'an inconsistent floor changed the stream'
            continue
        stream = r._streams[key]
        assert stream.epoch >= followed, 'the epoch went back'
        followed = stream.epoch
        if epoch == stream.epoch:
            bound[epoch] = max(bound.get(epoch, 0), seq, floor - 1)
        assert stream.state.received.cumulative <= bound[stream.epoch]
    assert r.counters['inconsistent_floor'] == sum(
        1 for _, seq, floor, skip in envelopes if floor > seq + (1 if skip else 0))


def test_numbers_beyond_what_a_store_holds_are_refused_and_the_store_keeps_working(clock):
    # Running open (or from a peer of another build), an Envelope's uint64 fields can exceed
    # the stores' signed 64-bit integers: committing one failed at every later tick.
    pair = Pair(clock)
    big = 2**63
    bad = [_forged(2**64 - 1, 1, 1),  # a new stream's epoch
           replace(_forged(5, big, 1), raw_size=0, payload=b''),  # a skip marker's seq
           _forged(5, big + 5, big + 5)]  # a floor (a stream advanced to it)
    for env in bad:
        pair.receiver.on_envelope(env, clock())
    assert pair.receiver.counters['invalid_seq'] == len(bad)
    _publish(pair, 'map', 20)
    pair.run(2.0)
    _assert_exact(pair, 'map', 20)
    assert pair.sender.buffer_status(clock()).total_messages == 0


def test_an_authentic_ack_of_an_epoch_no_store_holds_is_ignored(clock):
    # A keyed peer of another build acknowledging epoch 2^64-1: moving past it would give
    # this store an epoch SQLite cannot hold, and every later commit would fail.
    pair = Pair(clock, keys=KEYED)
    _publish(pair, 'map', 4)
    epoch = pair.sender.epoch
    ack = AckData('base', 'spot1', 'map', 0, (), 0.0, 2**64 - 1)
    pair.sender.on_ack(replace(ack, auth=EndToEndAuth(TeamKeys(KEY)).sign_ack(ack)), clock())
    assert pair.sender.counters['acks_other_epoch'] == 1 and pair.sender.epoch == epoch
    pair.run(3.0)
    _assert_exact(pair, 'map', 4)
