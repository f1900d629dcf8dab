"""Time-sensitive samples between two engines: latest wins, lifespan, never retransmitted."""

from achord_mm_bridge.engine import SubmitResult
from achord_mm_bridge.engine_config import TimeSensitiveTopic
from achord_mm_bridge.framing import decode, FrameType, HEADER, implicit
from achord_mm_bridge.latest_slot import Sample
from achord_mm_bridge.peer_link import topic_id_of
import pytest
from simnet import make_pair, SimNet

TYPE_ID = topic_id_of('geometry_msgs/msg/PoseStamped')
TS = {'pose': TimeSensitiveTopic(20_000.0, 4096.0, TYPE_ID)}


def _sample(number: int, now: float, *, size: int = 200, lifespan_s: float = 0.5,
            epoch: int = 1) -> Sample:
    return Sample(source='a', destination='b', topic='pose', source_epoch=epoch,
                  number=number, data=number.to_bytes(4, 'big') + bytes(size - 4),
                  taken_at=now, lifespan_s=lifespan_s)


def _ts_frames(net: SimNet, to: str) -> list[bytes]:
    return [d for addr, d in net.tap if addr == to and d[3] & 3 == FrameType.TIME_SENSITIVE]


def _run(net: SimNet, a, b, *, seconds: float, hz: float, size: int = 200,
         lifespan_s: float = 0.5, reliable=None) -> list[Sample]:
    """Publish a sample every 1/hz s for `seconds`; return what b took, in order."""
    net.max_step_s = 0.2 / hz
    got: list[Sample] = []
    number = 0
    next_at = net.now
    end = net.now + seconds
    while net.now < end:
        if net.now >= next_at:
            number += 1
            assert a.submit_latest('b', _sample(number, net.now, size=size,
                                                lifespan_s=lifespan_s)) is SubmitResult.QUEUED
            next_at += 1.0 / hz
            if reliable is not None:
                reliable()
        net.step()
        taken = b.take_latest(net.now)
        assert all(s.age_s(net.now) <= s.lifespan_s for s in taken)  # none past its lifespan
        got += taken
    return got


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_samples_arrive_newest_first_never_twice_and_are_never_retransmitted(seed):
    print('seed', seed)
    a, b = make_pair(time_sensitive=TS)
    net = SimNet({'a': a, 'b': b}, loss=0.2, duplicate=0.2, jitter_s=0.03, seed=seed)
    got = _run(net, a, b, seconds=10.0, hz=50.0)
    numbers = [s.number for s in got]
    assert numbers == sorted(set(numbers))
    assert len(numbers) > 0.5 * 500  # most of the fresh samples got through 20 % loss
    frames = _ts_frames(net, 'b')
    seqs = [HEADER.unpack_from(f)[5] for f in frames]
    assert len(seqs) == len(set(seqs)) == a.counters['ts_sent']  # each frame sent once
    c = a.counters
    assert c['ts_submitted'] == c['ts_sent'] + c['ts_superseded'] + c['ts_expired'] + len(
        a.links['b'].ts_slots)
    assert b.counters['drop_ts_replayed'] > 0  # the path duplicated; the window caught it
    assert a.links['b'].sender.sent_datagrams == 0  # nothing went through the ARQ


def test_a_saturated_reliable_stream_leaves_the_share_and_the_share_stays_bounded():
    # 1000-byte samples at 100 Hz offer ~108 kB/s against a 20 kB/s share of a 200 kB/s link.
    a, b = make_pair(rate=200_000.0, time_sensitive=TS, path_rate_control=False)
    net = SimNet({'a': a, 'b': b}, loss=0.05, seed=4)
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    start = net.now

    def keep_reliable_full() -> None:
        while a.links['b'].queued_bytes < 400_000:
            a.submit('b', 'map', bytes(8000))
    got = _run(net, a, b, seconds=20.0, hz=100.0, size=1000, reliable=keep_reliable_full)
    elapsed = net.now - start
    share = a.counters['ts_sent_bytes']
    assert share <= 20_000.0 * elapsed + 4096 + 1200
    assert share >= 0.9 * 20_000.0 * elapsed  # and the share is used, beside the saturation
    assert a.counters['ts_superseded'] > 0  # more offered than the share: latest wins
    numbers = [s.number for s in got]
    assert numbers == sorted(set(numbers))
    reliable = a.links['b'].sender.sent_datagrams * 1228
    assert reliable > 0.7 * (200_000 - 20_000) * elapsed  # the rest of the link is used


def test_the_reporter_is_told_the_link_less_the_time_sensitive_reservation():
    a, _ = make_pair(rate=200_000.0, time_sensitive=TS, path_rate_control=False)
    plain, _ = make_pair(rate=200_000.0, path_rate_control=False)
    link, other = a.links['b'], plain.links['b']
    for x in (link, other):
        x.liveness.connected = True
    ours = link.stats(1.0, 0.9).send_rate_bytes_per_s
    theirs = other.stats(1.0, 0.9).send_rate_bytes_per_s
    assert ours == pytest.approx(theirs * (200_000 - 20_000) / 200_000)


def test_samples_towards_a_dead_link_expire_and_nothing_is_sent_later():
    a, b = make_pair(time_sensitive=TS)
    net = SimNet({'a': a, 'b': b})
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    net.cut = True
    assert net.run_until(lambda: not a.links['b'].liveness.connected, limit_s=10)
    a.submit_latest('b', _sample(1, net.now))
    net.run_until(lambda: False, limit_s=1.0)
    net.cut = False
    net.run_until(lambda: False, limit_s=2.0)
    assert a.counters['ts_expired'] == 1 and a.counters['ts_sent'] == 0
    assert b.take_latest(net.now) == []


