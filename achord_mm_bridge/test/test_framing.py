"""The datagram header decodes strictly: every malformed input raises its own error."""

from achord_mm_bridge import framing
from achord_mm_bridge.framing import (
    BadMagicError, Channel, ContradictoryError, DATA_HEADER_BYTES, decode, decode_ack_body,
    decode_segments, decode_ts_body, encode_ack_body, encode_segment_header, encode_ts_body,
    FrameType, HEADER_BYTES, make_flags, OversizedError, pack_data_header, pack_header,
    TAG_BYTES, TruncatedError, WrongVersionError)
from hypothesis import given, strategies as st
import pytest


def _data(payload=None, *, tag=b'T' * TAG_BYTES, flags=None):
    if payload is None:
        payload = encode_segment_header(1 | 4, 3, 11, 5, 0, 5) + b'hello'
    if flags is None:
        flags = make_flags(FrameType.DATA, authenticated=bool(tag))
    return pack_data_header(flags, 7, 99, 5, len(payload)) + payload + tag


def test_data_frame_round_trips():
    header, payload, tag = decode(_data(), tag_bytes=TAG_BYTES)
    assert (header.sender_id, header.epoch, header.seq) == (7, 99, 5)
    assert header.frame_type is FrameType.DATA and len(_data()) == DATA_HEADER_BYTES + 10 + 5 + 16
    assert bytes(tag) == b'T' * TAG_BYTES
    [segment] = decode_segments(payload)
    assert (segment.msg_id, segment.topic_id, segment.total, segment.offset) == (3, 11, 5, 0)
    assert segment.codec == 1 and segment.channel is Channel.ACK
    assert bytes(segment.data) == b'hello'


@given(st.binary(min_size=1, max_size=2000), st.integers(0, 2**64 - 1),
       st.integers(0, 2**32 - 1), st.integers(0, 2**64 - 1))
def test_any_valid_header_round_trips(payload, epoch, sender, seq):
    flags = make_flags(FrameType.DATA, authenticated=False)
    raw = pack_data_header(flags, sender, epoch, seq, len(payload)) + payload
    header, body, tag = decode(raw, tag_bytes=0)
    assert (header.epoch, header.sender_id, header.seq) == (epoch, sender, seq)
    assert bytes(body) == payload and len(tag) == 0


def test_truncated_datagram_is_refused():
    raw = _data()
    with pytest.raises(TruncatedError):
        decode(raw[:-1], tag_bytes=TAG_BYTES)
    with pytest.raises(TruncatedError):
        decode(raw[:DATA_HEADER_BYTES - 1], tag_bytes=TAG_BYTES)
    ack = make_flags(FrameType.ACK, authenticated=False)
    with pytest.raises(TruncatedError):  # longer than a DATA header, shorter than its own
        decode(pack_header(ack, 1, 1, 1, 0, 0, 0, 0, 16)[:HEADER_BYTES - 1], tag_bytes=0)


def test_padded_and_oversized_datagrams_are_refused():
    with pytest.raises(OversizedError):
        decode(_data() + b'x', tag_bytes=TAG_BYTES)
    big = encode_segment_header(0, 1, 1, 3000, 0, 3000) + b'x' * 3000
    with pytest.raises(OversizedError):
        decode(_data(big), tag_bytes=TAG_BYTES, max_datagram_bytes=1500)


def test_wrong_magic_and_version_are_refused():
    raw = bytearray(_data())
    raw[0] ^= 0xFF
    with pytest.raises(BadMagicError):
        decode(bytes(raw), tag_bytes=TAG_BYTES)
    raw = bytearray(_data())
    raw[2] = framing.VERSION - 1  # version 2: one chunk per DATA datagram, 36-byte header
    with pytest.raises(WrongVersionError) as info:
        decode(bytes(raw), tag_bytes=TAG_BYTES)
    assert info.value.counter == 'wrong_version'


def test_contradictory_fields_are_refused():
    with pytest.raises(ContradictoryError):
        decode(_data(flags=0xC4), tag_bytes=TAG_BYTES)
    with pytest.raises(ContradictoryError):
        decode(_data(tag=b''), tag_bytes=TAG_BYTES)  # unauthenticated frame, keyed node
    data_codec = make_flags(FrameType.DATA, authenticated=True, codec=1)
    with pytest.raises(ContradictoryError):  # codec travels per message, in its segments
        decode(_data(flags=data_codec), tag_bytes=TAG_BYTES)
    with pytest.raises(framing.SegmentError):
        decode(_data(b''), tag_bytes=TAG_BYTES)  # DATA without a segment
    ack = make_flags(FrameType.ACK, authenticated=False)
    bad_ack = pack_header(ack, 1, 1, 1, 9, 0, 0, 0, 16) + bytes(16)
    with pytest.raises(ContradictoryError):
        decode(bad_ack, tag_bytes=0)
    short_ack = pack_header(ack, 1, 1, 1, 0, 0, 0, 0, 4) + bytes(4)
    with pytest.raises(ContradictoryError):
        decode(short_ack, tag_bytes=0)
    unknown = pack_header(3, 1, 1, 1, 0, 0, 0, 0, 0)
    with pytest.raises(ContradictoryError):
        decode(unknown, tag_bytes=0)


