"""The datagram header decodes strictly: every malformed input raises its own error."""

import struct

from achord_mm_bridge import framing, varint
from achord_mm_bridge.auth import Authenticator
from achord_mm_bridge.framing import (
    Ack, AckError, BadMagicError, Channel, ContradictoryError, DATA_HEADER_BYTES, decode,
    decode_ack, decode_ack_frame, decode_data_payload, decode_probe, decode_segments,
    decode_ts_body, encode_ack, encode_probe, encode_segment_header, encode_ts_body, epoch_tag,
    expand_seq, FrameType, HEADER_BYTES, implicit, make_flags, MAX_SEQ, OversizedError,
    pack_header, pack_short_header, PROBE_HEADER_BYTES, ProbeError, SegmentError, TAG_BYTES,
    TruncatedError, WrongVersionError)
from hypothesis import given, strategies as st
import pytest

SEGMENT = encode_segment_header(0, 3, 11, 5, 0, 5) + b'hello'


def _data(payload=None, *, tag=b'T' * TAG_BYTES, flags=None):
    if payload is None:
        payload = encode_segment_header(1 | 4, 3, 11, 5, 0, 5) + b'hello'
    if flags is None:
        flags = make_flags(FrameType.DATA, authenticated=bool(tag))
    return pack_short_header(flags, 7, 99, 5) + payload + tag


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
    # DATA and ACK: the low 32 bits of epoch and seq; PROBE: the epoch whole.
    flags = make_flags(FrameType.DATA, authenticated=False)
    raw = pack_short_header(flags, sender, epoch, seq) + payload
    assert len(raw) == DATA_HEADER_BYTES + len(payload) == 16 + len(payload)
    header, body, tag = decode(raw, tag_bytes=0)
    assert (header.epoch, header.sender_id, header.seq) == (
        epoch_tag(epoch), sender, seq & 0xFFFFFFFF)
    assert header.payload_len == len(payload)
    assert bytes(body) == payload and len(tag) == 0
    probe = make_flags(FrameType.PROBE, authenticated=False)
    body = encode_probe(epoch, seq)
    raw = pack_short_header(probe, sender, epoch, seq) + body
    assert len(raw) == PROBE_HEADER_BYTES + len(body) == 24 + len(body)
    header, payload, _ = decode(raw, tag_bytes=0)
    assert (header.epoch, header.seq, bytes(payload)) == (epoch, seq, body)  # both whole


def test_truncated_datagram_is_refused():
    raw = _data()
    with pytest.raises(TruncatedError):  # not even room for the tag
        decode(raw[:DATA_HEADER_BYTES + TAG_BYTES - 1], tag_bytes=TAG_BYTES)
    with pytest.raises(TruncatedError):
        decode(raw[:DATA_HEADER_BYTES - 1], tag_bytes=TAG_BYTES)
    probe = pack_short_header(make_flags(FrameType.PROBE, authenticated=False), 1, 1, 1)
    with pytest.raises(TruncatedError):  # a DATA header's length, short of a PROBE's
        decode(probe[:DATA_HEADER_BYTES] + bytes(3), tag_bytes=0)
    ts = make_flags(FrameType.TIME_SENSITIVE, authenticated=False)
    with pytest.raises(TruncatedError):  # longer than the short header, shorter than its own
        decode(pack_header(ts, 1, 1, 1, 0, 0, 1, 0, 16)[:HEADER_BYTES - 1], tag_bytes=0)
    with pytest.raises(TruncatedError):  # the long header keeps its payload length
        decode(pack_header(ts, 1, 1, 1, 0, 0, 1, 0, 30) + bytes(29), tag_bytes=0)


@given(st.data())
def test_a_cut_or_padded_datagram_fails_its_tag(data):
    # The short header has no length: the tag (over the whole datagram) refuses a cut or a
    # padding, whatever the body decoders would make of what is left.
    auth = Authenticator(b'k' * 32)
    flags = make_flags(FrameType.DATA, authenticated=True)
    epoch, seq = data.draw(st.integers(0, 2**64 - 1)), data.draw(st.integers(0, 2**64 - 1))
    sealed = auth.seal(pack_short_header(flags, 7, epoch, seq) + SEGMENT + SEGMENT,
                       implicit(epoch, seq))
    assert auth.verify(sealed, implicit(epoch, seq))
    cut = data.draw(st.integers(1, len(sealed) - DATA_HEADER_BYTES))
    padding = data.draw(st.binary(min_size=1, max_size=64))
    for wrong in (sealed[:-cut], sealed + padding, sealed[:-cut] + padding[:cut]):
        if wrong == sealed:
            continue
        assert not auth.verify(wrong, implicit(epoch, seq))


