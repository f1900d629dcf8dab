"""
Packing: a DATA datagram carries segments of several messages (framing version 3).

Property tests of the segment layout's round trip and its strict decoder, reassembly of
packed datagrams under random loss, reordering and duplication (every message exactly once
and intact), and the engine's packing: full datagrams, no waiting, per-topic charging.
"""

import random

from achord_mm_bridge import framing
from achord_mm_bridge.engine import MIN_PIECE_BYTES
from achord_mm_bridge.framing import (
    decode, decode_segments, encode_segment_header, FrameType, FramingError,
    MAX_SEGMENT_HEADER_BYTES, SegmentError)
from achord_mm_bridge.names import full_header
from achord_mm_bridge.reassembly import Outcome, Reassembler
from hypothesis import given, settings, strategies as st
import pytest
from simnet import make_pair, SimNet

_SEGMENT = st.tuples(st.integers(0, 7), st.integers(0, 2**32 - 1), st.integers(0, 0xFFFF),
                     st.integers(0, 2**32 - 1), st.data())


def _segment(flags, msg_id, topic, total, data):
    offset = data.draw(st.integers(0, max(0, total - 1))) if total else 0
    length = data.draw(st.integers(1 if total else 0, min(total - offset, 300)))
    piece = data.draw(st.binary(min_size=length, max_size=length))
    return (flags, msg_id, topic, total, offset, piece)


@given(st.lists(_SEGMENT, min_size=1, max_size=8, unique_by=lambda s: s[1]))
def test_segments_round_trip(drawn):
    segments = [_segment(*s) for s in drawn]
    body = b''.join(encode_segment_header(f, m, t, n, o, len(p)) + p
                    for f, m, t, n, o, p in segments)
    got = decode_segments(body)
    assert [(s.flags, s.msg_id, s.topic_id, s.total, s.offset, bytes(s.data)) for s in got] \
        == segments
    for f, m, t, n, o, p in segments:
        assert len(encode_segment_header(f, m, t, n, o, len(p))) == \
            framing.segment_header_bytes(n, o, len(p)) <= MAX_SEGMENT_HEADER_BYTES


@given(st.binary(max_size=400))
def test_random_payloads_raise_only_segment_errors(raw):
    try:
        segments = decode_segments(raw)
    except SegmentError:
        return
    # Whatever decodes is consistent: pieces inside their messages, the payload used up.
    assert sum(framing.segment_header_bytes(s.total, s.offset, len(s.data)) + len(s.data)
               for s in segments) == len(raw)
    assert all(s.offset + len(s.data) <= s.total for s in segments)


def _one(total=10, offset=0, length=4, msg_id=1, flags=0):
    return encode_segment_header(flags, msg_id, 7, total, offset, length) + b'x' * length


@pytest.mark.parametrize('payload, why', [
    (b'', 'no segment'),
    (_one()[:6], 'fixed part cut'),
    (_one()[:8], 'varints cut'),
    (_one()[:-1], 'piece cut'),
    (_one() + b'\x00', 'trailing byte'),
    (bytes([0x08]) + _one()[1:], 'reserved flag bit'),
    (_one()[:7] + b'\x8a\x00\x00\x04xxxx', 'overlong varint'),
    (_one()[:7] + b'\xff\xff\xff\xff\x7f\x00\x04xxxx', 'varint over 2^32'),
    (_one()[:7] + b'\x80\x80\x80\x80\x80\x01\x00\x04xxxx', 'varint of 6 bytes'),
    (_one()[:7] + b'\x0a\x08\x04xxxx', 'piece past the message end'),
    (_one()[:7] + b'\x0a\x00\x00', 'empty piece of a non-empty message'),
    (_one() + _one(offset=4), 'one message twice in a datagram'),
])
def test_malformed_packed_payloads_are_refused(payload, why):
    with pytest.raises(SegmentError) as info:
        decode_segments(payload)
    assert info.value.counter == 'bad_segment' and isinstance(info.value, FramingError), why


def _pack(messages, room, rng):
    """Pack messages into datagram payloads the way the engine does (plus random cuts)."""
    payloads, current, left = [], [], room
    for mid, data in messages:
        offset = 0
        while True:
            rest = len(data) - offset
            head = framing.segment_header_bytes(len(data), offset, min(rest, left))
            take = min(rest, left - head)
            if current and (left <= MAX_SEGMENT_HEADER_BYTES or take < min(rest, 8)):
                payloads.append(b''.join(current))
                current, left = [], room
                continue
            seg = encode_segment_header(mid & 7 & 3, mid, mid & 0xFFFF, len(data), offset,
                                        take) + data[offset:offset + take]
            current.append(seg)
            left -= len(seg)
            offset += take
            if offset >= len(data):
                break
        if rng.random() < 0.2 and current:  # a datagram sent before the next was queued
            payloads.append(b''.join(current))
            current, left = [], room
    if current:
        payloads.append(b''.join(current))
    return payloads


@settings(max_examples=60, deadline=None)
@given(st.lists(st.binary(max_size=5000), min_size=1, max_size=30), st.integers(40, 1500),
       st.floats(0, 0.5), st.randoms(use_true_random=False))