@given(st.binary(max_size=300))
def test_random_bytes_never_raise_anything_but_framing_errors(raw):
    try:
        decode(raw, tag_bytes=TAG_BYTES)
    except framing.FramingError:
        pass


@given(st.integers(0, 2**64 - 1), st.integers(0, 2**63), st.integers(0, 2**4000))
def test_ack_body_round_trips(epoch, cum, mask):
    body = encode_ack_body(epoch, cum, mask, max_bytes=1000)
    got_epoch, got_cum, got_mask = decode_ack_body(body)
    assert (got_epoch, got_cum) == (epoch, cum)
    assert got_mask == mask & ((1 << 8000) - 1)


def _ts_frame(*, index: int = 0, count: int = 1, flags_extra: int = 0,
              body: bytes | None = None):
    if body is None:
        body = encode_ts_body(7, 9, 12, 500, 'spot1', 'base', 'pose', b'x')
    flags = make_flags(FrameType.TIME_SENSITIVE, authenticated=False) | flags_extra
    return pack_header(flags, 1, 1, 1, 4, index, count, 0, len(body)) + body


def test_time_sensitive_frame_round_trips():
    header, payload, _ = decode(_ts_frame(), tag_bytes=0)
    assert header.frame_type is FrameType.TIME_SENSITIVE and header.msg_id == 4
    body = decode_ts_body(payload)
    assert (body.hop_epoch, body.source_epoch, body.age_ms, body.lifespan_ms) == (7, 9, 12, 500)
    assert (body.source, body.destination, body.topic, bytes(body.data)) == (
        'spot1', 'base', 'pose', b'x')


def test_time_sensitive_frames_are_one_whole_sample_without_codec_or_channel():
    for raw in (_ts_frame(index=1, count=2), _ts_frame(count=2),
                _ts_frame(flags_extra=framing.FLAG_CHANNEL),
                _ts_frame(flags_extra=1 << framing.FLAG_CODEC_SHIFT),
                _ts_frame(body=bytes(framing.TS_FIXED.size - 1))):
        with pytest.raises(ContradictoryError):
            decode(raw, tag_bytes=0)


def test_time_sensitive_body_with_names_overrunning_it_is_contradictory():
    good = encode_ts_body(1, 1, 0, 500, 'spot1', 'base', 'pose', b'')
    for body in (good[:-1], good[:framing.TS_FIXED.size] + b'\xff' * 12,
                 framing.TS_FIXED.pack(1, 1, 0, 500, 0, 4, 4) + b'basepose'):
        with pytest.raises(ContradictoryError):
            decode_ts_body(body)


def test_time_sensitive_ages_saturate_and_names_must_fit():
    body = decode_ts_body(encode_ts_body(1, 1, 10**6, 10**6, 'a', 'b', 'c', b''))
    assert body.age_ms == body.lifespan_ms == framing.MAX_TS_MS
    with pytest.raises(ValueError):
        encode_ts_body(1, 1, 0, 0, '', 'b', 'c', b'')


@given(st.binary(max_size=80))
def test_random_time_sensitive_bodies_never_raise_anything_but_framing_errors(raw):
    try:
        decode_ts_body(framing.TS_FIXED.pack(1, 2, 3, 4, 5, 6, 7) + raw)
    except framing.FramingError:
        pass


def _probe(body):
    flags = make_flags(FrameType.PROBE, authenticated=True)
    return pack_header(flags, 7, 99, 5, 0, 0, 0, 0, len(body)) + body + b'T' * TAG_BYTES


def test_probe_bodies_round_trip_plain_padded_and_acknowledging():
    from achord_mm_bridge.framing import decode_probe_body, encode_probe_body, ProbeBody
    plain = encode_probe_body(3, 4)
    assert len(plain) == framing.PROBE_BODY.size
    padded = encode_probe_body(3, 4, probe_id=9, padding=1000)
    ack = encode_probe_body(3, 4, ack_id=9, ack_size=1472)
    for body, expected in ((plain, ProbeBody(3, 4)), (padded, ProbeBody(3, 4, 9, 0, 0)),
                           (ack, ProbeBody(3, 4, 0, 9, 1472))):
        _header, payload, _tag = decode(_probe(body), tag_bytes=TAG_BYTES)
        assert decode_probe_body(payload) == expected
    assert len(_probe(padded)) == HEADER_BYTES + 16 + framing.PMTU_FIXED.size + 1000 + TAG_BYTES


@pytest.mark.parametrize('body', [
    bytes(framing.PROBE_BODY.size + 3),                                      # between the forms
    framing.PROBE_BODY.pack(3, 4) + framing.PMTU_FIXED.pack(0, 0, 0),       # empty MTU part
    framing.PROBE_BODY.pack(3, 4) + framing.PMTU_FIXED.pack(0, 9, 0),       # ack without size
    framing.PROBE_BODY.pack(3, 4) + framing.PMTU_FIXED.pack(0, 9, 99) + b'\0',  # padded ack
    framing.PROBE_BODY.pack(3, 4) + framing.PMTU_FIXED.pack(9, 0, 0) + b'\0x',  # not zeros
])
def test_malformed_probe_bodies_are_contradictory(body):
    from achord_mm_bridge.framing import decode_probe_body
    with pytest.raises(ContradictoryError):
        _header, payload, _tag = decode(_probe(body), tag_bytes=TAG_BYTES)
        decode_probe_body(payload)
