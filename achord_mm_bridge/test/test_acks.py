"""Hop ACKs (protocol v4): short frames, riding in DATA going the other way, strict decoding."""

import random

from achord_mm_bridge import varint
from achord_mm_bridge.framing import (
    decode, decode_data_payload, DATA_HEADER_BYTES, encode_ack, encode_probe,
    encode_segment_header, FLAG_ACK, FrameType, make_flags, pack_short_header, TAG_BYTES)
from achord_mm_bridge.names import full_header
import pytest
from simnet import make_pair, SimNet


def _stream(net, sources, *, seconds: float) -> None:
    """Step `net`, submitting (engine, peer, size, period_s) messages on schedule."""
    due = [net.now] * len(sources)
    end = net.now + seconds
    while net.now < end:
        for i, (engine, peer, size, period) in enumerate(sources):
            if net.now >= due[i]:
                engine.submit(peer, 't', random.Random(i).randbytes(size))
                due[i] += period
        net.step()


def _data_frames(net, to: str):
    return [d for addr, d in net.tap if addr == to and d[3] & 3 == FrameType.DATA]


def test_a_peer_with_data_for_the_other_sends_its_acks_inside_it():
    a, b = make_pair(rate=250_000.0, ack_delay_s=0.02)
    net = SimNet({'a': a, 'b': b})
    net.max_step_s = 0.002
    _stream(net, [(a, 'b', 2000, 0.025), (b, 'a', 200, 0.01)], seconds=5.0)
    assert net.run_until(lambda: not a.links['b'].sender.inflight and
                         not b.links['a'].sender.inflight, limit_s=2)
    assert len(b.delivered) == 200 and len(a.delivered) == 500
    # Every ACK b owed a rode in one of b's DATA frames, but those sent before b had a
    # session to send on (the ACK that opens it).
    assert b.counters['acks_piggybacked'] > 100
    assert b.counters['acks_sent'] <= 3, b.counters
    carrying = [d for d in _data_frames(net, 'a') if d[3] & FLAG_ACK]
    assert len(carrying) == b.counters['acks_piggybacked']
    # a's ACK frames are 16 + 10 + 16 bytes: the short header and a compact body.
    acks = [d for addr, d in net.tap if addr == 'b' and d[3] & 3 == FrameType.ACK]
    assert acks and all(len(d) <= DATA_HEADER_BYTES + 12 + TAG_BYTES for d in acks)


@pytest.mark.parametrize('seed, ack_delay_s, aead', [
    (1, 0.005, None), (2, 0.03, None), (3, 0.025, None), (4, 0.025, 'chacha20-poly1305')])
def test_exactly_once_both_ways_under_loss_reordering_and_duplication(seed, ack_delay_s, aead):
    print('seed', seed)
    rng = random.Random(seed)
    a, b = make_pair(rate=1e6, ack_delay_s=ack_delay_s, aead=aead)
    net = SimNet({'a': a, 'b': b}, loss=rng.uniform(0.05, 0.3), jitter_s=0.01,
                 duplicate=0.1, seed=seed)
    to_b = [b'b%05d' % i + rng.randbytes(rng.randint(0, 6000)) for i in range(120)]
    to_a = [b'a%05d' % i + rng.randbytes(rng.randint(0, 3000)) for i in range(120)]
    for x, y in zip(to_b, to_a):
        a.submit('b', 'x', x)
        b.submit('a', 'y', y)
    assert net.run_until(lambda: len(b.delivered) >= 120 and len(a.delivered) >= 120,
                         limit_s=120)
    assert net.run_until(lambda: not a.links['b'].queued_bytes and
                         not b.links['a'].queued_bytes, limit_s=30)
    assert sorted(d.data for d in b.delivered) == sorted(to_b)
    assert sorted(d.data for d in a.delivered) == sorted(to_a)
    assert a.counters['acks_piggybacked'] > 0 and b.counters['acks_piggybacked'] > 0
    assert a.links['b'].sender.retransmitted > 0 and b.links['a'].sender.retransmitted > 0