def test_padded_and_oversized_datagrams_are_refused():
    ts = make_flags(FrameType.TIME_SENSITIVE, authenticated=False)
    with pytest.raises(OversizedError):  # the long header keeps its payload length
        decode(pack_header(ts, 1, 1, 1, 0, 0, 1, 0, 30) + bytes(31), tag_bytes=0)
    big = encode_segment_header(0, 1, 1, 3000, 0, 3000) + b'x' * 3000
    with pytest.raises(OversizedError):
        decode(_data(big), tag_bytes=TAG_BYTES, max_datagram_bytes=1500)


WINDOW = 65536  # peer_link.MAX_WINDOW: how far a receiver's window reaches past its cum


@given(st.integers(0, MAX_SEQ), st.integers(-(2**31) + 1, 2**31 - 1))
def test_a_seq_within_2_31_of_the_expected_point_expands_to_itself(expected, delta):
    seq = expected + delta
    if 0 <= seq <= MAX_SEQ:
        assert expand_seq(seq & 0xFFFFFFFF, expected) == seq


@given(st.integers(1, 2**31), st.integers(-WINDOW, WINDOW - 1), st.integers(1, 2**30))
def test_seq_expansion_across_the_2_32_boundary_and_at_the_window_edges(k, delta, behind):
    # Expected points at a multiple of 2^32 and a seq anywhere in the window around it (from
    # a retransmission of what is below cum to the window's far edge).
    for expected in (k << 32, (k << 32) - 1, (k << 32) + WINDOW, (k << 32) - WINDOW):
        seq = expected + delta
        assert expand_seq(seq & 0xFFFFFFFF, expected) == seq
        # What is older than the window (a replay) keeps its place behind the expected point.
        old = expected - WINDOW - behind
        assert expand_seq(old & 0xFFFFFFFF, expected) == old


def test_seq_expansion_stays_inside_the_64_bit_range():
    assert expand_seq(0xFFFFFFFF, 0) == 0xFFFFFFFF  # not -1
    assert expand_seq(0, 5) == 0
    assert expand_seq(0, MAX_SEQ) == MAX_SEQ - 0xFFFFFFFF  # not 2^64
    assert expand_seq(0xFFFFFFFF, MAX_SEQ) == MAX_SEQ
    # From 2^31 behind it is taken as ahead: the tag (over the full seq) refuses a replay.
    assert expand_seq(5, (5 + 2**31) + (1 << 32)) == 5 + (2 << 32)
    assert expand_seq(4, (5 + 2**31) + (1 << 32)) == 4 + (2 << 32)
    assert expand_seq(6, (5 + 2**31) + (1 << 32)) == 6 + (1 << 32)  # within 2^31: behind


def test_wrong_magic_and_version_are_refused():
    raw = bytearray(_data())
    raw[0] ^= 0xFF
    with pytest.raises(BadMagicError):
        decode(bytes(raw), tag_bytes=TAG_BYTES)
    raw = bytearray(_data())
    raw[2] = framing.VERSION - 1  # version 5: the 26-byte short header
    with pytest.raises(WrongVersionError) as info:
        decode(bytes(raw), tag_bytes=TAG_BYTES)
    assert info.value.counter == 'wrong_version'
    # A version-5 DATA frame as it was: epoch Q, seq Q, payload length H.
    flags = make_flags(FrameType.DATA, authenticated=True)
    v5 = struct.pack('!2sBBIQQH', framing.MAGIC, 5, flags, 7, 99, 5, len(SEGMENT)) + SEGMENT
    with pytest.raises(WrongVersionError):
        decode(v5 + b'T' * TAG_BYTES, tag_bytes=TAG_BYTES)


def test_the_names_lost_flag_rides_only_on_acks():
    ack = encode_ack(1, 2, 0, 0.0)
    lost = framing.FLAG_NAMES_LOST
    frame = make_flags(FrameType.ACK, authenticated=True) | lost
    header, _, _ = decode(pack_short_header(frame, 7, 99, 5) + ack + b'T' * TAG_BYTES,
                          tag_bytes=TAG_BYTES)
    assert header.flags & lost
    piggyback = make_flags(FrameType.DATA, authenticated=True, carries_ack=True) | lost
    assert decode(_data(ack + SEGMENT, flags=piggyback), tag_bytes=TAG_BYTES)[0].flags & lost
    for flags in (make_flags(FrameType.DATA, authenticated=True) | lost,
                  make_flags(FrameType.PROBE, authenticated=True) | lost):
        with pytest.raises(ContradictoryError, match='names-lost'):
            decode(_data(flags=flags), tag_bytes=TAG_BYTES)


