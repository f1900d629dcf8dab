"""
Datagram layout of the bridge protocol, and a strict decoder for anything off the wire.

Every datagram is one fixed big-endian header, a payload and (when a key is configured) a
truncated HMAC tag over everything before it (with AEAD the whole datagram is sealed
instead). The header carries an explicit payload length so truncation and padding are caught
here, before any state is touched; every inconsistency raises a `FramingError` subclass whose
`counter` names the drop counter it feeds.

Version 3 (packing). DATA frames have a short header of their own; ACK, PROBE and
TIME_SENSITIVE frames keep the version 2 header unchanged.

Common header (36 bytes; ACK, PROBE, TIME_SENSITIVE): magic 2s, version B, flags B,
sender_id I, epoch Q, seq Q, msg_id I, chunk_index H, chunk_count H, topic_id H, payload_len H.
DATA header (26 bytes): magic 2s, version B, flags B, sender_id I, epoch Q, seq Q,
payload_len H.
flags: bits 0-1 frame type, bit 2 authenticated, bits 3-4 codec, bit 5 channel, 6-7 zero;
codec and channel are zero in every frame type (a DATA frame's messages carry their own).

A DATA payload is one or more *segments*, back to back, filling it exactly: each is a piece
(or the whole) of one message, so a datagram may carry the tail of one message and the start
of the next, or several small messages whole. A segment (`encode_segment_header`):
seg_flags B (bits 0-1 codec, bit 2 channel Envelope/Ack, 3-7 zero), msg_id I, topic_id H,
then three unsigned LEB128 varints (minimal, at most 5 bytes, < 2^32): total (the message's
size), offset (of this piece in the message) and length (of this piece), then `length`
bytes. A message's pieces never overlap; the message is complete when its pieces cover
[0, total). Strictness (`decode_segments`, `SegmentError`): no segment, a segment header or
piece overrunning the payload, reserved bits, overlong or oversized varints, an empty piece
of a non-empty message, a piece past its message's end, and one msg_id twice in a datagram.
The ARQ is per datagram: a retransmission repeats the datagram byte for byte, all its
segments included.

A PROBE payload (`encode_probe_body`) is the sender's ARQ base and the receiver's epoch
echoed (16 bytes: a session or keepalive probe), optionally followed by a path MTU part
(pmtu.py): probe id I, acknowledged probe id I, acknowledged size H, then, in a path MTU
probe only, zero padding to the size it tests. An empty or inconsistent path MTU part, or
padding that is not zeros, is contradictory.

A TIME_SENSITIVE frame is one whole sample, never retransmitted: seq is the sender's own
counter for such frames (a sliding replay window at the receiver), msg_id the sample's number
per (source, topic), topic_id the 16-bit CRC of the topic's type name (checked by receivers),
chunk 0 of 1, codec and channel zero. Its payload (`encode_ts_body`): the receiving bridge's
epoch echoed (a datagram recorded before that bridge restarted is refused), the source
bridge's epoch, the sample's age and lifespan in ms, then source, destination and topic
(each a length byte and UTF-8) and the sample's serialized bytes.
"""

from __future__ import annotations

import enum
import struct
from typing import NamedTuple

from achord_mm_bridge import varint

MAGIC = b'\xacH'
# 2: DATA frames carry Envelopes and Acks in their compact form (compact_messages.py).
# 3: DATA frames have their own short header and carry segments of several messages.
VERSION = 3
HEADER = struct.Struct('!2sBBIQQIHHHH')
HEADER_BYTES = HEADER.size
DATA_HEADER = struct.Struct('!2sBBIQQH')
DATA_HEADER_BYTES = DATA_HEADER.size
_PREFIX = struct.Struct('!2sBB')
TAG_BYTES = 16
MAX_DATAGRAM_BYTES = 65507
MAX_CHUNKS = 0xFFFF

FLAG_TYPE_MASK = 0x03
FLAG_AUTH = 0x04
FLAG_CODEC_SHIFT = 3
FLAG_CODEC_MASK = 0x18
FLAG_CHANNEL = 0x20
FLAG_RESERVED = 0xC0