def _session(rate=1e6, **overrides):
    a, b = make_pair(rate=rate, path_rate_control=False, **overrides)
    net = SimNet({'a': a, 'b': b})
    assert net.run_until(lambda: a.links['b'].session_ok and b.links['a'].session_ok,
                         limit_s=5)
    return a, b, net


def _deliver(net, engine, datagrams) -> None:
    for d in datagrams:
        engine.receive(d, net.now)


def _poll(net, engine):
    out: list = []
    engine.poll(net.now, out)
    return [d for d, _ in out]


def _parts(datagram):
    header, payload, _ = decode(datagram, tag_bytes=TAG_BYTES)
    ack, segments = decode_data_payload(header, payload)
    return header.seq, ack, [(s.msg_id, s.offset, bytes(s.data)) for s in segments]


def test_a_retransmission_repeats_its_segments_with_the_ack_of_the_moment():
    a, b, net = _session()
    b.submit('a', 'y', b'first')
    _deliver(net, a, _poll(net, b))
    assert a.links['b'].receiver.ack_pending
    a.submit('b', 'x', bytes(8 * a.chunk_bytes))
    data = _poll(net, a)
    seq, ack, segments = _parts(data[0])
    assert ack is not None and ack.cum == b.links['a'].sender.next_seq  # all of b's so far
    assert all(_parts(d)[1] is None for d in data[1:])  # nothing new to acknowledge
    _deliver(net, b, data[1:])  # the first is lost
    net.now += 0.05
    _deliver(net, a, _poll(net, b))  # b's ACK shows the hole
    b.submit('a', 'y', b'second')
    _deliver(net, a, [d for d in _poll(net, b) if d[3] & 3 == FrameType.DATA])
    resent = _poll(net, a)
    again = [d for d in resent if _parts(d)[0] == seq]
    assert len(again) == 1 and again[0] != data[0]
    seq2, ack2, segments2 = _parts(again[0])
    assert segments2 == segments and ack2.cum == ack.cum + 1  # b's second datagram too
    _deliver(net, b, again)
    assert len(b.delivered) == 1 and b.delivered[0].data == bytes(8 * a.chunk_bytes)


def test_a_retransmission_drops_a_stale_ack_and_otherwise_goes_byte_for_byte():
    a, b, net = _session()
    b.submit('a', 'y', b'first')
    _deliver(net, a, _poll(net, b))
    a.submit('b', 'x', bytes(8 * a.chunk_bytes))
    data = _poll(net, a)
    ack = _parts(data[0])[1]
    _deliver(net, b, data[2:])  # the first two are lost
    net.now += 0.05
    _deliver(net, a, _poll(net, b))
    resent = {_parts(d)[0]: d for d in _poll(net, a) if d[3] & 3 == FrameType.DATA}
    first, second = _parts(data[0])[0], _parts(data[1])[0]
    assert sorted(resent) == [first, second]
    # Nothing new to acknowledge: the stale ACK is left out, the other goes as it was.
    assert _parts(resent[first])[1] is None
    assert len(resent[first]) == len(data[0]) - len(
        encode_ack(ack.epoch_tag, ack.cum, ack.mask, ack.delay_s))
    assert _parts(resent[first])[2] == _parts(data[0])[2]
    assert resent[second] == data[1]
    _deliver(net, b, resent.values())
    assert len(b.delivered) == 1


def _open_pair():
    a, b = make_pair(key=None)
    net = SimNet({'a': a, 'b': b})
    a.submit('b', 'x', b'hello')
    b.submit('a', 'y', b'world')
    assert net.run_until(lambda: a.delivered and b.delivered, limit_s=5)
    return a, b, net


def _varints(*values) -> bytes:
    out = bytearray()
    for v in values:
        varint.put(v, out)
    return bytes(out)


