"""Pieces reassemble in any order, once; partial messages time out and are freed."""

import random

from achord_mm_bridge.reassembly import chunk_count, chunk_spans, Outcome, Reassembler
from hypothesis import given, strategies as st


def _reassembler(**kw):
    args = dict(timeout_s=5.0, max_partial_bytes=10**6, max_message_bytes=10**6)
    args.update(kw)
    return Reassembler(**args)


def _add(r, mid, offset, total, piece, now=0.0, topic=0, flags=0):
    return r.add(mid, offset, total, topic, flags, piece, now)


@given(st.binary(max_size=5000), st.integers(1, 700), st.randoms(use_true_random=False))
def test_any_order_of_chunks_rebuilds_the_message(data, chunk, rng):
    spans = list(chunk_spans(len(data), chunk))
    assert len(spans) == chunk_count(len(data), chunk)
    order = list(range(len(spans)))
    rng.shuffle(order)
    r = _reassembler()
    results = [r.add(9, spans[i][0], len(data), 1, 0, data[spans[i][0]:spans[i][1]], 0.0)
               for i in order]
    assert [o for o, _ in results[:-1]] == [Outcome.PENDING] * (len(spans) - 1)
    outcome, message = results[-1]
    assert outcome is Outcome.COMPLETE and message.data == data
    assert r.partial_bytes == 0 and not r.partial


@given(st.binary(max_size=3000), st.lists(st.integers(1, 900), min_size=1, max_size=40),
       st.randoms(use_true_random=False))
def test_pieces_of_any_sizes_rebuild_the_message(data, sizes, rng):
    # Packing cuts a message wherever a datagram ends: pieces of unequal sizes.
    pieces, at, i = [], 0, 0
    while at < len(data) or not pieces:
        size = sizes[i % len(sizes)]
        pieces.append((at, data[at:at + size]))
        at += size
        i += 1
    rng.shuffle(pieces)
    r = _reassembler()
    outcomes = [_add(r, 5, offset, len(data), piece)[0] for offset, piece in pieces]
    assert outcomes[-1] is Outcome.COMPLETE and set(outcomes[:-1]) <= {Outcome.PENDING}
    assert r.partial_bytes == 0


def test_completed_message_is_not_delivered_twice():
    r = _reassembler()
    assert _add(r, 1, 0, 1, b'a')[0] is Outcome.COMPLETE
    assert _add(r, 1, 0, 1, b'a')[0] is Outcome.DUPLICATE_MESSAGE
    _add(r, 2, 0, 2, b'x')
    assert _add(r, 2, 0, 2, b'x')[0] is Outcome.DUPLICATE_CHUNK


def test_contradictory_pieces_are_refused():
    r = _reassembler()
    _add(r, 4, 0, 6, b'xx')
    assert _add(r, 4, 2, 5, b'xx')[0] is Outcome.CONTRADICTORY  # another total
    assert _add(r, 4, 2, 6, b'xx', topic=1)[0] is Outcome.CONTRADICTORY
    assert _add(r, 4, 2, 6, b'xx', flags=4)[0] is Outcome.CONTRADICTORY
    assert _add(r, 4, 1, 6, b'xx')[0] is Outcome.CONTRADICTORY  # overlaps the first
    assert _add(r, 4, 0, 6, b'xxx')[0] is Outcome.CONTRADICTORY  # same start, other size
    _add(r, 4, 4, 6, b'zz')
    assert _add(r, 4, 3, 6, b'yy')[0] is Outcome.CONTRADICTORY  # overlaps the last
    assert _add(r, 4, 5, 6, b'yy')[0] is Outcome.CONTRADICTORY  # past the end
    assert _add(r, 4, 2, 6, b'')[0] is Outcome.CONTRADICTORY  # empty piece
    assert r.partial_bytes == 4
    outcome, message = _add(r, 4, 2, 6, b'yy')
    assert outcome is Outcome.COMPLETE and message.data == b'xxyyzz'


def test_a_piece_inside_one_that_arrived_is_a_duplicate():
    # A rebuilt datagram's pieces (path MTU fell) after the original had arrived.
    r = _reassembler()
    _add(r, 4, 0, 10, b'abcdef')
    assert _add(r, 4, 0, 10, b'abc')[0] is Outcome.DUPLICATE_CHUNK   # same start, shorter
    assert _add(r, 4, 3, 10, b'def')[0] is Outcome.DUPLICATE_CHUNK   # the tail of it
    assert _add(r, 4, 2, 10, b'cd')[0] is Outcome.DUPLICATE_CHUNK    # the middle
    assert _add(r, 4, 5, 10, b'fg')[0] is Outcome.CONTRADICTORY      # reaches past it
    assert r.partial_bytes == 6
    outcome, message = _add(r, 4, 6, 10, b'ghij')
    assert outcome is Outcome.COMPLETE and message.data == b'abcdefghij'


def test_partial_messages_time_out_and_free_their_bytes():
    r = _reassembler(timeout_s=2.0)
    _add(r, 1, 0, 6, b'abc', 0.0)
    _add(r, 2, 0, 6, b'abc', 1.5)
    assert r.expire(1.9) == 0
    assert r.expire(2.0) == 1
    assert list(r.partial) == [2] and r.partial_bytes == 3


def test_partial_byte_budget_evicts_oldest():
    r = _reassembler(max_partial_bytes=10)
    for mid in range(1, 5):
        _add(r, mid, 0, 8, b'xxxx')
    assert r.partial_bytes <= 10 and 4 in r.partial and r.evicted == 2


def test_oversized_message_is_refused():
    r = _reassembler(max_message_bytes=5)
    assert _add(r, 1, 0, 6, b'123456')[0] is Outcome.TOO_LARGE
    assert _add(r, 2, 0, 6, b'123')[0] is Outcome.TOO_LARGE
    assert r.partial_bytes == 0 and not r.partial


def test_empty_message_completes_at_once():
    r = _reassembler()
    outcome, message = _add(r, 3, 0, 0, b'')
    assert outcome is Outcome.COMPLETE and message.data == b''


def test_random_interleaving_of_many_messages():
    seed = 77
    print('seed', seed)
    rng = random.Random(seed)
    msgs = {mid: rng.randbytes(rng.randint(0, 3000)) for mid in range(1, 60)}
    pieces = []
    for mid, data in msgs.items():
        spans = list(chunk_spans(len(data), rng.randint(50, 400)))
        pieces += [(mid, a, len(data), data[a:b]) for a, b in spans]
    rng.shuffle(pieces)
    r = _reassembler()
    got = {}
    for mid, offset, total, piece in pieces:
        outcome, message = _add(r, mid, offset, total, piece)
        if message is not None:
            assert mid not in got
            got[mid] = message.data
    assert got == msgs


def test_timeout_counts_from_the_last_chunk_and_restarts_on_request():
    r = _reassembler(timeout_s=2.0)
    _add(r, 1, 0, 9, b'abc', 0.0)
    _add(r, 1, 3, 9, b'abc', 1.9)
    assert r.expire(3.0) == 0
    r.restart_clocks(10.0)
    assert r.expire(11.9) == 0 and r.expire(12.0) == 1
