"""Reports round-trip through JSON, streams pace themselves, the tally catches every fault."""

import bz2
import random

from achord_sim.tally import MissionTally, StreamTally
from achord_sim.traffic import decode, encode, Report, Stream
from hypothesis import given, strategies as st
import pytest


@given(robot=st.text(min_size=1, max_size=10), index=st.integers(0, 2**40),
       size=st.integers(0, 3000))
def test_report_survives_encoding_at_any_size(robot, index, size):
    report = Report(robot, 'telemetry', index, 12.5)
    for rng in (None, random.Random(index)):
        text = encode(report, size_bytes=size, rng=rng)
        assert decode(text) == report
        assert len(text) >= size


def test_random_padding_compresses_like_sensor_data_not_like_a_run_of_x():
    report = Report('spot1', 'telemetry', 1, 0.0)
    plain = encode(report, size_bytes=6000).encode()
    noisy = encode(report, size_bytes=6000, rng=random.Random(1)).encode()
    assert len(bz2.compress(plain)) < 200
    assert len(bz2.compress(noisy)) > 0.7 * len(noisy)


@pytest.mark.parametrize('text', ['', 'not json', '{"robot": "a"}', '[]',
                                  '{"robot":"a","topic":"t","index":-1,"stamp_s":0}',
                                  '{"robot":"a","topic":"t","index":1,"stamp_s":"NaN"}'])
def test_anything_else_is_rejected_with_a_reason(text):
    with pytest.raises(ValueError, match='not a mission report'):
        decode(text)


def test_stream_releases_what_is_due_and_stops_at_count():
    stream = Stream('telemetry', period_s=0.5, count=4)
    assert stream.due(-1.0, 0) == 0
    assert stream.due(0.0, 0) == 1
    assert stream.due(1.0, 1) == 2
    assert stream.due(100.0, 3) == 1
    assert stream.due(100.0, 4) == 0


def _tally():
    return MissionTally({('spot1', 'telemetry'): StreamTally(expected=3, ordered=True),
                         ('spot1', 'artifacts'): StreamTally(expected=2, ordered=False)})


def test_complete_exactly_once_delivery_is_ok_even_with_unordered_artifacts():
    tally = _tally()
    for i in range(3):
        tally.add(Report('spot1', 'telemetry', i, 0.0), 1.0)
    tally.add(Report('spot1', 'artifacts', 1, 0.0), 1.0)
    tally.add(Report('spot1', 'artifacts', 0, 0.0), 1.0)
    assert tally.complete and tally.ok


def test_key_data_out_of_order_fails():
    tally = _tally()
    for i in (0, 2, 1):
        tally.add(Report('spot1', 'telemetry', i, 0.0), 1.0)
    for i in (0, 1):
        tally.add(Report('spot1', 'artifacts', i, 0.0), 1.0)
    assert tally.complete and not tally.ok


def test_duplicates_missing_and_strangers_are_counted():
    tally = _tally()
    tally.add(Report('spot1', 'telemetry', 0, 0.0), 1.0)
    tally.add(Report('spot1', 'telemetry', 0, 0.0), 1.0)
    tally.add(Report('spot9', 'telemetry', 0, 0.0), 1.0)
    stream = tally.streams[('spot1', 'telemetry')]
    assert (stream.duplicates, stream.missing, tally.unexpected) == (1, 2, 1)
    assert not tally.complete and not tally.ok
    assert any('FAIL' in line for line in tally.report_lines())
