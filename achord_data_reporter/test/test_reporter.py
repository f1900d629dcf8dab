"""The reporter core end to end over a lossy in-memory wire (no rclpy)."""

import math
import random

from achord_data_reporter.records import AckData, EnvelopeData, PeerLinkData
from achord_data_reporter.reporter import Reporter
from achord_data_reporter.store import Store
from hypothesis import given, settings, strategies as st
import pytest
from reporter_harness import FakeClock, make_config, Pair


def _publish(pair, topic, n, start=0, size=200):
    for i in range(start, start + n):
        pair.sender.on_local(topic, f'{topic}-{i}-'.encode().ljust(size, b'.'), None,
                             pair.clock())


@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), loss=st.floats(0, 0.4), dup=st.floats(0, 0.3))
def test_every_message_is_delivered_exactly_once_key_in_order(seed, loss, dup):
    print(f'seed={seed} loss={loss:.2f} dup={dup:.2f}')
    clock = FakeClock()
    # max_rto_s bounds the backoff, so 40 % loss each way cannot push the last resend past
    # the end of the run.
    pair = Pair(clock, loss=loss, dup=dup, reorder=0.5, seed=seed, min_rto_s=0.05,
                initial_rto_s=0.1, max_rto_s=0.5)
    rng = random.Random(seed)
    n_map = 0
    for _ in range(30):
        k = rng.randint(0, 3)
        _publish(pair, 'map', k, start=n_map)
        n_map += k
        pair.step()
    _publish(pair, 'artifacts', 20)
    pair.run(30.0, dt=0.05)
    assert pair.seqs('map') == list(range(1, n_map + 1))
    assert sorted(pair.seqs('artifacts')) == list(range(1, 21))
    assert pair.sender.buffer_status(clock()).total_bytes == 0


def test_payload_arrives_as_the_original_bytes(clock):
    pair = Pair(clock)
    pair.sender.on_local('map', b'\x00\x01\x00\x00hello', None, clock())
    pair.run(0.2)
    assert [d.payload for d in pair.delivered] == [b'\x00\x01\x00\x00hello']
    d = pair.delivered[0]
    expected = ('spot1', 'map', 'std_msgs/msg/String', 1)
    assert (d.source, d.topic, d.type_name, d.data_class) == expected


def test_nothing_is_released_before_the_transport_subscription_is_matched(clock):
    # An Envelope published before DDS matched the bridge's subscription is lost without a
    # word; the resend waited a whole timeout (1 s at the start: the steady bench's p99).
    pair = Pair(clock)
    pair.sender.transport_matched = False
    _publish(pair, 'map', 3)
    for _ in range(5):
        assert pair.sender.tick(clock.advance(0.01)).envelopes == []
    assert pair.sender.counters['release_held_unmatched'] == 5
    assert pair.sender.counters['envelopes_sent'] == 0
    pair.sender.transport_matched = True
    out = pair.sender.tick(clock.advance(0.01))
    assert [(e.topic, e.seq) for e in out.envelopes] == [('map', 1), ('map', 2), ('map', 3)]
    assert pair.sender.counters['resends'] == 0


def test_mission_critical_is_not_blocked_by_a_missing_earlier_message(clock):
    pair = Pair(clock)
    _publish(pair, 'artifacts', 3)
    _publish(pair, 'map', 3)
    out = pair.sender.tick(clock.advance(0.01))
    first_mc = [e for e in out.envelopes if e.topic == 'artifacts' and e.seq == 1][0]
    for env in out.envelopes:
        if env is not first_mc and not (env.topic == 'map' and env.seq == 1):
            pair.receiver.on_envelope(env, clock())
    got = pair.receiver.tick(clock())
    assert sorted((d.topic, d.seq) for d in got.deliveries) == [('artifacts', 2),
                                                                ('artifacts', 3)]
    acks = {a.topic: a for a in pair.receiver.tick(clock.advance(0.06)).acks}
    assert (acks['artifacts'].cumulative, acks['artifacts'].ranges) == (0, ((2, 3),))
    assert (acks['map'].cumulative, acks['map'].ranges) == (0, ((2, 3),))


def test_mission_critical_is_released_before_key_after_an_outage(clock):
    pair = Pair(clock, default_rate_bytes_per_s=1000.0, min_window_bytes=1024)
    pair.sender.on_link_status([PeerLinkData('base', False, 1000.0, 0)], clock())
    _publish(pair, 'map', 20)
    _publish(pair, 'artifacts', 20)
    for _ in range(10):
        assert pair.step()[0].envelopes == []
    pair.sender.on_link_status([PeerLinkData('base', True, 1000.0, 0)], clock())
    sent, _ = pair.step()
    assert sent.envelopes and all(e.topic == 'artifacts' for e in sent.envelopes)


