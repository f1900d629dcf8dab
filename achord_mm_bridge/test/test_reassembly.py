"""Chunks reassemble in any order, once; partial messages time out and are freed."""

import random

from achord_mm_bridge.reassembly import chunk_count, chunk_spans, Outcome, Reassembler
from hypothesis import given, strategies as st


def _reassembler(**kw):
    args = dict(timeout_s=5.0, max_partial_bytes=10**6, max_message_bytes=10**6)
    args.update(kw)
    return Reassembler(**args)


@given(st.binary(max_size=5000), st.integers(1, 700), st.randoms(use_true_random=False))
def test_any_order_of_chunks_rebuilds_the_message(data, chunk, rng):
    spans = list(chunk_spans(len(data), chunk))
    assert len(spans) == chunk_count(len(data), chunk)
    order = list(range(len(spans)))
    rng.shuffle(order)
    r = _reassembler()
    results = [r.add(9, i, len(spans), 1, 0, data[spans[i][0]:spans[i][1]], 0.0)
               for i in order]
    assert [o for o, _ in results[:-1]] == [Outcome.PENDING] * (len(spans) - 1)
    outcome, message = results[-1]
    assert outcome is Outcome.COMPLETE and message.data == data
    assert r.partial_bytes == 0 and not r.partial


def test_completed_message_is_not_delivered_twice():
    r = _reassembler()
    assert r.add(1, 0, 1, 0, 0, b'a', 0.0)[0] is Outcome.COMPLETE
    assert r.add(1, 0, 1, 0, 0, b'a', 0.0)[0] is Outcome.DUPLICATE_MESSAGE
    r.add(2, 0, 2, 0, 0, b'x', 0.0)
    assert r.add(2, 0, 2, 0, 0, b'x', 0.0)[0] is Outcome.DUPLICATE_CHUNK


def test_contradictory_chunk_count_is_refused():
    r = _reassembler()
    r.add(4, 0, 3, 0, 0, b'xx', 0.0)
    assert r.add(4, 1, 5, 0, 0, b'xx', 0.0)[0] is Outcome.CONTRADICTORY
    assert r.add(4, 1, 3, 1, 0, b'xx', 0.0)[0] is Outcome.CONTRADICTORY


def test_partial_messages_time_out_and_free_their_bytes():
    r = _reassembler(timeout_s=2.0)
    r.add(1, 0, 2, 0, 0, b'abc', 0.0)
    r.add(2, 0, 2, 0, 0, b'abc', 1.5)
    assert r.expire(1.9) == 0
    assert r.expire(2.0) == 1
    assert list(r.partial) == [2] and r.partial_bytes == 3


def test_partial_byte_budget_evicts_oldest():
    r = _reassembler(max_partial_bytes=10)
    for mid in range(1, 5):
        r.add(mid, 0, 2, 0, 0, b'xxxx', 0.0)
    assert r.partial_bytes <= 10 and 4 in r.partial and r.evicted == 2


def test_oversized_message_is_refused():
    r = _reassembler(max_message_bytes=5)
    assert r.add(1, 0, 1, 0, 0, b'123456', 0.0)[0] is Outcome.TOO_LARGE
    r.add(2, 0, 2, 0, 0, b'123', 0.0)
    assert r.add(2, 1, 2, 0, 0, b'123', 0.0)[0] is Outcome.TOO_LARGE
    assert r.partial_bytes == 0


def test_random_interleaving_of_many_messages():
    seed = 77
    print('seed', seed)
    rng = random.Random(seed)
    msgs = {mid: rng.randbytes(rng.randint(0, 3000)) for mid in range(1, 60)}
    pieces = []
    for mid, data in msgs.items():
        spans = list(chunk_spans(len(data), 256))
        pieces += [(mid, i, len(spans), data[a:b]) for i, (a, b) in enumerate(spans)]
    rng.shuffle(pieces)
    r = _reassembler()
    got = {}
    for mid, i, n, chunk in pieces:
        outcome, message = r.add(mid, i, n, 0, 0, chunk, 0.0)
        if message is not None:
            assert mid not in got
            got[mid] = message.data
    assert got == msgs


def test_timeout_counts_from_the_last_chunk_and_restarts_on_request():
    r = _reassembler(timeout_s=2.0)
    r.add(1, 0, 3, 0, 0, b'abc', 0.0)
    r.add(1, 1, 3, 0, 0, b'abc', 1.9)
    assert r.expire(3.0) == 0
    r.restart_clocks(10.0)
    assert r.expire(11.9) == 0 and r.expire(12.0) == 1