def test_malformed_acks_and_probes_are_counted_drops_that_change_nothing():
    a, b, net = _open_pair()
    link = b.links['a']
    state = (link.peer_epoch, link.receiver.window.cum, link.sender.base, dict(b.counters))
    message = full_header((), None) + b'x'  # no names (names.py), one byte
    segment = encode_segment_header(0, 99, 1, len(message), 0, len(message)) + message
    data = make_flags(FrameType.DATA, authenticated=False, carries_ack=True)
    ack = make_flags(FrameType.ACK, authenticated=False)
    probe = make_flags(FrameType.PROBE, authenticated=False)
    good_ack = encode_ack(b.epoch, 2, 0, 0.0)
    bad_ack = good_ack[:4] + b'\x80\x00' + good_ack[5:]  # overlong cum
    # A new epoch in a malformed PROBE must not reset anything; DATA and ACK frames carry the
    # current epoch's tag (another one's is an unknown epoch, dropped unread).
    epoch = a.epoch + 1
    frames = [
        (pack_short_header(data, a.wire_id, a.epoch, 50) + bad_ack + segment, 'drop_bad_ack'),
        (pack_short_header(data, a.wire_id, a.epoch, 51) + good_ack,
         'drop_bad_ack'),  # an ACK alone in a DATA frame
        (pack_short_header(ack, a.wire_id, a.epoch, 52) + good_ack + b'\0', 'drop_bad_ack'),
        (pack_short_header(probe, a.wire_id, epoch, 53) + encode_probe(b.epoch, 1) + b'\0',
         'drop_bad_probe'),
        (pack_short_header(probe, a.wire_id, epoch, 54) + bytes(8) + b'\x80\x00',
         'drop_bad_probe'),
        (pack_short_header(data, a.wire_id, epoch, 55) + good_ack + segment,
         'drop_unknown_epoch'),
    ]
    for frame, counter in frames:
        before = b.counters[counter]
        b.receive(frame, net.now)
        assert b.counters[counter] == before + 1, counter
    assert (link.peer_epoch, link.receiver.window.cum, link.sender.base) == state[:3]
    assert sum(b.counters.values()) - sum(state[3].values()) == len(frames)
    # And the well-formed versions are taken (the DATA frame's ACK with it).
    b.receive(pack_short_header(data, a.wire_id, a.epoch, link.receiver.window.cum) + good_ack
              + segment, net.now)
    assert b.counters['messages_delivered'] == state[3]['messages_delivered'] + 1


def _half_load(ack_delay_s: float, seed: int) -> tuple[int, int, float]:
    """Run 2 KB every 25 ms and 8 KB every 250 ms over 2 Mbit/s at 10 % loss for 6 s."""
    a, b = make_pair(rate=250_000.0, ack_delay_s=ack_delay_s, path_rate_control=False)
    net = SimNet({'a': a, 'b': b}, loss=0.1, seed=seed, delay_s=0.003)
    net.max_step_s = 0.005  # messages are submitted up to 5 ms late: the same for both
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    sent_at: dict[bytes, float] = {}
    latency = []
    n = 0
    due = [net.now, net.now]
    end = net.now + 6.0
    while net.now < end or len(latency) < n:
        for i, (size, period) in enumerate(((2048, 0.025), (8192, 0.25))):
            if net.now >= due[i] and net.now < end:
                data = b'%06d' % n + bytes(size - 6)
                sent_at[data[:6]] = net.now
                a.submit('b', str(i), data)
                n += 1
                due[i] += period
        net.step()
        latency += [net.now - sent_at[d.data[:6]] for d in b.delivered]
        b.delivered.clear()
    return b.counters['acks_sent'], a.links['b'].sender.retransmitted, sum(latency) / n


def test_holding_acks_at_half_load_saves_frames_and_no_repair_time():
    # The receiver holds an ACK up to ack_delay_s (longer than the 25 ms between messages)
    # but sends it at once when a hole is three datagrams old: fewer frames, repairs as soon.
    quick = [_half_load(0.005, seed) for seed in (1, 2, 3)]
    lazy = [_half_load(0.025, seed) for seed in (1, 2, 3)]
    print('ack_delay_s 5 ms: ACK frames, retransmissions, mean latency', quick)
    print('ack_delay_s 25 ms:', lazy)
    messages = 3 * (240 + 24)
    assert sum(q[0] for q in quick) > messages  # about one per message and one per hole
    assert sum(x[0] for x in lazy) < 0.8 * messages
    assert sum(x[1] for x in lazy) <= 1.1 * sum(q[1] for q in quick)
    assert sum(x[2] for x in lazy) <= 1.1 * sum(q[2] for q in quick)