def test_reconnect_is_paced_at_the_reported_rate(clock):
    rate = 20_000.0
    pair = Pair(clock, min_window_bytes=1024)
    pair.sender.on_link_status([PeerLinkData('base', False, rate, 0)], clock())
    _publish(pair, 'map', 400, size=1000)
    pair.run(1.0)
    pair.sender.on_link_status([PeerLinkData('base', True, rate, 0)], clock())
    per_tick = []
    for _ in range(300):
        sent, _ = pair.step()
        per_tick.append(sum(len(e.payload) + 96 for e in sent.envelopes))
    for start in range(len(per_tick) - 100):
        assert sum(per_tick[start:start + 100]) <= rate * 1.0 + rate * 1.0 + 2000
    assert sum(per_tick) <= rate * 3.0 + rate + 2000


def test_reconnect_does_not_resend_what_the_transport_still_holds(clock):
    rate = 20_000.0
    pair = Pair(clock, min_window_bytes=1024, min_rto_s=0.2, initial_rto_s=0.2)
    pair.sender.on_link_status([PeerLinkData('base', True, rate, 0)], clock())
    _publish(pair, 'map', 10, size=1000)
    pair.connected = False  # handed to the transport, which cannot reach the peer
    pair.run(0.5)
    pair.sender.on_link_status([PeerLinkData('base', False, rate, 11_000)], clock())
    pair.run(20.0)
    resends = pair.sender.health()['resends']
    # The link is back; the transport still holds the 11 kB it was given (0.55 s of rate).
    pair.sender.on_link_status([PeerLinkData('base', True, rate, 11_000)], clock())
    for _ in range(50):  # 0.5 s: less than the transport needs for its copies
        sent, _ = pair.step()
        assert sent.envelopes == [], 'resent what the transport was about to send'
    assert pair.sender.health()['resends'] == resends
    pair.connected = True
    pair.run(2.0)  # the transport's copies were lost after all: the resend timer catches up
    assert pair.seqs('map') == list(range(1, 11))


def test_a_transport_slower_than_the_timeout_does_not_make_every_message_cross_twice(clock):
    # Envelopes and Acks take 0.75 s each way: a round trip of 1.5 s, longer than the
    # 1 s minimum RTO (as behind a bridge queue of a second of data).
    pair = Pair(clock, min_rto_s=1.0, initial_rto_s=1.0)
    in_transit = []
    for i in range(500):
        if i < 60:
            _publish(pair, 'artifacts', 1, start=i)
        now = clock.advance(0.05)
        for env in pair.sender.tick(now).envelopes:
            in_transit.append((now + 0.75, 'env', env))
        arrived = [x for x in in_transit if x[0] <= now]
        in_transit = [x for x in in_transit if x[0] > now]
        for _, kind, item in arrived:
            (pair.receiver.on_envelope if kind == 'env' else pair.sender.on_ack)(item, now)
        for ack in pair.receiver.tick(now).acks:
            in_transit.append((now + 0.75, 'ack', ack))
    health = pair.sender.health()
    assert health['acked_messages'] == 60
    assert health['resends'] <= 15, health  # 60 without the back-off: each crossed twice


def test_buffer_bytes_are_exactly_the_unacked_payloads_and_eta_is_inf_while_held(clock):
    pair = Pair(clock)
    pair.connected = False
    _publish(pair, 'map', 10, size=500)
    pair.run(0.5)
    status = pair.sender.buffer_status(clock())
    entry = [t for t in status.topics if t.topic == 'map'][0]
    queue = pair.sender._queues[('base', 'map')]
    assert entry.queued_messages == 10
    assert entry.queued_bytes == sum(len(i.payload) for i in queue.items()) > 0
    assert status.total_bytes == entry.queued_bytes
    assert entry.eta_s == math.inf and status.total_eta_s == math.inf
    assert entry.oldest_age_s == pytest.approx(0.5)
    pair.connected = True
    pair.run(2.0)
    status = pair.sender.buffer_status(clock())
    assert status.total_bytes == 0 and status.total_eta_s == 0.0
    assert [t for t in status.topics if t.topic == 'map'][0].rate_bytes_per_s > 0


def test_eta_uses_the_link_rate_until_acks_measure_one_and_is_inf_while_unreachable(clock):
    pair = Pair(clock, min_window_bytes=1024)
    pair.sender.on_link_status([PeerLinkData('base', False, 1000.0, 0)], clock())
    _publish(pair, 'map', 10, size=500)
    pair.run(0.5)
    status = pair.sender.buffer_status(clock())
    assert status.total_eta_s == math.inf
    pair.sender.on_link_status([PeerLinkData('base', True, 1000.0, 0)], clock())
    status = pair.sender.buffer_status(clock())
    mean = status.total_bytes / status.total_messages
    payload_rate = 1000.0 * mean / (mean + 96)  # the link's bytes include Envelope overhead
    assert status.total_eta_s == pytest.approx(status.total_bytes / payload_rate)
    for _ in range(3):  # a burst of ACKs faster than the link cannot shorten the estimate
        pair.sender._meters[('base', 'map')].acked(100_000, clock.advance(0.5))
    status = pair.sender.buffer_status(clock())
    assert status.total_eta_s == pytest.approx(status.total_bytes / payload_rate)