def test_packed_datagrams_reassemble_exactly_once_under_loss_reorder_and_duplication(
        messages, room, loss, rng):
    numbered = list(enumerate(messages, start=1))
    payloads = _pack(numbered, room, rng)
    assert all(len(p) <= room for p in payloads)
    r = Reassembler(timeout_s=60, max_partial_bytes=10**7, max_message_bytes=10**7)
    got: dict[int, bytes] = {}
    pending = list(payloads)
    # Selective repeat: a lost datagram is sent again, byte for byte, until it arrives;
    # the network reorders and duplicates. The reassembler sees each arrival.
    while pending:
        rng.shuffle(pending)
        again = []
        for p in pending:
            if rng.random() < loss:
                again.append(p)
                continue
            copies = 2 if rng.random() < 0.1 else 1
            for _ in range(copies):
                for seg in decode_segments(p):
                    outcome, message = r.add(seg.msg_id, seg.offset, seg.total, seg.topic_id,
                                             seg.flags, seg.data, 0.0)
                    if outcome is Outcome.COMPLETE:
                        assert seg.msg_id not in got
                        got[seg.msg_id] = message.data
                    else:
                        assert outcome in (Outcome.PENDING, Outcome.DUPLICATE_CHUNK,
                                           Outcome.DUPLICATE_MESSAGE)
        pending = again
    assert got == dict(numbered)
    assert r.partial_bytes == 0 and not r.partial


def _datagrams(out):
    return [d for d, _ in out if d[3] & 3 == int(FrameType.DATA)]


def _segments(datagram):
    _, payload, _ = decode(datagram, tag_bytes=16)
    return decode_segments(payload)


def test_small_messages_share_a_datagram_and_a_big_one_fills_them():
    a, b = make_pair(path_rate_control=False)
    net = SimNet({'a': a, 'b': b})
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    small = [bytes([i]) * 100 for i in range(8)]
    for m in small:
        a.submit('b', 't', m)
    big = random.Random(1).randbytes(2139 * 3)
    a.submit('b', 't', big)
    out: list = []
    a.poll(net.now, out)
    data = _datagrams(out)
    # 8 x 100 + 6417 bytes of messages: ceil(7217 / ~1140) datagrams, all full but the last
    assert len(data) == 7
    assert all(len(d) == a.config.datagram_bytes for d in data[:-1])
    assert len(_segments(data[0])) == 9  # eight small messages whole and the big one's start
    for d in data:
        b.receive(d, net.now)
    assert [d.data for d in b.delivered] == small + [big]


def test_nothing_waits_for_more_to_pack():
    a, b = make_pair(path_rate_control=False)
    net = SimNet({'a': a, 'b': b})
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    a.submit('b', 't', b'alone')
    out: list = []
    a.poll(net.now, out)
    [datagram] = _datagrams(out)
    assert len(_segments(datagram)) == 1 and len(datagram) < 60


def test_a_tail_too_short_for_the_room_left_starts_the_next_datagram():
    a, b = make_pair(path_rate_control=False)
    net = SimNet({'a': a, 'b': b})
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    room = a.chunk_bytes
    first = bytes(room - 20 - 10)  # leaves 20 bytes: less than a segment header + 64
    a.submit('b', 't', first)
    a.submit('b', 't', bytes(500))
    out: list = []
    a.poll(net.now, out)
    data = _datagrams(out)
    assert [len(_segments(d)) for d in data] == [1, 1]
    assert MIN_PIECE_BYTES > 20 - MAX_SEGMENT_HEADER_BYTES


def test_each_topic_pays_for_its_bytes_in_a_shared_datagram():
    a, b = make_pair(path_rate_control=False)
    net = SimNet({'a': a, 'b': b})
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    link = a.links['b']
    a.submit('b', 'x', bytes(300))
    a.submit('b', 'y', bytes(600))
    before = link.link_bucket.refill(net.now)
    out: list = []
    a.poll(net.now, out)
    [datagram] = _datagrams(out)
    assert len(_segments(datagram)) == 2
    wire = len(datagram) + 28
    assert before - link.link_bucket.tokens == pytest.approx(wire)


def test_allocated_topics_are_charged_in_proportion_to_their_bytes():
    from achord_mm_bridge.token_bucket import Allocation
    allocations = {'x': Allocation(1e6, 1e6, 1), 'y': Allocation(1e6, 1e6, 1)}
    a, b = make_pair(path_rate_control=False, allocations=allocations)
    net = SimNet({'a': a, 'b': b})
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    buckets = a.links['b'].scheduler.buckets
    a.submit('b', 'x', bytes(300))
    a.submit('b', 'y', bytes(600))
    bx, by = buckets['x'].refill(net.now), buckets['y'].refill(net.now)
    out: list = []
    a.poll(net.now, out)
    [datagram] = _datagrams(out)
    seg_x, seg_y = sorted(_segments(datagram), key=lambda s: s.total)
    paid_x, paid_y = bx - buckets['x'].tokens, by - buckets['y'].tokens
    assert paid_x + paid_y == pytest.approx(len(datagram) + 28)
    # Each message carries its name header (names.py; two bytes without names).
    size_x, size_y = (n + len(full_header((), None)) for n in (300, 600))
    cost_x = framing.segment_header_bytes(size_x, 0, size_x) + size_x
    cost_y = framing.segment_header_bytes(size_y, 0, size_y) + size_y
    assert paid_x / paid_y == pytest.approx(cost_x / cost_y)


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_engines_carry_packed_traffic_exactly_once_under_loss(seed):
    rng = random.Random(seed)
    a, b = make_pair(rate=2e5)
    net = SimNet({'a': a, 'b': b}, seed=seed, loss=0.2, jitter_s=0.01, duplicate=0.05)
    msgs = []
    for i in range(150):
        m = rng.randbytes(rng.choice([0, 10, 200, 2139, 8300]))
        msgs.append(m)
        a.submit('b', 'key' if i % 3 else 'mc', m)
    assert net.run_until(lambda: len(b.delivered) >= len(msgs), limit_s=120)
    assert net.run_until(lambda: a.counters['messages_acked'] == len(msgs), limit_s=30)
    assert sorted(d.data for d in b.delivered) == sorted(msgs)
    assert a.counters['messages_acked'] == len(msgs)
    assert a.links['b'].queued_bytes == 0