def test_contradictory_fields_are_refused():
    with pytest.raises(ContradictoryError):
        decode(_data(flags=0x84), tag_bytes=TAG_BYTES)  # bit 7 without an ACK
    with pytest.raises(ContradictoryError):
        decode(_data(tag=b''), tag_bytes=TAG_BYTES)  # unauthenticated frame, keyed node
    data_codec = make_flags(FrameType.DATA, authenticated=True, codec=1)
    with pytest.raises(ContradictoryError):  # codec travels per message, in its segments
        decode(_data(flags=data_codec), tag_bytes=TAG_BYTES)
    with pytest.raises(framing.SegmentError):
        decode(_data(b''), tag_bytes=TAG_BYTES)  # DATA without a segment
    ack = make_flags(FrameType.ACK, authenticated=False)
    body = encode_ack(5, 1, 0, 0.0)
    with pytest.raises(ContradictoryError):  # only DATA carries a piggybacked ACK
        decode(pack_short_header(ack | framing.FLAG_ACK, 1, 1, 1) + body, tag_bytes=0)
    short_ack = pack_short_header(ack, 1, 1, 1) + bytes(4)
    with pytest.raises(AckError) as info:
        decode(short_ack, tag_bytes=0)
    assert info.value.counter == 'bad_ack'
    probe = make_flags(FrameType.PROBE, authenticated=False)
    with pytest.raises(ProbeError) as info:
        decode(pack_short_header(probe, 1, 1, 1) + bytes(8), tag_bytes=0)
    assert info.value.counter == 'bad_probe'
    unknown = pack_header(3, 1, 1, 1, 0, 0, 0, 0, 0)
    with pytest.raises(ContradictoryError):
        decode(unknown, tag_bytes=0)


@given(st.binary(max_size=300))
def test_random_bytes_never_raise_anything_but_framing_errors(raw):
    try:
        decode(raw, tag_bytes=TAG_BYTES)
    except framing.FramingError:
        pass


@given(st.integers(0, 2**64 - 1), st.integers(0, 2**64 - 1), st.integers(0, 2**4000),
       st.floats(0, 1e4, allow_nan=False))
def test_ack_body_round_trips(epoch, cum, mask, delay_s):
    body = encode_ack(epoch, cum, mask, delay_s, max_mask_bytes=300)
    ack = decode_ack_frame(body)
    assert (ack.epoch_tag, ack.cum) == (epoch_tag(epoch), cum)
    assert ack.mask == mask & ((1 << 2400) - 1)
    assert ack.delay_us == min(framing.MAX_ACK_DELAY_US, round(delay_s * 1e6))


def test_a_typical_ack_is_ten_bytes_and_its_frame_has_the_short_header():
    body = encode_ack(2**62 + 7, 3000, 0b1011, 0.0042)
    assert len(body) == 4 + 2 + 2 + 1 + 1
    assert decode_ack_frame(body) == Ack(epoch_tag(2**62 + 7), 3000, 0b1011, 4200)
    flags = make_flags(FrameType.ACK, authenticated=True)
    raw = pack_short_header(flags, 7, 99, 12) + body + b'T' * TAG_BYTES
    header, payload, _ = decode(raw, tag_bytes=TAG_BYTES)
    assert header.frame_type is FrameType.ACK and header.seq == 12
    assert len(raw) == DATA_HEADER_BYTES + 10 + TAG_BYTES


def _varints(*values):
    out = bytearray()
    for v in values:
        varint.put(v, out)
    return bytes(out)


EPOCH = b'\0\0\0\5'


@pytest.mark.parametrize('body, why', [
    (EPOCH + b'\x80', 'truncated varint'),
    (EPOCH + b'\x81\x00' + _varints(0, 0), 'overlong cum'),
    (EPOCH + _varints(1) + b'\x80\x00' + _varints(0), 'overlong delay'),
    (EPOCH + _varints(2**64) + _varints(0, 0), 'cum past 2^64 - 1'),
    (EPOCH + _varints(1, 2**32, 0), 'delay past 2^32 - 1'),
    (EPOCH + b'\x80' * 10 + b'\x01' + _varints(0, 0), 'cum varint of 11 bytes'),
    (EPOCH + _varints(1, 0, 8193) + b'\x01' * 8193, 'bitmap longer than the window'),
    (EPOCH + _varints(1, 0, 2) + b'\x01', 'bitmap overruns the body'),
    (EPOCH + _varints(1, 0, 2) + b'\x01\x00', 'bitmap with a zero last byte'),
    (EPOCH + _varints(1, 0, 0) + b'x', 'a byte after the body'),
    (EPOCH + _varints(1, 0), 'no bitmap length'),
])
def test_malformed_ack_bodies_are_refused(body, why):
    with pytest.raises(AckError):
        decode_ack_frame(body)


@given(st.binary(max_size=64))
def test_random_ack_bodies_raise_only_ack_errors(raw):
    try:
        ack, end = decode_ack(raw)
    except AckError:
        return
    assert end <= len(raw) and ack.mask.bit_length() <= 8 * framing.MAX_ACK_MASK_BYTES
    assert encode_ack(ack.epoch_tag, ack.cum, ack.mask, ack.delay_s) == bytes(raw[:end])