def test_resend_timeout_adapts_to_the_measured_round_trip(clock):
    pair = Pair(clock, initial_rto_s=2.0, min_rto_s=0.01)
    for i in range(50):
        _publish(pair, 'artifacts', 1, start=i)
        pair.run(0.1)
    rtt = pair.sender._rtt['base']
    assert rtt.samples > 10 and rtt.rto_s < 0.5


def test_superseded_key_messages_are_counted_and_the_receiver_skips_them(clock):
    topics = [{'name': 'map', 'type': 'std_msgs/msg/String', 'data_class': 'key',
               'destinations': ['base'], 'keep_newest': 3}]
    pair = Pair(clock, topics=topics)
    pair.connected = False
    _publish(pair, 'map', 10)
    pair.run(0.5)
    pair.connected = True
    pair.run(3.0)
    assert pair.seqs('map') == [8, 9, 10]
    entry = pair.sender.buffer_status(clock()).topics[0]
    assert entry.shed_messages == 7 and entry.queued_messages == 0
    assert pair.receiver.counters['skip_markers'] >= 1


def test_acks_stay_a_small_fraction_of_the_data(clock):
    pair = Pair(clock)
    for _ in range(100):
        _publish(pair, 'map', 20, size=1000)
        pair.step()
    pair.run(1.0)
    assert len(pair.seqs('map')) == 2000
    assert pair.wire_bytes['ack'] < 0.02 * pair.wire_bytes['data']


def test_bad_input_is_counted_and_not_acknowledged(clock):
    pair = Pair(clock)
    r = pair.receiver

    def env(**kw):
        base = dict(source='spot1', destination='base', topic='map',
                    type_name='std_msgs/msg/String', data_class=1, seq=1, codec=1,
                    raw_size=10, payload=b'garbage!!', stamp_s=0.0)
        base.update(kw)
        return EnvelopeData(**base)

    r.on_envelope(env(), clock())
    r.on_envelope(env(codec=7), clock())
    r.on_envelope(env(destination='spot2'), clock())
    r.on_envelope(env(data_class=3), clock())
    r.on_envelope(env(seq=10**9, codec=0, payload=b'0123456789'), clock())
    r.on_envelope(env(seq=0), clock())
    out = r.tick(clock.advance(1.0))
    assert out.deliveries == [] and out.acks == []
    for name in ('decompress_failed', 'bad_codec', 'envelopes_not_for_us', 'bad_data_class',
                 'out_of_window', 'invalid_seq'):
        assert r.counters[name] == 1, name


def _local(pair, topic, i):
    """Publish message i with the identity DDS would give it (stamp, publication seq)."""
    pair.sender.on_local(topic, f'{topic}-{i}'.encode(), (10_000 + i, i), pair.clock())


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_sender_kill_and_restart_delivers_each_message_once(tmp_path, clock, seed):
    print(f'seed={seed}')
    rng = random.Random(seed)
    pair = Pair(clock, paths=(str(tmp_path / 's.sqlite3'), str(tmp_path / 'r.sqlite3')),
                loss=0.1, seed=seed, min_rto_s=0.05)
    history = []  # what a transient-local publisher keeps and replays to a new subscriber
    for i in range(1, 201):
        for topic in ('map', 'artifacts'):
            _local(pair, topic, i)
            history.append((topic, i))
        if rng.random() < 0.5:
            pair.step()
        if i in (70, 150):
            pair.restart('sender')  # staged-but-uncommitted messages are lost here...
            for topic, j in history[-60:]:  # ...and come back from the publisher's history
                _local(pair, topic, j)
    pair.run(20.0, dt=0.05)
    assert [d.payload for d in pair.delivered if d.topic == 'map'] == [
        f'map-{i}'.encode() for i in range(1, 201)]
    assert sorted(pair.seqs('artifacts')) == list(range(1, 201))
    assert pair.sender.counters['local_replays_dropped'] > 0


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_receiver_kill_and_restart_delivers_each_message_once(tmp_path, clock, seed):
    print(f'seed={seed}')
    rng = random.Random(seed)
    pair = Pair(clock, paths=(str(tmp_path / 's.sqlite3'), str(tmp_path / 'r.sqlite3')),
                loss=0.1, reorder=0.5, seed=seed, min_rto_s=0.05)
    for i in range(1, 201):
        _local(pair, 'map', i)
        _local(pair, 'artifacts', i)
        pair.step()
        if rng.random() < 0.05:
            # Envelopes that reached the receiver but were not committed die with it.
            out = pair.sender.tick(clock.advance(0.01))
            for env in out.envelopes:
                pair.receiver.on_envelope(env, clock())
            pair.restart('receiver')
    pair.run(20.0, dt=0.05)
    assert pair.seqs('map') == list(range(1, 201))
    assert sorted(pair.seqs('artifacts')) == list(range(1, 201))
    assert pair.sender.buffer_status(clock()).total_bytes == 0


