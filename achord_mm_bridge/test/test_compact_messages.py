"""Envelopes and Acks survive CDR -> compact -> CDR with every field, against rclpy's CDR."""

from achord_mm_bridge import cdr, compact_messages
from achord_mm_bridge.cdr import CdrError
from achord_mm_bridge.names import full_header, short_header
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
    _, names, small = compact_messages.compact(serialize_message(msg), is_ack=is_ack)
    data = compact_messages.expand(compact_messages.fields(small, is_ack=is_ack, names=names),
                                   is_ack=is_ack)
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
    route, names, small = compact_messages.compact(data, is_ack=False)
    # With the names in full (the name header's full form, names.py: ref, count, lengths).
    full = len(small) + len(full_header(names, 0))
    overhead_cdr, overhead_compact = len(data) - 2048, full - 2048
    # (2 bytes above protocol v4's compact form: the header's ref and count.)
    assert overhead_compact <= 0.6 * overhead_cdr + 2, (overhead_cdr, overhead_compact)
    assert route == ('spot1', 'base', 'telemetry', 1, 0)
    assert names == ('spot1', 'base', 'telemetry', 'std_msgs/msg/UInt8MultiArray')
    assert compact_messages.route(compact_messages.fields(small, is_ack=False,
                                                          names=names)) == route
    # By index (short form, one byte), the 50 bytes of names and their 6 bytes of ref, count
    # and lengths are gone: 2.5 % of a 2 KB message.
    assert full - len(small) == 2 + 4 + sum(len(name) for name in names) == 52
    assert len(short_header(0)) == 1


def test_names_are_one_per_name_field():
    _, names, small = compact_messages.compact(serialize_message(Ack(topic='t')), is_ack=True)
    assert names == ('', '', 't')
    with pytest.raises(CdrError, match='expected 3'):
        compact_messages.fields(small, is_ack=True, names=names + ('extra',))
    with pytest.raises(CdrError, match='expected 4'):
        compact_messages.fields(small, is_ack=False, names=names)


def test_ack_ranges_take_few_bytes():
    msg = Ack(source='base', destination='spot1', topic='telemetry', cumulative=100_000,
              ranges=[SeqRange(first=100_002 + 3 * i, last=100_003 + 3 * i) for i in range(20)],
              epoch=7, max_message_bytes=16 << 20, auth=bytes(16))
    data = serialize_message(msg)
    small = compact_messages.compact(data, is_ack=True)[2]
    assert len(small) < len(data) / 3, (len(data), len(small))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200), st.booleans())
def test_garbage_raises_cdr_error_only(data, is_ack):
    try:
        compact_messages.expand(compact_messages.fields(
            data, is_ack=is_ack, names=('s', 'd', 't', 'y')[:3 if is_ack else 4]),
            is_ack=is_ack)
    except CdrError:
        pass
    try:
        compact_messages.compact(data, is_ack=is_ack)
    except CdrError:
        pass


@settings(max_examples=200, deadline=None)
@given(envelopes, st.data())
def test_every_truncation_of_a_compact_envelope_is_refused(msg, data):
    _, names, small = compact_messages.compact(serialize_message(msg), is_ack=False)
    # The payload is the rest of the message: only cuts before it can be told apart.
    header = len(small) - len(msg.payload)
    cut = data.draw(st.integers(0, header - 1))
    with pytest.raises(CdrError):
        compact_messages.fields(small[:cut], is_ack=False, names=names)


def test_refuses_xcdr2_and_truncated_cdr():
    raw = serialize_message(Envelope(source='spot1', destination='base', topic='t'))
    with pytest.raises(CdrError, match='XCDR1'):
        compact_messages.compact(b'\x00\x07\x00\x00' + raw[4:], is_ack=False)
    with pytest.raises(CdrError):
        compact_messages.compact(raw[:20], is_ack=False)
    with pytest.raises(CdrError, match='after the last field'):
        compact_messages.compact(raw + bytes(8), is_ack=False)


def test_values_cdr_cannot_hold_are_refused():
    _, names, small = compact_messages.compact(serialize_message(Envelope(raw_size=5)),
                                               is_ack=False)
    values = compact_messages.fields(small, is_ack=False, names=names)
    values['raw_size'] = 2**32
    with pytest.raises(CdrError):
        compact_messages.expand(values, is_ack=False)