ACK_FIXED = struct.Struct('!QQ')
PROBE_BODY = struct.Struct('!QQ')
# The path MTU part of a PROBE body (after PROBE_BODY): probe id, acknowledged probe id and
# the size it arrived with; a probe's padding (zeros) follows (decode_probe_body).
PMTU_FIXED = struct.Struct('!IIH')
# hop epoch, source epoch, age ms, lifespan ms, then the lengths of source, destination, topic
TS_FIXED = struct.Struct('!QQHHBBB')
MAX_TS_MS = 0xFFFF

# A DATA segment: seg_flags, msg_id, topic_id, then varints total, offset, length.
SEGMENT_FIXED = struct.Struct('!BIH')
SEG_CODEC_MASK = 0x03
SEG_CHANNEL = 0x04
SEG_RESERVED = 0xF8
MAX_SEGMENT_VARINT_BYTES = 5
MAX_SEGMENT_VALUE = 0xFFFFFFFF
#: The largest segment header (three 5-byte varints).
MAX_SEGMENT_HEADER_BYTES = SEGMENT_FIXED.size + 3 * MAX_SEGMENT_VARINT_BYTES


class FrameType(enum.IntEnum):
    """What a datagram carries."""

    DATA = 0
    ACK = 1
    PROBE = 2
    TIME_SENSITIVE = 3


class Channel(enum.IntEnum):
    """Which kind of bridge message a DATA frame belongs to (receivers publish by channel)."""

    ENVELOPE = 0
    ACK = 1


class FramingError(ValueError):
    """A datagram that is not a well-formed frame of this protocol version."""

    counter = 'malformed'


class TruncatedError(FramingError):
    """Shorter than its header and declared payload say."""

    counter = 'truncated'


class OversizedError(FramingError):
    """Longer than its header and declared payload say, or longer than allowed."""

    counter = 'oversized'


class BadMagicError(FramingError):
    """Not a bridge datagram at all."""

    counter = 'bad_magic'


class WrongVersionError(FramingError):
    """A bridge datagram of a protocol version this node does not speak."""

    counter = 'wrong_version'


class ContradictoryError(FramingError):
    """Fields that cannot all be true at once (chunk index >= count, reserved bits, ...)."""

    counter = 'contradictory'


class SegmentError(FramingError):
    """A DATA payload whose segments are not well formed (see the module docstring)."""

    counter = 'bad_segment'


class Header(NamedTuple):
    """Decoded header fields."""

    flags: int
    sender_id: int
    epoch: int
    seq: int
    msg_id: int
    chunk_index: int
    chunk_count: int
    topic_id: int
    payload_len: int

    @property
    def frame_type(self) -> FrameType:
        """Return the frame type from the flags."""
        return FrameType(self.flags & FLAG_TYPE_MASK)

    @property
    def codec(self) -> int:
        """Return the codec id (codecs.CODEC_*) of a DATA frame's message."""
        return (self.flags & FLAG_CODEC_MASK) >> FLAG_CODEC_SHIFT

    @property
    def channel(self) -> Channel:
        """Return the channel of a DATA frame's message."""
        return Channel.ACK if self.flags & FLAG_CHANNEL else Channel.ENVELOPE


def make_flags(frame_type: FrameType, *, authenticated: bool, codec: int = 0,
               channel: Channel = Channel.ENVELOPE) -> int:
    """Combine flag fields into the header byte."""
    if not 0 <= codec <= 3:
        raise ValueError(f'codec id {codec} does not fit the header (0..3)')
    flags = int(frame_type) | (codec << FLAG_CODEC_SHIFT)
    if authenticated:
        flags |= FLAG_AUTH
    if channel is Channel.ACK:
        flags |= FLAG_CHANNEL
    return flags


def pack_header(flags: int, sender_id: int, epoch: int, seq: int, msg_id: int,
                chunk_index: int, chunk_count: int, topic_id: int, payload_len: int) -> bytes:
    """Encode a header; the caller appends the payload and the tag."""
    return HEADER.pack(MAGIC, VERSION, flags, sender_id, epoch, seq, msg_id, chunk_index,
                       chunk_count, topic_id, payload_len)


def pack_data_header(flags: int, sender_id: int, epoch: int, seq: int,
                     payload_len: int) -> bytes:
    """Encode a DATA header; the caller appends the segments and the tag."""
    return DATA_HEADER.pack(MAGIC, VERSION, flags, sender_id, epoch, seq, payload_len)