def _receive_without_publishing(pair, topic, n):
    """Deliver n messages into the receiver and commit them, as a tick just before a kill."""
    _publish(pair, topic, n)
    for env in pair.sender.tick(pair.clock.advance(0.01)).envelopes:
        pair.receiver.on_envelope(env, pair.clock())
    return pair.receiver.tick(pair.clock())


@pytest.mark.parametrize('topic', ['map', 'artifacts'])
def test_a_kill_between_commit_and_publish_republishes_at_restart(tmp_path, clock, topic):
    pair = Pair(clock, paths=(str(tmp_path / 's.sqlite3'), str(tmp_path / 'r.sqlite3')))
    lost = _receive_without_publishing(pair, topic, 3)
    assert [d.seq for d in lost.deliveries] == [1, 2, 3]  # committed, never published
    pair.restart('receiver')
    pair.run(0.5)
    assert sorted(pair.seqs(topic)) == [1, 2, 3]
    assert pair.receiver.counters['redelivered_after_restart'] == 3
    pair.restart('receiver')  # published and cleared by the next commit: not again
    pair.run(0.5)
    assert sorted(pair.seqs(topic)) == [1, 2, 3]
    assert pair.receiver.counters['redelivered_after_restart'] == 0


def test_a_clean_close_keeps_what_was_received_but_not_yet_published(tmp_path, clock):
    pair = Pair(clock, paths=(str(tmp_path / 's.sqlite3'), str(tmp_path / 'r.sqlite3')))
    _publish(pair, 'map', 4)
    for env in pair.sender.tick(clock.advance(0.01)).envelopes:
        pair.receiver.on_envelope(env, clock())
    pair.receiver.close()  # no tick since: nothing was published or acknowledged
    pair.receiver = pair._make('base', 1)
    pair.run(3.0)  # the sender resends (no ACK came); the receiver has them already
    assert pair.seqs('map') == [1, 2, 3, 4]
    assert pair.receiver.counters['duplicates'] >= 1
    assert pair.sender.buffer_status(clock()).total_bytes == 0


def _lose_store(pair, which, tmp_path):
    """Kill one side and delete its store file, as a replaced disk would."""
    name = 's.sqlite3' if which == 'sender' else 'r.sqlite3'
    for suffix in ('', '-wal', '-shm'):
        if (tmp_path / (name + suffix)).exists():
            (tmp_path / (name + suffix)).unlink()
    pair.restart(which)


def _env(epoch, seq, *, floor=1, payload=b'\x00\x01\x00\x00x'):
    return EnvelopeData('spot1', 'base', 'map', 'std_msgs/msg/String', 1, seq, 0,
                        len(payload), payload, 0.0, epoch, floor)


def test_a_source_with_a_new_store_starts_a_new_epoch_not_duplicates(tmp_path, clock):
    pair = Pair(clock, paths=(str(tmp_path / 's.sqlite3'), str(tmp_path / 'r.sqlite3')))
    _publish(pair, 'map', 5)
    pair.run(0.5)
    old_epoch = pair.sender.epoch
    _lose_store(pair, 'sender', tmp_path)
    assert pair.sender.epoch != old_epoch
    _publish(pair, 'map', 3, start=100)
    pair.run(3.0)
    assert pair.seqs('map') == [1, 2, 3, 4, 5, 1, 2, 3]
    assert [d.payload[:7] for d in pair.delivered[-3:]] == [b'map-100', b'map-101', b'map-102']
    assert pair.receiver.counters['source_epochs'] == 1
    assert pair.sender.buffer_status(clock()).total_bytes == 0
    # A late copy from the old store, and an Ack of the old epoch, change nothing.
    pair.receiver.on_envelope(_env(old_epoch, 6), clock())
    assert pair.receiver.tick(clock.advance(0.1)).deliveries == []
    assert pair.receiver.counters['stale_epoch'] == 1
    pair.sender.on_ack(AckData('base', 'spot1', 'map', 1000, (), 0.0, old_epoch), clock())
    assert pair.sender.counters['acks_other_epoch'] == 1
    assert pair.sender.counters['acks_beyond_sent'] == 0


