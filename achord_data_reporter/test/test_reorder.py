"""Receiver streams: exactly-once, key in order, mission-critical never blocked."""

import random

from achord_data_reporter.reorder import ReceiveStream, Verdict
from hypothesis import given, settings, strategies as st


def _arrivals(n: int, rng: random.Random) -> list[int]:
    """Every seq 1..n at least once, shuffled, with duplicates."""
    seqs = list(range(1, n + 1)) + [rng.randint(1, n) for _ in range(n // 2)]
    rng.shuffle(seqs)
    return seqs


@settings(max_examples=100, deadline=None, derandomize=True)
@given(n=st.integers(min_value=1, max_value=200), seed=st.integers(0, 2**32 - 1))
def test_key_data_is_delivered_once_in_order_whatever_the_arrival_order(n, seed):
    stream = ReceiveStream(ordered=True, window=1000)
    delivered = []
    for s in _arrivals(n, random.Random(seed)):
        _, out = stream.accept(s, f'm{s}'.encode())
        delivered.extend(out)
    assert [s for s, _ in delivered] == list(range(1, n + 1))
    assert all(p == f'm{s}'.encode() for s, p in delivered)
    assert not stream.held and stream.received.cumulative == n


@settings(max_examples=100, deadline=None, derandomize=True)
@given(n=st.integers(min_value=1, max_value=200), seed=st.integers(0, 2**32 - 1))
def test_mission_critical_is_delivered_once_on_arrival(n, seed):
    stream = ReceiveStream(ordered=False, window=1000)
    seen = set()
    for s in _arrivals(n, random.Random(seed)):
        verdict, out = stream.accept(s, b'x')
        if s in seen:
            assert verdict is Verdict.DUPLICATE and out == []
        else:
            assert verdict is Verdict.DELIVERED and [q for q, _ in out] == [s]
        seen.add(s)


def test_key_data_waits_for_missing_earlier_message():
    stream = ReceiveStream(ordered=True, window=100)
    assert stream.accept(2, b'b') == (Verdict.HELD, [])
    assert stream.accept(3, b'c') == (Verdict.HELD, [])
    assert stream.received.ranges() == [(2, 3)]
    assert stream.accept(1, b'a') == (Verdict.DELIVERED, [(1, b'a'), (2, b'b'), (3, b'c')])


def test_mission_critical_is_not_blocked_by_missing_earlier_message():
    stream = ReceiveStream(ordered=False, window=100)
    assert stream.accept(5, b'e') == (Verdict.DELIVERED, [(5, b'e')])
    assert stream.received.cumulative == 0 and stream.received.ranges() == [(5, 5)]


def test_far_out_of_window_and_zero_seqs_are_rejected():
    stream = ReceiveStream(ordered=True, window=10)
    assert stream.accept(11, b'x')[0] is Verdict.OUT_OF_WINDOW
    assert stream.accept(0, b'x')[0] is Verdict.INVALID_SEQ
    assert stream.accept(10, b'x')[0] is Verdict.HELD


def test_skip_marker_releases_held_key_data_past_a_shed_gap():
    stream = ReceiveStream(ordered=True, window=100)
    stream.accept(1, b'a')
    stream.accept(4, b'd')
    stream.accept(6, b'f')
    assert stream.skip_through(3) == [(4, b'd')]
    assert stream.received.cumulative == 4
    assert stream.accept(5, b'e') == (Verdict.DELIVERED, [(5, b'e'), (6, b'f')])
    assert stream.accept(2, b'b')[0] is Verdict.DUPLICATE