def decode(datagram: bytes | memoryview, *, tag_bytes: int,
           max_datagram_bytes: int = MAX_DATAGRAM_BYTES,
           authenticated: bool | None = None) -> tuple[Header, memoryview, memoryview]:
    """
    Split a datagram into header, payload and tag, or raise a FramingError subclass.

    `tag_bytes` is what this node expects: TAG_BYTES with a key, 0 running open. The tag
    is returned unverified; checking it is auth's job. `authenticated` (default: a tag is
    expected) is what the authentication flag must say: an AEAD datagram, once decrypted,
    is authenticated without a tag of its own.
    """
    if authenticated is None:
        authenticated = tag_bytes > 0
    size = len(datagram)
    if size > max_datagram_bytes:
        raise OversizedError(f'datagram of {size} bytes exceeds {max_datagram_bytes}')
    if size < DATA_HEADER_BYTES:  # the shortest header
        raise TruncatedError(f'datagram of {size} bytes is shorter than the header')
    magic, version, flags = _PREFIX.unpack_from(datagram)
    if magic != MAGIC:
        raise BadMagicError(f'magic {magic!r} is not {MAGIC!r}')
    if version != VERSION:
        raise WrongVersionError(f'protocol version {version}, this node speaks {VERSION}')
    if flags & FLAG_RESERVED:
        raise ContradictoryError(f'reserved flag bits set in 0x{flags:02x}')
    if bool(flags & FLAG_AUTH) != authenticated:
        raise ContradictoryError('authentication flag does not match this node\'s key setup')
    frame_type = flags & FLAG_TYPE_MASK
    if flags & (FLAG_CODEC_MASK | FLAG_CHANNEL):
        raise ContradictoryError('codec or channel set in a frame header')
    if frame_type == FrameType.DATA:
        head_bytes = DATA_HEADER_BYTES
        _m, _v, _f, sender_id, epoch, seq, payload_len = DATA_HEADER.unpack_from(datagram)
        msg_id = chunk_index = chunk_count = topic_id = 0
    else:
        head_bytes = HEADER_BYTES
        if size < head_bytes:
            raise TruncatedError(f'datagram of {size} bytes is shorter than the header')
        (_m, _v, _f, sender_id, epoch, seq, msg_id, chunk_index, chunk_count, topic_id,
         payload_len) = HEADER.unpack_from(datagram)
    expected = head_bytes + payload_len + tag_bytes
    if size < expected:
        raise TruncatedError(f'datagram of {size} bytes, header says {expected}')
    if size > expected:
        raise OversizedError(f'datagram of {size} bytes, header says {expected}')
    if frame_type == FrameType.DATA:
        if payload_len == 0:
            raise SegmentError('DATA frame without a segment')
    elif frame_type == FrameType.ACK or frame_type == FrameType.PROBE:
        if msg_id or chunk_index or chunk_count or topic_id:
            raise ContradictoryError('control frame with message fields set')
        fixed = ACK_FIXED.size if frame_type == FrameType.ACK else PROBE_BODY.size
        if payload_len < fixed or (frame_type == FrameType.PROBE and payload_len != fixed
                                   and payload_len < fixed + PMTU_FIXED.size):
            raise ContradictoryError(f'control frame body of {payload_len} bytes')
    else:  # TIME_SENSITIVE: the two type bits allow no other value
        if chunk_index or chunk_count != 1:
            raise ContradictoryError('time-sensitive frame with chunk fields set')
        if payload_len < TS_FIXED.size:
            raise ContradictoryError(f'time-sensitive frame body of {payload_len} bytes')
    view = memoryview(datagram)
    end = head_bytes + payload_len
    header = Header(flags, sender_id, epoch, seq, msg_id, chunk_index, chunk_count, topic_id,
                    payload_len)
    return header, view[head_bytes:end], view[end:]


def segment_flags(codec: int, channel: Channel) -> int:
    """Combine a message's codec and channel into a segment's flag byte."""
    if not 0 <= codec <= SEG_CODEC_MASK:
        raise ValueError(f'codec id {codec} does not fit a segment (0..3)')
    return codec | (SEG_CHANNEL if channel is Channel.ACK else 0)


def segment_header_bytes(total: int, offset: int, length: int) -> int:
    """Return the size of a segment header for these values."""
    return SEGMENT_FIXED.size + varint.size(total) + varint.size(offset) + varint.size(length)