def test_a_replayed_frame_and_a_frame_for_an_earlier_start_of_the_receiver_are_refused():
    a, b = make_pair(time_sensitive=TS)
    net = SimNet({'a': a, 'b': b})
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    a.submit_latest('b', _sample(1, net.now))
    assert net.run_until(lambda: b.counters['ts_received'] == 1, limit_s=1)
    frame = _ts_frames(net, 'b')[0]
    b.receive(frame, net.now)
    assert b.counters['drop_ts_replayed'] == 1
    _, b2 = make_pair(time_sensitive=TS, epoch_b=2)  # b restarted: a new epoch
    b2.receive(frame, net.now)
    assert b2.counters['drop_ts_wrong_epoch'] == 1 and b2.take_latest(net.now) == []


def test_a_malformed_frame_of_a_newer_epoch_is_counted_and_changes_nothing():
    # Bodies are decoded before any state changes: a time-sensitive one was decoded only
    # after a newer epoch in its header had reset the link (peer_restarts, everything resent).
    a, b = make_pair(time_sensitive=TS)
    net = SimNet({'a': a, 'b': b})
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    a.submit_latest('b', _sample(1, net.now))
    assert net.run_until(lambda: b.counters['ts_received'] == 1, limit_s=1)
    frame = bytearray(_ts_frames(net, 'b')[0][:-16])  # without its tag
    header = HEADER.unpack_from(frame)
    HEADER.pack_into(frame, 0, *header[:4], header[4] + 1, *header[5:])  # a newer epoch
    frame[HEADER.size + 20] = 0xFF  # the source name's length runs past the body
    before = dict(b.counters)
    b.receive(b.auth.seal(bytes(frame), implicit(header[4] + 1, header[5])), net.now)  # team key
    changed = {k: v - before.get(k, 0) for k, v in b.counters.items() if v != before.get(k, 0)}
    assert changed == {'drop_ts_malformed': 1}
    assert b.links['a'].peer_epoch == 1 and b.links['a'].receiver.window.started


def test_a_topic_the_receiver_types_differently_or_does_not_know_is_counted():
    a, b = make_pair(time_sensitive=TS)
    other = {'pose': TimeSensitiveTopic(20_000.0, 4096.0, topic_id_of('std_msgs/msg/String'))}
    _, b_typed = make_pair(time_sensitive=other)
    _, b_none = make_pair()
    net = SimNet({'a': a, 'b': b})
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    a.submit_latest('b', _sample(1, net.now))
    net.run_until(lambda: b.counters['ts_received'] == 1, limit_s=1)
    frame = _ts_frames(net, 'b')[0]
    b_typed.receive(frame, net.now)
    b_none.receive(frame, net.now)
    assert b_typed.counters['drop_ts_type_mismatch'] == 1
    assert b_none.counters['drop_ts_unknown_topic'] == 1


def test_too_large_and_unconfigured_samples_are_refused_at_submit():
    a, _ = make_pair(time_sensitive=TS)
    big = _sample(1, 0.0, size=a.ts_room_bytes(_sample(1, 0.0)) + 1)
    assert a.submit_latest('b', big) is SubmitResult.TOO_LARGE
    fits = _sample(1, 0.0, size=a.ts_room_bytes(_sample(1, 0.0)))
    assert a.submit_latest('b', fits) is SubmitResult.QUEUED
    other = Sample(source='a', destination='b', topic='map', source_epoch=1, number=1,
                   data=b'', taken_at=0.0, lifespan_s=0.5)
    assert a.submit_latest('b', other) is SubmitResult.UNCONFIGURED
    assert a.submit_latest('c', fits) is SubmitResult.UNKNOWN_PEER


def test_a_frame_that_fits_exactly_decodes_at_the_receiver_as_one_datagram():
    a, b = make_pair(time_sensitive=TS)
    net = SimNet({'a': a, 'b': b})
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    size = a.ts_room_bytes(_sample(1, 0.0))
    a.submit_latest('b', _sample(1, net.now, size=size))
    assert net.run_until(lambda: b.counters['ts_received'] == 1, limit_s=1)
    frame = _ts_frames(net, 'b')[0]
    assert len(frame) == a.config.datagram_bytes
    header, _, _ = decode(frame, tag_bytes=16)
    assert header.topic_id == TYPE_ID
    assert len(b.take_latest(net.now)[0].data) == size


def test_time_sensitive_frames_never_starve_reliable_data_at_the_path_rate_floor():
    # A path estimate at its floor, a time-sensitive topic that fills its share, and reliable
    # data waiting. The frames go first and take link tokens; the estimate moves only on ACKs
    # of reliable data. The floor leaves room for that data above the reservation.
    share = {'pose': TimeSensitiveTopic(2000.0, 1000.0, TYPE_ID)}
    a, b = make_pair(rate=60_000.0, time_sensitive=share)
    net = SimNet({'a': a, 'b': b}, loss=0.02, seed=5)
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    link = a.links['b']
    link.path.rate = link.path.config.min_rate_bytes_per_s  # the old floor: the share
    link.apply_rate()
    assert link.path.send_rate >= 2000.0 + link.path.config.min_rate_bytes_per_s
    for _ in range(40):
        a.submit('b', 'map', bytes(4000))
    got = _run(net, a, b, seconds=15.0, hz=20.0, size=400)  # 8 kB/s offered into 2 kB/s
    assert got and a.counters['ts_superseded'] > 0  # the share was full all along
    assert b.counters['messages_delivered'] == 40  # and the reliable data all went
    assert link.path.send_rate > 4 * 2000.0  # the estimate, fed by its ACKs, grew again