def test_a_receiver_with_a_new_store_starts_at_the_source_floor(tmp_path, clock):
    pair = Pair(clock, paths=(str(tmp_path / 's.sqlite3'), str(tmp_path / 'r.sqlite3')),
                reorder_window=64, max_in_flight=64)
    for i in range(0, 300, 30):  # 300 messages, far beyond the reorder window
        _publish(pair, 'map', 30, start=i)
        pair.run(0.1)
    pair.run(0.5)
    assert pair.seqs('map') == list(range(1, 301))
    _lose_store(pair, 'receiver', tmp_path)
    _publish(pair, 'map', 3, start=300)
    pair.run(1.0)
    assert pair.seqs('map')[300:] == [301, 302, 303], 'waited for what it had before'
    assert pair.receiver.counters['out_of_window'] == 0


def test_key_data_held_for_a_gap_is_delivered_when_the_source_changes_epoch(clock):
    pair = Pair(clock)
    r = pair.receiver
    for seq in (3, 4):  # 1 and 2 were lost with the old store
        r.on_envelope(_env(11, seq), clock())
    assert r.tick(clock.advance(0.1)).deliveries == []
    r.on_envelope(_env(22, 1), clock())
    out = r.tick(clock.advance(0.1))
    assert [(d.epoch, d.seq) for d in out.deliveries] == [(11, 3), (11, 4), (22, 1)]
    acks = r.tick(clock.advance(0.1)).acks + out.acks
    assert acks and all(a.epoch == 22 for a in acks)


def test_a_local_message_above_the_limit_is_refused_and_the_stream_behind_it_continues(clock):
    pair = Pair(clock, max_message_bytes=4096)
    _publish(pair, 'map', 2, size=200)
    assert pair.sender.on_local('map', b'x' * 4097, None, clock()) is False
    _publish(pair, 'map', 3, start=2, size=4096)
    pair.run(1.0)
    assert pair.sender.counters['local_too_large'] == 1
    # The refused message took no sequence number: nothing is missing behind it.
    assert pair.seqs('map') == [1, 2, 3, 4, 5]
    assert pair.sender.buffer_status(clock()).total_messages == 0


def test_a_received_envelope_above_the_limit_is_refused_before_decoding_and_acknowledged(
        clock):
    pair = Pair(clock, max_message_bytes=4096)
    r = pair.receiver
    r.on_envelope(EnvelopeData('spot1', 'base', 'map', 'std_msgs/msg/String', 1, 1, 2,
                               4 << 30, b'\x78\x9c' + b'\x00' * 100, 0.0), clock())
    out = r.tick(clock.advance(1.0))
    assert out.deliveries == []
    out.acks += r.tick(clock.advance(1.0)).acks
    # Final, not resent for ever: acknowledged, with the limit that refused it.
    assert [(a.cumulative, a.max_message_bytes) for a in out.acks] == [(1, 4096)]
    assert r.counters['payload_too_large'] == 1


def _sent_sizes(pair, seconds, dt=0.01):
    """Run the pair; return (seq, payload bytes) of every Envelope the sender sent."""
    sent = []
    for _ in range(int(seconds / dt)):
        out, _ = pair.step(dt)
        sent += [(e.topic, e.seq, len(e.payload)) for e in out.envelopes]
    return sent


@pytest.mark.parametrize('topic', ['map', 'artifacts'])
def test_a_message_above_the_receivers_limit_is_skipped_by_both_sides_counted(clock, topic):
    pair = Pair(clock, max_message_bytes=1 << 20, receiver_extra={'max_message_bytes': 4096})
    _publish(pair, topic, 2)
    pair.sender.on_local(topic, b'big' * 3000, None, clock())  # seq 3: 9000 bytes
    _publish(pair, topic, 3, start=3)
    sent = _sent_sizes(pair, 1.0)
    # Sent once (the sender did not know the limit yet), refused and acknowledged: the
    # stream goes on past it, key data in order, and nothing is resent.
    copies = [size for _, seq, size in sent if seq == 3]
    assert len(copies) == 1 and copies[0] > 0
    assert sorted(pair.seqs(topic)) == [1, 2, 4, 5, 6]
    assert pair.receiver.counters['payload_too_large'] == 1
    assert pair.sender.counters['refused_too_large'] == 1
    assert pair.sender.counters['acked_messages'] == 5
    assert pair.sender.buffer_status(clock()).total_messages == 0
    # Now the sender knows the receiver's limit: the next big one goes withheld, no payload.
    pair.sender.on_local(topic, b'big' * 3000, None, clock())
    _publish(pair, topic, 1, start=6)
    sent = _sent_sizes(pair, 1.0)
    assert (topic, 7, 0) in sent
    assert sorted(pair.seqs(topic)) == [1, 2, 4, 5, 6, 8]
    assert pair.receiver.counters['withheld_too_large'] == 1
    assert pair.sender.counters['refused_too_large'] == 2
    assert pair.sender.counters['resends'] == 0