def encode_segment_header(seg_flags: int, msg_id: int, topic_id: int, total: int, offset: int,
                          length: int) -> bytes:
    """Encode a segment header; the piece (`length` bytes) follows it."""
    if seg_flags & SEG_RESERVED:
        raise ValueError(f'reserved segment flag bits in 0x{seg_flags:02x}')
    if not (offset >= 0 and length >= 0 and offset + length <= total <= MAX_SEGMENT_VALUE):
        raise ValueError(f'segment {offset}+{length} of {total} is impossible')
    if length == 0 and total != 0:
        raise ValueError('an empty piece of a non-empty message')
    out = bytearray(SEGMENT_FIXED.pack(seg_flags, msg_id, topic_id))
    varint.put(total, out)
    varint.put(offset, out)
    varint.put(length, out)
    return bytes(out)


class Segment(NamedTuple):
    """One piece of one message in a DATA payload."""

    flags: int
    msg_id: int
    topic_id: int
    total: int
    offset: int
    data: memoryview

    @property
    def codec(self) -> int:
        """Return the message's codec id (codecs.CODEC_*)."""
        return self.flags & SEG_CODEC_MASK

    @property
    def channel(self) -> Channel:
        """Return the message's channel."""
        return Channel.ACK if self.flags & SEG_CHANNEL else Channel.ENVELOPE


def _get_varint(view: memoryview, at: int, end: int) -> tuple[int, int]:
    try:
        value, at = varint.get(view, at, end, max_bytes=MAX_SEGMENT_VARINT_BYTES, minimal=True)
    except varint.VarintError as error:
        raise SegmentError(f'segment header: {error}') from None
    if value > MAX_SEGMENT_VALUE:
        raise SegmentError(f'segment value {value} out of range')
    return value, at


def decode_segments(payload: memoryview | bytes) -> list[Segment]:
    """Split a DATA payload into its segments, or raise SegmentError (strict: see module)."""
    view = memoryview(payload)
    end = len(view)
    if end == 0:
        raise SegmentError('DATA frame without a segment')
    at = 0
    fixed = SEGMENT_FIXED.size
    unpack = SEGMENT_FIXED.unpack_from
    segments: list[Segment] = []
    ids: set[int] = set()
    while at < end:
        if at + fixed > end:
            raise SegmentError('segment header overruns the payload')
        seg_flags, msg_id, topic_id = unpack(view, at)
        if seg_flags & SEG_RESERVED:
            raise SegmentError(f'reserved segment flag bits in 0x{seg_flags:02x}')
        total, at = _get_varint(view, at + fixed, end)
        offset, at = _get_varint(view, at, end)
        length, at = _get_varint(view, at, end)
        if length == 0 and total != 0:
            raise SegmentError('an empty piece of a non-empty message')
        if offset + length > total:
            raise SegmentError(f'piece {offset}+{length} past its message of {total} bytes')
        if at + length > end:
            raise SegmentError('segment piece overruns the payload')
        if msg_id in ids:
            raise SegmentError(f'message {msg_id} twice in one datagram')
        ids.add(msg_id)
        segments.append(Segment(seg_flags, msg_id, topic_id, total, offset,
                                view[at:at + length]))
        at += length
    return segments


