"""
Datagram layout of the bridge protocol, and a strict decoder for anything off the wire.

Every datagram is one fixed big-endian header, a payload and (when a key is configured) a
truncated HMAC tag. The header carries an explicit payload length so truncation and padding
are caught here, before any state is touched; every inconsistency raises a `FramingError`
subclass whose `counter` names the drop counter it feeds.

Header (36 bytes): magic 2s, version B, flags B, sender_id I, epoch Q, seq Q, msg_id I,
chunk_index H, chunk_count H, topic_id H, payload_len H.
flags: bits 0-1 frame type, bit 2 authenticated, bits 3-4 codec, bit 5 channel, 6-7 zero.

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

MAGIC = b'\xacH'
# 2: DATA frames carry Envelopes and Acks in their compact form (compact_messages.py).
VERSION = 2
HEADER = struct.Struct('!2sBBIQQIHHHH')
HEADER_BYTES = HEADER.size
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
# hop epoch, source epoch, age ms, lifespan ms, then the lengths of source, destination, topic
TS_FIXED = struct.Struct('!QQHHBBB')
MAX_TS_MS = 0xFFFF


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
    if size < HEADER_BYTES:
        raise TruncatedError(f'datagram of {size} bytes is shorter than the header')
    (magic, version, flags, sender_id, epoch, seq, msg_id, chunk_index, chunk_count,
     topic_id, payload_len) = HEADER.unpack_from(datagram)
    if magic != MAGIC:
        raise BadMagicError(f'magic {magic!r} is not {MAGIC!r}')
    if version != VERSION:
        raise WrongVersionError(f'protocol version {version}, this node speaks {VERSION}')
    if flags & FLAG_RESERVED:
        raise ContradictoryError(f'reserved flag bits set in 0x{flags:02x}')
    if bool(flags & FLAG_AUTH) != authenticated:
        raise ContradictoryError('authentication flag does not match this node\'s key setup')
    expected = HEADER_BYTES + payload_len + tag_bytes
    if size < expected:
        raise TruncatedError(f'datagram of {size} bytes, header says {expected}')
    if size > expected:
        raise OversizedError(f'datagram of {size} bytes, header says {expected}')
    frame_type = flags & FLAG_TYPE_MASK
    if frame_type == FrameType.DATA:
        if chunk_count == 0 or chunk_index >= chunk_count:
            raise ContradictoryError(f'chunk index {chunk_index} of count {chunk_count}')
    elif frame_type == FrameType.ACK or frame_type == FrameType.PROBE:
        message_bits = flags & (FLAG_CODEC_MASK | FLAG_CHANNEL)
        if msg_id or chunk_index or chunk_count or topic_id or message_bits:
            raise ContradictoryError('control frame with message fields set')
        fixed = ACK_FIXED.size if frame_type == FrameType.ACK else PROBE_BODY.size
        if payload_len < fixed or (frame_type == FrameType.PROBE and payload_len != fixed):
            raise ContradictoryError(f'control frame body of {payload_len} bytes')
    else:  # TIME_SENSITIVE: the two type bits allow no other value
        if chunk_index or chunk_count != 1 or flags & (FLAG_CODEC_MASK | FLAG_CHANNEL):
            raise ContradictoryError('time-sensitive frame with chunk, codec or channel set')
        if payload_len < TS_FIXED.size:
            raise ContradictoryError(f'time-sensitive frame body of {payload_len} bytes')
    view = memoryview(datagram)
    end = HEADER_BYTES + payload_len
    header = Header(flags, sender_id, epoch, seq, msg_id, chunk_index, chunk_count, topic_id,
                    payload_len)
    return header, view[HEADER_BYTES:end], view[end:]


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