def test_a_message_above_the_transports_limit_is_refused_or_withheld(clock):
    pair = Pair(clock, max_message_bytes=1 << 20)
    pair.sender.on_local('map', b'big' * 3000, None, clock())  # queued before it knew
    _publish(pair, 'map', 1, start=1)
    pair.sender.on_link_status([PeerLinkData('base', True, 1e6, 0)], clock(),
                               carries_up_to_bytes=4096)
    # Known now: refused at intake, before a sequence number.
    assert pair.sender.on_local('map', b'big' * 3000, None, clock()) is False
    _publish(pair, 'map', 1, start=2)
    sent = _sent_sizes(pair, 1.0)
    assert ('map', 1, 0) in sent, 'withheld: the bridge would refuse it'
    assert pair.seqs('map') == [2, 3]
    assert pair.sender.counters['local_too_large'] == 1
    assert pair.sender.counters['refused_too_large'] == 1
    assert pair.receiver.counters['withheld_too_large'] == 1
    assert pair.sender.buffer_status(clock()).total_messages == 0


def test_an_envelope_of_another_type_than_the_topics_is_refused_and_counted(clock):
    topics = [{'name': 'map', 'type': 'std_msgs/msg/String', 'data_class': 'key',
               'destinations': ['base'], 'codec': 'none'}]
    pair = Pair(clock, topics=topics)
    # The receiver knows the topic as std_msgs/msg/String too (receive only).
    receiving = [dict(topics[0], destinations=[])]
    pair.receiver = Reporter(make_config('base', receiving), Store(''), now=clock())
    r = pair.receiver
    wrong = EnvelopeData('spot1', 'base', 'map', 'std_msgs/msg/Int32', 1, 1, 0, 4,
                         b'\x00\x01\x00\x00', 0.0)
    r.on_envelope(wrong, clock())
    assert r.counters['type_mismatch'] == 1
    assert r.tick(clock.advance(0.1)).deliveries == []
    # The real message with that seq is still taken (not dropped as a duplicate).
    _publish(pair, 'map', 1)
    pair.run(0.5)
    assert pair.seqs('map') == [1]
    assert pair.delivered[0].type_name == 'std_msgs/msg/String'


def test_an_unconfigured_stream_keeps_the_type_it_started_with(clock):
    pair = Pair(clock)
    r = pair.receiver
    _publish(pair, 'map', 1)
    pair.run(0.5)
    wrong = EnvelopeData('spot1', 'base', 'map', 'std_msgs/msg/Int32', 1, 2, 0, 4,
                         b'\x00\x01\x00\x00', 0.0, pair.sender.epoch)
    r.on_envelope(wrong, clock())
    assert r.counters['type_mismatch'] == 1
    _publish(pair, 'map', 1, start=1)
    pair.run(0.5)
    assert pair.seqs('map') == [1, 2]


def _resume_after_receiver_outage(tmp_path, link_rtt_s: float, clock) -> float:
    """Seconds from a receiver's restart after a 6 s outage to the last delivery."""
    pair = Pair(clock, paths=(str(tmp_path / 's.sqlite3'), str(tmp_path / 'r.sqlite3')))
    # The transport hears the peer all along (its bridge is up): only the reporter is down.
    link = [PeerLinkData('base', True, 1e6, 0, rtt_s=link_rtt_s)]
    for i in range(1, 101):
        _local(pair, 'map', i)
        _local(pair, 'artifacts', i)
        pair.sender.on_link_status(link, clock())
        pair.step(0.03)
        if i == 30:
            pair.connected = False  # the base reporter is killed: nothing in, nothing out
    for _ in range(200):  # 6 s down, the sender's timers expire and back off meanwhile
        pair.sender.on_link_status(link, clock())
        pair.step(0.03)
    pair.restart('receiver')
    pair.connected = True
    restarted = clock()
    for _ in range(2000):
        pair.sender.on_link_status(link, clock())
        pair.step(0.03)
        if len(pair.seqs('map')) == 100 and len(set(pair.seqs('artifacts'))) == 100:
            break
    assert pair.seqs('map') == list(range(1, 101))
    assert sorted(pair.seqs('artifacts')) == list(range(1, 101))
    return clock() - restarted