def encode_ack_body(acked_epoch: int, cum: int, mask: int, max_bytes: int) -> bytes:
    """
    Encode a selective ACK: every seq < cum received, bit i of mask means cum + 1 + i.

    The bitmap is cut to `max_bytes`; a sender reads missing bits as not yet known.
    """
    length = min((mask.bit_length() + 7) // 8, max_bytes)
    if length * 8 < mask.bit_length():
        mask &= (1 << (length * 8)) - 1
    return ACK_FIXED.pack(acked_epoch, cum) + mask.to_bytes(length, 'little')


def decode_ack_body(body: memoryview | bytes) -> tuple[int, int, int]:
    """Return (acked_epoch, cum, mask) from an ACK payload."""
    acked_epoch, cum = ACK_FIXED.unpack_from(body)
    mask = int.from_bytes(body[ACK_FIXED.size:], 'little')
    return acked_epoch, cum, mask


class TsBody(NamedTuple):
    """The payload of a TIME_SENSITIVE frame."""

    hop_epoch: int
    source_epoch: int
    age_ms: int
    lifespan_ms: int
    source: str
    destination: str
    topic: str
    data: memoryview


def _ts_names(source: str, destination: str, topic: str) -> list[bytes]:
    names = [n.encode('utf-8') for n in (source, destination, topic)]
    for name in names:
        if not 0 < len(name) <= 255:
            raise ValueError(f'name {name!r} must be 1..255 bytes of UTF-8')
    return names


def ts_overhead_bytes(source: str, destination: str, topic: str) -> int:
    """Return the bytes a TIME_SENSITIVE body spends before the sample (ValueError if unfit)."""
    return TS_FIXED.size + sum(map(len, _ts_names(source, destination, topic)))


def encode_ts_body(hop_epoch: int, source_epoch: int, age_ms: int, lifespan_ms: int,
                   source: str, destination: str, topic: str,
                   data: bytes | memoryview) -> bytes:
    """Encode a TIME_SENSITIVE payload; ages and lifespans saturate at 65535 ms."""
    names = _ts_names(source, destination, topic)
    fixed = TS_FIXED.pack(hop_epoch, source_epoch, min(MAX_TS_MS, max(0, age_ms)),
                          min(MAX_TS_MS, max(0, lifespan_ms)), *(len(n) for n in names))
    return b''.join((fixed, *names, data))


def decode_ts_body(body: memoryview | bytes) -> TsBody:
    """Split a TIME_SENSITIVE payload, or raise ContradictoryError (names overrun, not UTF-8)."""
    if len(body) < TS_FIXED.size:
        raise ContradictoryError(f'time-sensitive frame body of {len(body)} bytes')
    hop_epoch, source_epoch, age_ms, lifespan_ms, *lengths = TS_FIXED.unpack_from(body)
    view = memoryview(body)
    at = TS_FIXED.size
    names = []
    for length in lengths:
        if length == 0 or at + length > len(view):
            raise ContradictoryError('time-sensitive frame names overrun its body')
        try:
            names.append(str(view[at:at + length], 'utf-8'))
        except UnicodeDecodeError:
            raise ContradictoryError('time-sensitive frame name is not UTF-8') from None
        at += length
    return TsBody(hop_epoch, source_epoch, age_ms, lifespan_ms, names[0], names[1], names[2],
                  view[at:])


class ProbeBody(NamedTuple):
    """The payload of a PROBE frame: session part, and the path MTU part (0: none)."""

    base: int
    echo: int
    probe_id: int = 0
    ack_id: int = 0
    ack_size: int = 0


def encode_probe_body(base: int, echo: int, *, probe_id: int = 0, ack_id: int = 0,
                      ack_size: int = 0, padding: int = 0) -> bytes:
    """
    Encode a PROBE payload: `base`, `echo`, then (path MTU) ids and `padding` zero bytes.

    A plain probe is PROBE_BODY alone. A path MTU probe carries its nonzero `probe_id` and
    is padded to the size it tests; an acknowledgement carries `ack_id` and `ack_size` (the
    probe's size as it arrived) and no padding.
    """
    head = PROBE_BODY.pack(base, echo)
    if not (probe_id or ack_id):
        if padding:
            raise ValueError('padding needs a path MTU probe id')
        return head
    if padding and not probe_id:
        raise ValueError('only a path MTU probe is padded')
    return head + PMTU_FIXED.pack(probe_id, ack_id, ack_size) + bytes(padding)


def decode_probe_body(body: memoryview | bytes) -> ProbeBody:
    """Split a PROBE payload, or raise ContradictoryError (a path MTU part that is not)."""
    base, echo = PROBE_BODY.unpack_from(body)
    if len(body) == PROBE_BODY.size:
        return ProbeBody(base, echo)
    if len(body) < PROBE_BODY.size + PMTU_FIXED.size:
        raise ContradictoryError(f'probe body of {len(body)} bytes')
    probe_id, ack_id, ack_size = PMTU_FIXED.unpack_from(body, PROBE_BODY.size)
    padding = memoryview(body)[PROBE_BODY.size + PMTU_FIXED.size:]
    if not (probe_id or ack_id) or (ack_id == 0) != (ack_size == 0):
        raise ContradictoryError('probe with an empty or inconsistent path MTU part')
    if padding and (not probe_id or bytes(padding).count(0) != len(padding)):
        raise ContradictoryError('probe padding that is not zeros of a path MTU probe')
    return ProbeBody(base, echo, probe_id, ack_id, ack_size)