def _piggybacked(ack: bytes, segments: bytes):
    flags = make_flags(FrameType.DATA, authenticated=False, carries_ack=True)
    return pack_short_header(flags, 7, 99, 5) + ack + segments


def test_a_data_frame_carries_an_ack_in_front_of_its_segments():
    ack = encode_ack(99, 41, 0b101, 0.003)
    header, payload, _ = decode(_piggybacked(ack, SEGMENT), tag_bytes=0)
    assert header.carries_ack
    got, segments = decode_data_payload(header, payload)
    assert got == Ack(99, 41, 0b101, 3000)
    assert [bytes(s.data) for s in segments] == [b'hello']
    plain, _, _ = decode(_data(SEGMENT, tag=b''), tag_bytes=0)
    assert decode_data_payload(plain, _data(SEGMENT, tag=b'')[DATA_HEADER_BYTES:])[0] is None
    with pytest.raises(ValueError):
        make_flags(FrameType.ACK, authenticated=False, carries_ack=True)


def test_a_piggybacked_ack_needs_a_segment_and_well_formed_bytes():
    ack = encode_ack(99, 41, 0b101, 0.003)
    header, payload, _ = decode(_piggybacked(ack, b''), tag_bytes=0)
    with pytest.raises(AckError):  # an ACK alone goes in an ACK frame
        decode_data_payload(header, payload)
    header, payload, _ = decode(_piggybacked(ack[:-1], SEGMENT), tag_bytes=0)
    with pytest.raises(framing.FramingError):  # the bitmap eats the segment's first byte
        decode_data_payload(header, payload)
    header, payload, _ = decode(_piggybacked(ack, SEGMENT[:-1]), tag_bytes=0)
    with pytest.raises(SegmentError):
        decode_data_payload(header, payload)


@given(st.binary(max_size=200))
def test_random_piggybacked_payloads_raise_only_framing_errors(raw):
    header, payload, _ = decode(_piggybacked(b'', raw or b'x'), tag_bytes=0)
    try:
        decode_data_payload(header, payload)
    except framing.FramingError:
        pass


@given(st.integers(0, 2**64 - 1), st.integers(0, 2**64 - 1))
def test_probe_body_round_trips(echo, base):
    assert decode_probe(encode_probe(echo, base))[:2] == (echo, base)


def test_malformed_probe_bodies_are_refused():
    good = encode_probe(5, 300)
    assert len(good) == 8 + 2
    for body in (good[:8], good[:-1], good + b'\0', bytes(8) + b'\x80\x00',
                 bytes(8) + _varints(2**64)):
        with pytest.raises(ProbeError):
            decode_probe(body)


@given(st.binary(max_size=40))
def test_random_probe_bodies_raise_only_probe_errors(raw):
    try:
        decode_probe(raw)
    except ProbeError:
        pass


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
    return pack_short_header(flags, 7, 99, 5) + body + b'T' * TAG_BYTES


def test_probe_bodies_round_trip_plain_padded_and_acknowledging():
    from achord_mm_bridge.framing import ProbeBody
    plain = encode_probe(3, 4)
    assert len(plain) == 8 + 1
    padded = encode_probe(3, 4, probe_id=9, body_bytes=1000)
    ack = encode_probe(3, 4, ack_id=9, ack_size=1472)
    for body, expected in ((plain, ProbeBody(3, 4)), (padded, ProbeBody(3, 4, 9, 0, 0)),
                           (ack, ProbeBody(3, 4, 0, 9, 1472))):
        _header, payload, _tag = decode(_probe(body), tag_bytes=TAG_BYTES)
        assert decode_probe(payload) == expected
    assert len(_probe(padded)) == PROBE_HEADER_BYTES + 1000 + TAG_BYTES
    with pytest.raises(ValueError):
        encode_probe(3, 4, probe_id=9, body_bytes=5)  # below the unpadded body


_HEAD = encode_probe(3, 4)


@pytest.mark.parametrize('body', [
    _HEAD + bytes(3),                                            # between the forms
    _HEAD + framing.PMTU_FIXED.pack(0, 0, 0),                    # empty MTU part
    _HEAD + framing.PMTU_FIXED.pack(0, 9, 0),                    # ack without size
    _HEAD + framing.PMTU_FIXED.pack(0, 9, 99) + b'\0',           # padded ack
    _HEAD + framing.PMTU_FIXED.pack(9, 0, 0) + b'\0x',           # not zeros
])
def test_malformed_path_mtu_probe_bodies_are_refused(body):
    with pytest.raises(ProbeError):
        _header, payload, _tag = decode(_probe(body), tag_bytes=TAG_BYTES)
        decode_probe(payload)
