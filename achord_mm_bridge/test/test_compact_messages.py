"""Envelopes and Acks survive CDR -> compact -> CDR with every field, against rclpy's CDR."""

from achord_mm_bridge import cdr, compact_messages
from achord_mm_bridge.cdr import CdrError
from achord_msgs.msg import Ack, Envelope, SeqRange
from builtin_interfaces.msg import Time
from hypothesis import given, settings, strategies as st
import pytest
from rclpy.serialization import deserialize_message, serialize_message

names = st.text(st.characters(codec='utf-8', exclude_characters='\x00'), max_size=40)
u64 = st.integers(0, 2**64 - 1)
stamps = st.builds(Time, sec=st.integers(-2**31, 2**31 - 1), nanosec=st.integers(0, 2**32 - 1))

envelopes = st.builds(
    Envelope, source=names, destination=names, topic=names, type_name=names,
    data_class=st.integers(0, 255), seq=u64, codec=st.integers(0, 255),
    raw_size=st.integers(0, 2**32 - 1), payload=st.binary(max_size=300), stamp=stamps,
    epoch=u64, floor=u64, auth=st.binary(max_size=32))
acks = st.builds(
    Ack, source=names, destination=names, topic=names, cumulative=u64,
    ranges=st.lists(st.builds(SeqRange, first=u64, last=u64), max_size=8), stamp=stamps,
    epoch=u64, max_message_bytes=u64, auth=st.binary(max_size=32))


def _round_trip(msg, is_ack: bool):
    small = compact_messages.compact(serialize_message(msg), is_ack=is_ack)[1]
    data = compact_messages.expand(compact_messages.fields(small, is_ack=is_ack), is_ack=is_ack)
    return small, deserialize_message(data, type(msg))


@settings(max_examples=300, deadline=None)
@given(envelopes)
def test_envelope_survives_exactly(msg):
    _, back = _round_trip(msg, is_ack=False)
    assert back == msg


@settings(max_examples=300, deadline=None)
@given(acks)
def test_ack_survives_exactly(msg):
    _, back = _round_trip(msg, is_ack=True)
    assert back == msg


@settings(max_examples=100, deadline=None)
@given(envelopes)
def test_cdr_reader_and_writer_agree_with_rclpy(msg):
    data = cdr.write(cdr.ENVELOPE_FIELDS, cdr.read(cdr.ENVELOPE_FIELDS, serialize_message(msg)))
    assert deserialize_message(data, Envelope) == msg


def test_typical_envelope_is_much_smaller():
    msg = Envelope(source='spot1', destination='base', topic='telemetry',
                   type_name='std_msgs/msg/UInt8MultiArray', data_class=1, seq=12345,
                   raw_size=2100, payload=bytes(2048), stamp=Time(sec=1_800_000_000, nanosec=1),
                   epoch=2**63 + 5, floor=12300, auth=bytes(16))
    data = serialize_message(msg)
    route, small = compact_messages.compact(data, is_ack=False)
    overhead_cdr, overhead_compact = len(data) - 2048, len(small) - 2048
    assert overhead_compact <= 0.6 * overhead_cdr, (overhead_cdr, overhead_compact)
    assert route == ('spot1', 'base', 'telemetry', 1, 0)
    assert compact_messages.route(compact_messages.fields(small, is_ack=False)) == route


def test_ack_ranges_take_few_bytes():
    msg = Ack(source='base', destination='spot1', topic='telemetry', cumulative=100_000,
              ranges=[SeqRange(first=100_002 + 3 * i, last=100_003 + 3 * i) for i in range(20)],
              epoch=7, max_message_bytes=16 << 20, auth=bytes(16))
    data = serialize_message(msg)
    small = compact_messages.compact(data, is_ack=True)[1]
    assert len(small) < len(data) / 3, (len(data), len(small))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200), st.booleans())
def test_garbage_raises_cdr_error_only(data, is_ack):
    try:
        compact_messages.expand(compact_messages.fields(data, is_ack=is_ack), is_ack=is_ack)
    except CdrError:
        pass
    try:
        compact_messages.compact(data, is_ack=is_ack)
    except CdrError:
        pass


@settings(max_examples=200, deadline=None)
@given(envelopes, st.data())
def test_every_truncation_of_a_compact_envelope_is_refused(msg, data):
    small = compact_messages.compact(serialize_message(msg), is_ack=False)[1]
    # The payload is the rest of the message: only cuts before it can be told apart.
    header = len(small) - len(msg.payload)
    cut = data.draw(st.integers(0, header - 1))
    with pytest.raises(CdrError):
        compact_messages.fields(small[:cut], is_ack=False)


def test_refuses_xcdr2_and_truncated_cdr():
    raw = serialize_message(Envelope(source='spot1', destination='base', topic='t'))
    with pytest.raises(CdrError, match='XCDR1'):
        compact_messages.compact(b'\x00\x07\x00\x00' + raw[4:], is_ack=False)
    with pytest.raises(CdrError):
        compact_messages.compact(raw[:20], is_ack=False)
    with pytest.raises(CdrError, match='after the last field'):
        compact_messages.compact(raw + bytes(8), is_ack=False)


def test_values_cdr_cannot_hold_are_refused():
    small = compact_messages.compact(serialize_message(Envelope(raw_size=5)), is_ack=False)[1]
    values = compact_messages.fields(small, is_ack=False)
    values['raw_size'] = 2**32
    with pytest.raises(CdrError):
        compact_messages.expand(values, is_ack=False)
