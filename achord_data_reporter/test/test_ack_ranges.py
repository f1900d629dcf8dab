"""SeqRangeSet behaves exactly like a plain set of integers, in its compact form."""

import random

from achord_data_reporter.ack_ranges import decode_ranges, encode_ranges, SeqRangeSet
from hypothesis import given, settings, strategies as st
import pytest


def _check_against(model: set, rs: SeqRangeSet, upto: int) -> None:
    cum = 0
    while cum + 1 in model:
        cum += 1
    assert rs.cumulative == cum
    assert set(rs) == {s for s in model if s > cum}
    for s in range(1, upto + 2):
        assert (s in rs) == (s in model)
    ranges = rs.ranges()
    for (a, b), (c, d) in zip(ranges, ranges[1:]):
        assert a <= b < c - 1 and c <= d
    assert all(a > cum + 1 for a, _ in ranges)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.integers(min_value=1, max_value=60), max_size=80))
def test_range_set_equals_a_plain_set(seqs):
    rs, model = SeqRangeSet(), set()
    for s in seqs:
        assert rs.add(s) == (s not in model)
        model.add(s)
        _check_against(model, rs, 60)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.lists(st.integers(min_value=1, max_value=60), max_size=40),
       st.integers(min_value=0, max_value=70))
def test_advance_to_marks_the_prefix_present(seqs, floor):
    rs, model = SeqRangeSet(), set()
    for s in seqs:
        rs.add(s)
        model.add(s)
    rs.advance_to(floor)
    model |= set(range(1, floor + 1))
    _check_against(model, rs, 80)


@pytest.mark.parametrize('seed', range(8))
def test_randomized_ranges_round_trip_through_text(seed):
    rng = random.Random(seed)
    rs = SeqRangeSet()
    for _ in range(500):
        rs.add(rng.randrange(1, 2000))
    again = SeqRangeSet(rs.cumulative, decode_ranges(encode_ranges(rs.ranges())))
    assert again.cumulative == rs.cumulative and again.ranges() == rs.ranges()
    assert len(rs.ranges(limit=3)) == min(3, len(rs.ranges()))


def test_corrupt_range_text_is_an_error():
    with pytest.raises(ValueError):
        decode_ranges('3-x')