def test_a_restarted_receiver_gets_the_rest_within_what_the_link_explains(tmp_path, clock):
    # The bridge measures 10 ms to the peer: a silence of seconds is the far reporter, so the
    # sender keeps probing about every min_rto_s + 4 RTT instead of backing off to max_rto_s.
    fast = _resume_after_receiver_outage(tmp_path / 'a', 0.010, clock)
    assert fast < 2.5, f'delivery resumed {fast:.1f} s after the restart'
    # Without the transport's RTT nothing bounds the back-off (the earlier behaviour).
    slow = _resume_after_receiver_outage(tmp_path / 'b', math.nan, clock)
    print(f"resumed after {fast:.2f} s with the link RTT, {slow:.2f} s without")
    assert slow > 2 * fast, (fast, slow)


def _stream_without_acks(pair, link, seconds, *, start=0):
    """Publish a key message every 25 ms; Envelopes cross, no Ack comes back."""
    for i in range(start + 1, start + int(seconds / 0.025) + 1):
        _local(pair, 'map', i)
        if i % 40 == 0:
            pair.sender.on_link_status(link, pair.clock())
        now = pair.clock.advance(0.025)
        for env in pair.sender.tick(now).envelopes:
            pair.receiver.on_envelope(env, now)
        pair.delivered.extend(pair.receiver.tick(now).deliveries)
        pair.receiver.mark_published()


def test_a_silent_return_path_costs_a_few_probes_not_one_per_timeout(clock):
    # The far bridge never sends (its session towards us did not start): every Envelope
    # crosses, no Ack comes back, the bridge still hears the peer (10 ms).
    pair = Pair(clock)
    link = [PeerLinkData('base', True, 1e6, 0, rtt_s=0.010)]
    _stream_without_acks(pair, link, 30.0)
    health = pair.sender.health()
    print(f"resends {health.get('resends', 0)}, silent holds {health['silent_holds']}")
    assert pair.seqs('map') == list(range(1, 1201))
    assert 1 <= health.get('resends', 0) <= 5 and health['silent_holds'] >= 3
    pair.run(3.0)  # the Acks come back: one probe fetches an Ack, that acknowledges all
    assert pair.sender.buffer_status(clock()).total_messages == 0
    assert pair.sender.health().get('resends', 0) <= health.get('resends', 0) + 1
    assert pair.seqs('map') == list(range(1, 1201))


def test_a_receiver_restarted_mid_stream_gets_the_rest_from_the_acks_of_fresh_data(tmp_path,
                                                                                   clock):
    pair = Pair(clock, paths=(str(tmp_path / 's.sqlite3'), str(tmp_path / 'r.sqlite3')))
    link = [PeerLinkData('base', True, 1e6, 0, rtt_s=0.010)]
    for i in range(1, 121):
        _local(pair, 'map', i)
        pair.sender.on_link_status(link, clock())
        pair.step(0.025)
    pair.connected = False  # the base reporter is killed for 8 s while the stream goes on
    for i in range(121, 441):
        _local(pair, 'map', i)
        pair.sender.on_link_status(link, clock())
        pair.step(0.025)
    pair.restart('receiver')
    pair.connected = True
    restarted, caught_up = clock(), None
    for i in range(441, 2000):
        if i <= 600:  # 4 s more of the stream
            _local(pair, 'map', i)
        pair.sender.on_link_status(link, clock())
        pair.step(0.025)
        if caught_up is None and set(range(1, 441)) <= set(pair.seqs('map')):
            caught_up = clock() - restarted
        if len(pair.seqs('map')) == 600:
            break
    assert pair.seqs('map') == list(range(1, 601))
    print(f'what the restart missed was delivered {caught_up:.2f} s after it')
    assert caught_up < 2.5


def test_an_outage_sized_round_trip_does_not_inflate_the_timeout():
    from achord_data_reporter.rtt_estimator import RttEstimator
    est = RttEstimator(initial_rto_s=1.0, min_rto_s=1.0, max_rto_s=30.0)
    est.note_link_rtt(0.01)
    for _ in range(20):
        est.sample(0.05)
    est.sample(6.0)  # sent just before the receiver died, acknowledged after its restart
    assert est.outliers == 1 and est.rto_s == 1.0
    for _ in range(5):
        est.back_off(1e9)
    assert est.rto_s == pytest.approx(est.ceiling_s) and est.ceiling_s == pytest.approx(1.04)
    for _ in range(3):  # a path that really got slower is followed after a few samples
        est.sample(6.0)
    assert est.srtt_s > 0.5


def _receiver(clock, *, ordered):
    cfg = make_config('base', [{'name': 'artifacts', 'type': 'std_msgs/msg/String',
                                'data_class': 'mission-critical', 'destinations': [],
                                'ordered': ordered}])
    return Reporter(cfg, Store(''), now=clock())


@pytest.mark.parametrize('ordered', [False, True])
def test_ordered_mission_critical_is_held_behind_a_gap_and_stays_queued_at_the_source(
        clock, ordered):
    pair = Pair(clock)
    pair.receiver = _receiver(clock, ordered=ordered)
    _publish(pair, 'artifacts', 4)
    out = pair.sender.tick(clock.advance(0.01))
    for env in out.envelopes:
        if env.seq != 1:  # the first is lost on the way
            pair.receiver.on_envelope(env, clock())
    got = pair.receiver.tick(clock())
    got.acks = pair.receiver.tick(clock.advance(0.06)).acks
    for ack in got.acks:
        pair.sender.on_ack(ack, clock())
    queued = pair.sender.buffer_status(clock()).total_messages
    if ordered:
        assert got.deliveries == []
        assert [(a.cumulative, a.ranges) for a in got.acks] == [(0, ())]
        assert queued == 4  # nothing delivered, so nothing acknowledged: all resent
    else:
        assert sorted(d.seq for d in got.deliveries) == [2, 3, 4]
        assert [(a.cumulative, a.ranges) for a in got.acks] == [(0, ((2, 4),))]
        assert queued == 1
    pair.run(3.0)  # the resend of seq 1 fills the gap
    assert sorted(d.seq for d in pair.delivered + got.deliveries) == [1, 2, 3, 4]
    if ordered:
        assert [d.seq for d in pair.delivered] == [1, 2, 3, 4]
        assert pair.sender.counters['resends'] >= 1
    assert pair.sender.buffer_status(clock()).total_bytes == 0


def test_the_ordered_option_is_for_mission_critical_and_key_is_always_ordered():
    cfg = make_config('base', [
        {'name': 'a', 'type': 'std_msgs/msg/String', 'data_class': 'mission-critical'},
        {'name': 'b', 'type': 'std_msgs/msg/String', 'data_class': 'mission-critical',
         'ordered': True},
        {'name': 'k', 'type': 'std_msgs/msg/String', 'data_class': 'key'}])
    assert [t.ordered for t in cfg.topics] == [False, True, True]


def test_a_slow_local_consumer_gets_every_message_within_the_waiting_bound(clock):
    bound = 65536
    pair = Pair(clock, receiver_extra={'max_local_waiting_bytes': bound}, min_rto_s=0.05,
                initial_rto_s=0.1, max_rto_s=0.5)
    _publish(pair, 'map', 120, size=4000)
    _publish(pair, 'artifacts', 40, size=4000)
    # The node's side: what was handed out waits for a consumer that takes 2 per step.
    waiting, consumed, peak = [], [], 0
    for _ in range(2000):
        pair.step()
        waiting += pair.delivered
        pair.delivered = []
        consumed += waiting[:2]
        del waiting[:2]
        pair.receiver.local_backlog_bytes = sum(len(d.payload) for d in waiting)
        peak = max(peak, pair.receiver.local_waiting_bytes())
    assert [d.seq for d in consumed if d.topic == 'map'] == list(range(1, 121))
    assert sorted(d.seq for d in consumed if d.topic == 'artifacts') == list(range(1, 41))
    assert pair.receiver.counters['refused_local_waiting'] > 0, 'it did hold back'
    assert peak <= bound + 4000  # at most one message over it (the one that frees held data)
    assert pair.sender.buffer_status(clock()).total_messages == 0


def test_a_copy_the_transport_still_holds_is_not_resent_however_slow_the_link():
    """
    A copy the transport still holds is not resent, however slow the link.

    The transport's own word decides: while link_status says it still holds a message's copy,
    the message is not resent, however slower than the reported rate it drains (issue 15: a
    20 MB message on a 2.4 MB/s link was resent whole while the first copy was crossing).
    """
    clock = FakeClock()
    size = 2_000_000
    topics = [{'name': 'map', 'type': 'std_msgs/msg/String', 'data_class': 'key',
               'destinations': ['base'], 'codec': 'none'}]
    pair = Pair(clock, topics=topics)
    sender = pair.sender
    rate = 1_000_000.0  # what the transport reports; it drains at a quarter of it
    sender.on_link_status([PeerLinkData('base', True, rate, 0)], clock())
    sender.on_local('map', b'm' * size, None, clock())
    pair.connected = False  # the wire holds the copy: nothing arrives, nothing is acked
    sent = 0
    for second in range(1, 9):  # the transport reports it still holds the copy, shrinking
        held = size - second * int(rate / 4)
        for _ in range(100):
            sent += len(pair.step()[0].envelopes)
        sender.on_link_status([PeerLinkData('base', True, rate, max(0, held))], clock())
    assert sent == 1 and sender.counters['resends'] == 0  # 8 s: twice the estimated drain
    assert sender.health()['held_resends'] >= 1
    pair.run(3.0)  # gone from the transport, no Ack: now it is resent
    assert sender.counters['resends'] == 1
    pair.connected = True
    pair.run(10.0)  # lost too: resent again after a longer timeout, and delivered once
    assert [d.payload for d in pair.delivered] == [b'm' * size]
