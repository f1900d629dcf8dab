"""
Datagram layout of the bridge protocol, and a strict decoder for anything off the wire.

Every datagram is one fixed big-endian header, a payload and (when a key is configured) a
truncated HMAC tag (with AEAD the whole datagram is sealed instead). The short header
carries no length: the payload is what lies between header and tag. The tag is computed
over the datagram's full 64-bit epoch and sequence number (`implicit`, 16 bytes that never
go on the wire), then the whole datagram, so a truncated or padded datagram (its last 16
bytes are not its tag) and one whose truncated fields (below) expand to anything but the
values it was sent with fail the tag. With AEAD the AEAD tag covers the datagram but not
those 16 bytes (it is opened before its sender is known), and running open there is no tag:
there the expansion alone stands (exact for a replay less than 2^31 seqs old; an earlier
epoch with the same low 32 bits would be taken for the current one). Every inconsistency
raises a `FramingError` subclass whose `counter` names the drop counter it feeds.

Version 3 (packing) gave DATA frames a short header of their own. Version 4 (hop ACKs): ACK
and PROBE frames take the short header too, their bodies are compact (varints), and a DATA
frame may carry an ACK for the other direction in front of its segments (flag bit 6), so a
peer with data to send sends no ACK frame of its own. TIME_SENSITIVE frames keep the long
header. Version 5 (name dictionary): the bytes of every message that DATA segments carry
start with a name header (names.py: the message's names in full, or an index the next hop
was seen to hold), followed by the message's compact form (compact_messages.py) without
those names; segments and frames are as in version 4 but for flag bit 7 (names lost, on
ACKs). Version 6 (short header of 16 bytes, was 26): no payload length, a 32-bit sequence
number, and in DATA and ACK frames a 32-bit epoch tag. A version-5 datagram is refused.

Short header of DATA and ACK (16 bytes): magic 2s, version B, flags B, sender_id I,
epoch_tag I, seq I. Of PROBE (24 bytes): magic 2s, version B, flags B, sender_id I, epoch Q,
seq Q. For DATA, seq is the ARQ sequence number; for ACK and PROBE the sender's control
counter (a sliding replay window at the receiver); both are 64-bit counters of which DATA and
ACK frames send the low 32 bits: the receiver takes the 64-bit value nearest its expected
point (`expand_seq`: the ARQ window's cumulative point, the control window's highest id + 1),
which is exact while the sender is within 2^31 of it (the ARQ window is at most 65536,
peer_link), and the tag refuses anything else. A PROBE carries the control counter whole:
the counter runs on across the peer's restarts, and a restarted peer has no expected point
for it until a PROBE gives one. epoch_tag is the low 32 bits of the sender's epoch
(`epoch_tag`, as ACK bodies echo it): a receiver takes a DATA or ACK frame only when it
is its peer's current epoch's, learnt from that peer's PROBE (or TIME_SENSITIVE) frames,
which carry the epoch whole, and verifies it with that full epoch (so an earlier epoch with
the same low bits fails the tag); a PROBE opens every session, so no DATA or ACK needs an
epoch its receiver has not seen whole.
Long header (36 bytes; TIME_SENSITIVE): magic 2s, version B, flags B, sender_id I, epoch Q,
seq Q, msg_id I, chunk_index H, chunk_count H, topic_id H, payload_len H (explicit, and the
datagram must be exactly header, payload and tag).
flags: bits 0-1 frame type, bit 2 authenticated, bits 3-4 codec, bit 5 channel, bit 6 a
piggybacked ACK (DATA only), bit 7 (v5) names lost: the ACK's sender received a short-form
name it holds no definition for (ACK frames and DATA frames with bit 6 only; zero in
others); codec and channel are zero in every frame type (a DATA frame's messages carry
their own).

An ACK body (`encode_ack`, the whole payload of an ACK frame, or the front of a DATA payload
with bit 6): acked_epoch I (the low 32 bits of the epoch of the stream it acknowledges), then
unsigned LEB128 varints (minimal): cum (every seq below it arrived; 0: no session; at most
10 bytes, < 2^64), ack_delay_us (how long ago, in microseconds, the latest datagram it
reports arrived: the sender subtracts it from its round-trip sample; at most 5 bytes,
< 2^32) and mask_len (at most 8192), then mask_len bytes of bitmap, little endian, bit i
meaning seq cum + 1 + i arrived; its last byte is not zero. Strictness (`AckError`,
counter `bad_ack`): overlong, oversized or truncated varints, a bitmap overrunning the body
or with a zero last byte, anything after an ACK frame's body, and a piggybacked ACK with no
segment after it.
A PROBE body (`encode_probe`): echo Q (the receiver's epoch as last heard, 0 if never), then
base (the sender's lowest unacknowledged seq) as a varint (at most 10 bytes): a session or
keepalive probe ends there. A path MTU part may follow (pmtu.py): probe id I, acknowledged
probe id I, acknowledged size H, then, in a path MTU probe only, zero padding to the size it
tests. Anything else after the base, an empty or inconsistent path MTU part, or padding that
is not zeros is refused (`ProbeError`, counter `bad_probe`).

A DATA payload (after its ACK, if any) is one or more *segments*, back to back, filling it
exactly: each is a piece (or the whole) of one message, so a datagram may carry the tail of
one message and the start of the next, or several small messages whole. A segment
(`encode_segment_header`): seg_flags B (bits 0-1 codec, bit 2 channel Envelope/Ack, 3-7
zero), msg_id I, topic_id H, then three unsigned LEB128 varints (minimal, at most 5 bytes,
< 2^32): total (the message's size), offset (of this piece in the message) and length (of
this piece), then `length` bytes. A message's pieces never overlap; the message is complete
when its pieces cover [0, total). Strictness (`decode_segments`, `SegmentError`): no
segment, a segment header or piece overrunning the payload, reserved bits, overlong or
oversized varints, an empty piece of a non-empty message, a piece past its message's end,
and one msg_id twice in a datagram.
The ARQ is per datagram: a retransmission repeats the datagram's segments byte for byte
(same seq); a piggybacked ACK in it is built afresh when it leaves (or left out).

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
# 4: ACK and PROBE frames take the short header, compact bodies; ACKs ride in DATA frames.
# 5: each message starts with a name header: its names in full or, once the next hop holds
#    them, an index into the link's per-session dictionary (names.py).
# 6: a 16-byte short header (24 in PROBEs): no payload length, 32-bit seq and epoch tag.
VERSION = 6
HEADER = struct.Struct('!2sBBIQQIHHHH')
HEADER_BYTES = HEADER.size
# The short header of DATA and ACK frames: magic, version, flags, sender_id, epoch tag, seq.
DATA_HEADER = struct.Struct('!2sBBIII')
DATA_HEADER_BYTES = DATA_HEADER.size
# The short header of PROBE frames: epoch and seq whole (a PROBE opens a session, where
# the receiver has no point to expand a control counter from).
PROBE_HEADER = struct.Struct('!2sBBIQQ')
PROBE_HEADER_BYTES = PROBE_HEADER.size
#: What the tag covers before the datagram, never sent: the full epoch and seq (`implicit`).
IMPLICIT = struct.Struct('!QQ')
SEQ_BITS = 32
SEQ_WIRE_MASK = (1 << SEQ_BITS) - 1
_PREFIX = struct.Struct('!2sBB')
TAG_BYTES = 16
MAX_DATAGRAM_BYTES = 65507
MAX_CHUNKS = 0xFFFF

FLAG_TYPE_MASK = 0x03
FLAG_AUTH = 0x04
FLAG_CODEC_SHIFT = 3
FLAG_CODEC_MASK = 0x18
FLAG_CHANNEL = 0x20
FLAG_ACK = 0x40
#: (v5) The sender of this ACK could not resolve a short-form name (names.py): the receiver
#: of the ACK sends full forms again. ACK frames and DATA frames with an ACK only.
FLAG_NAMES_LOST = 0x80

ACK_EPOCH = struct.Struct('!I')
MAX_SEQ_VARINT_BYTES = 10
MAX_SEQ = 2**64 - 1
MAX_ACK_DELAY_VARINT_BYTES = 5
MAX_ACK_DELAY_US = 0xFFFFFFFF
#: A bitmap of 65536 bits: the receiver's window (peer_link.MAX_WINDOW) and no more.
MAX_ACK_MASK_BYTES = 8192
#: The smallest ACK body: epoch and three one-byte varints.
MIN_ACK_BYTES = ACK_EPOCH.size + 3
PROBE_ECHO = struct.Struct('!Q')
# The path MTU part of a PROBE body (after echo and base): probe id, acknowledged probe id and
# the size it arrived with; a probe's padding (zeros) follows (decode_probe).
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


class AckError(FramingError):
    """An ACK body (a frame's or a piggybacked one) that is not well formed."""

    counter = 'bad_ack'


class ProbeError(FramingError):
    """A PROBE body that is not well formed."""

    counter = 'bad_probe'


class Header(NamedTuple):
    """
    Decoded header fields, as on the wire.

    In a short header `seq` is the low 32 bits (`expand_seq`) and, in DATA and ACK frames,
    `epoch` the epoch tag (low 32 bits); `payload_len` is what lies between header and tag.
    """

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

    @property
    def carries_ack(self) -> bool:
        """Return whether a DATA frame's payload starts with an ACK."""
        return bool(self.flags & FLAG_ACK)


def make_flags(frame_type: FrameType, *, authenticated: bool, codec: int = 0,
               channel: Channel = Channel.ENVELOPE, carries_ack: bool = False) -> int:
    """Combine flag fields into the header byte."""
    if not 0 <= codec <= 3:
        raise ValueError(f'codec id {codec} does not fit the header (0..3)')
    if carries_ack and frame_type is not FrameType.DATA:
        raise ValueError('only a DATA frame carries a piggybacked ACK')
    flags = int(frame_type) | (codec << FLAG_CODEC_SHIFT)
    if authenticated:
        flags |= FLAG_AUTH
    if channel is Channel.ACK:
        flags |= FLAG_CHANNEL
    if carries_ack:
        flags |= FLAG_ACK
    return flags


def pack_header(flags: int, sender_id: int, epoch: int, seq: int, msg_id: int,
                chunk_index: int, chunk_count: int, topic_id: int, payload_len: int) -> bytes:
    """Encode a header; the caller appends the payload and the tag."""
    return HEADER.pack(MAGIC, VERSION, flags, sender_id, epoch, seq, msg_id, chunk_index,
                       chunk_count, topic_id, payload_len)


def pack_short_header(flags: int, sender_id: int, epoch: int, seq: int) -> bytes:
    """
    Encode a short header (DATA, ACK, PROBE) from full epoch and seq.

    The caller appends the payload and seals it with `implicit(epoch, seq)`.
    """
    if flags & FLAG_TYPE_MASK == FrameType.PROBE:
        return PROBE_HEADER.pack(MAGIC, VERSION, flags, sender_id, epoch, seq)
    return DATA_HEADER.pack(MAGIC, VERSION, flags, sender_id, epoch_tag(epoch),
                            seq & SEQ_WIRE_MASK)


def implicit(epoch: int, seq: int) -> bytes:
    """Return what a datagram's tag covers before the datagram: its full epoch and seq."""
    return IMPLICIT.pack(epoch, seq)


def expand_seq(wire: int, expected: int) -> int:
    """
    Return the 64-bit seq whose low 32 bits are `wire` nearest to `expected`.

    The receiver's expected point is the seq it would take next; of the values with these
    low bits, the one within 2^31 of it (a tie goes to the higher; never below 0 or above
    MAX_SEQ) is meant: a sender never runs that far from what its receiver saw.
    """
    span = 1 << SEQ_BITS
    half = span >> 1
    value = (expected & ~SEQ_WIRE_MASK) | (wire & SEQ_WIRE_MASK)
    if value + half <= expected and value + span <= MAX_SEQ:
        value += span
    elif value > expected + half and value >= span:
        value -= span
    return value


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
    if flags & FLAG_NAMES_LOST and not (
            flags & FLAG_TYPE_MASK == FrameType.ACK or flags & FLAG_ACK):
        raise ContradictoryError(f'names-lost flag on a frame without an ACK (0x{flags:02x})')
    if bool(flags & FLAG_AUTH) != authenticated:
        raise ContradictoryError('authentication flag does not match this node\'s key setup')
    frame_type = flags & FLAG_TYPE_MASK
    if flags & (FLAG_CODEC_MASK | FLAG_CHANNEL):
        raise ContradictoryError('codec or channel set in a frame header')
    if flags & FLAG_ACK and frame_type != FrameType.DATA:
        raise ContradictoryError('piggybacked-ACK flag on a frame other than DATA')
    if frame_type != FrameType.TIME_SENSITIVE:
        # No length field: the payload is what lies between header and tag (which covers
        # the whole datagram, so a cut or padded one fails it).
        if frame_type == FrameType.PROBE:
            head_bytes = PROBE_HEADER_BYTES
            if size < head_bytes:
                raise TruncatedError(f'datagram of {size} bytes is shorter than the header')
            _m, _v, _f, sender_id, epoch, seq = PROBE_HEADER.unpack_from(datagram)
        else:
            head_bytes = DATA_HEADER_BYTES
            _m, _v, _f, sender_id, epoch, seq = DATA_HEADER.unpack_from(datagram)
        msg_id = chunk_index = chunk_count = topic_id = 0
        payload_len = size - head_bytes - tag_bytes
        if payload_len < 0:
            raise TruncatedError(f'datagram of {size} bytes is shorter than header and tag')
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
    elif frame_type == FrameType.ACK:
        if payload_len < MIN_ACK_BYTES:
            raise AckError(f'ACK body of {payload_len} bytes')
    elif frame_type == FrameType.PROBE:
        if payload_len < PROBE_ECHO.size + 1:
            raise ProbeError(f'PROBE body of {payload_len} bytes')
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


class Ack(NamedTuple):
    """A decoded ACK body (module docstring): what arrived of one stream, and how late."""

    #: The low 32 bits of the acknowledged stream's epoch (`epoch_tag`).
    epoch_tag: int
    cum: int
    mask: int
    delay_us: int

    @property
    def delay_s(self) -> float:
        """Return the reported ACK delay in seconds."""
        return self.delay_us * 1e-6


def epoch_tag(epoch: int) -> int:
    """Return what an ACK carries of the epoch it acknowledges (its low 32 bits)."""
    return epoch & 0xFFFFFFFF


def encode_ack(acked_epoch: int, cum: int, mask: int, delay_s: float, *,
               max_mask_bytes: int = MAX_ACK_MASK_BYTES) -> bytes:
    """
    Encode an ACK body: every seq < cum arrived, bit i of mask means cum + 1 + i.

    The bitmap is cut to `max_mask_bytes` (and to MAX_ACK_MASK_BYTES); a sender reads
    missing bits as not yet known. The delay saturates at MAX_ACK_DELAY_US.
    """
    if not 0 <= cum <= MAX_SEQ:
        raise ValueError(f'cumulative seq {cum} out of range')
    limit = min(max_mask_bytes, MAX_ACK_MASK_BYTES)
    if mask.bit_length() > limit * 8:
        mask &= (1 << (limit * 8)) - 1
    length = (mask.bit_length() + 7) // 8
    out = bytearray(ACK_EPOCH.pack(epoch_tag(acked_epoch)))
    varint.put(cum, out)
    varint.put(min(MAX_ACK_DELAY_US, max(0, round(delay_s * 1e6))), out)
    varint.put(length, out)
    out += mask.to_bytes(length, 'little')
    return bytes(out)


def _ack_varint(view: memoryview, at: int, end: int, max_bytes: int, limit: int,
                what: str) -> tuple[int, int]:
    try:
        value, at = varint.get(view, at, end, max_bytes=max_bytes, minimal=True)
    except varint.VarintError as error:
        raise AckError(f'ACK {what}: {error}') from None
    if value > limit:
        raise AckError(f'ACK {what} {value} out of range')
    return value, at


def decode_ack(body: memoryview | bytes, at: int = 0) -> tuple[Ack, int]:
    """Decode the ACK body at `at`; return it and where it ends, or raise AckError."""
    view = memoryview(body)
    end = len(view)
    if at + MIN_ACK_BYTES > end:
        raise AckError(f'ACK body of {end - at} bytes')
    (tag,) = ACK_EPOCH.unpack_from(view, at)
    cum, at = _ack_varint(view, at + ACK_EPOCH.size, end, MAX_SEQ_VARINT_BYTES, MAX_SEQ,
                          'cumulative seq')
    delay, at = _ack_varint(view, at, end, MAX_ACK_DELAY_VARINT_BYTES, MAX_ACK_DELAY_US,
                            'delay')
    length, at = _ack_varint(view, at, end, 2, MAX_ACK_MASK_BYTES, 'bitmap length')
    if at + length > end:
        raise AckError('ACK bitmap overruns the body')
    if length and view[at + length - 1] == 0:
        raise AckError('ACK bitmap with a zero last byte')
    mask = int.from_bytes(view[at:at + length], 'little')
    return Ack(tag, cum, mask, delay), at + length


def decode_ack_frame(payload: memoryview | bytes) -> Ack:
    """Decode an ACK frame's payload: one ACK body and nothing after it."""
    ack, end = decode_ack(payload)
    if end != len(payload):
        raise AckError(f'{len(payload) - end} bytes after the ACK body')
    return ack


def decode_data_payload(header: Header, payload: memoryview | bytes
                        ) -> tuple[Ack | None, list[Segment]]:
    """Split a DATA payload into its piggybacked ACK (None without one) and its segments."""
    if not header.flags & FLAG_ACK:
        return None, decode_segments(payload)
    ack, end = decode_ack(payload)
    if end == len(payload):
        raise AckError('piggybacked ACK without a segment after it')
    return ack, decode_segments(memoryview(payload)[end:])


class ProbeBody(NamedTuple):
    """The payload of a PROBE frame: session part, and the path MTU part (0: none)."""

    echo: int
    base: int
    probe_id: int = 0
    ack_id: int = 0
    ack_size: int = 0


def encode_probe(echo: int, base: int, *, probe_id: int = 0, ack_id: int = 0,
                 ack_size: int = 0, body_bytes: int = 0) -> bytes:
    """
    Encode a PROBE body: the receiver's epoch as last heard, the sender's lowest seq.

    Then, for path MTU discovery (pmtu.py), PMTU_FIXED: a probe carries its nonzero
    `probe_id` and is zero-padded to `body_bytes` (the size it tests); an acknowledgement
    carries `ack_id` and `ack_size` (the probe's size as it arrived) and no padding.
    """
    if not 0 <= base <= MAX_SEQ:
        raise ValueError(f'base seq {base} out of range')
    out = bytearray(PROBE_ECHO.pack(echo))
    varint.put(base, out)
    if not (probe_id or ack_id):
        if body_bytes:
            raise ValueError('padding needs a path MTU probe id')
        return bytes(out)
    if body_bytes and not probe_id:
        raise ValueError('only a path MTU probe is padded')
    out += PMTU_FIXED.pack(probe_id, ack_id, ack_size)
    if body_bytes:
        if body_bytes < len(out):
            raise ValueError(f'probe body of {body_bytes} bytes is below its {len(out)}')
        out += bytes(body_bytes - len(out))
    return bytes(out)


def decode_probe(payload: memoryview | bytes) -> ProbeBody:
    """Split a PROBE payload, or raise ProbeError (anything not exactly as encoded)."""
    view = memoryview(payload)
    if len(view) <= PROBE_ECHO.size:
        raise ProbeError(f'PROBE body of {len(view)} bytes')
    (echo,) = PROBE_ECHO.unpack_from(view)
    try:
        base, end = varint.get(view, PROBE_ECHO.size, len(view),
                               max_bytes=MAX_SEQ_VARINT_BYTES, minimal=True)
    except varint.VarintError as error:
        raise ProbeError(f'PROBE base: {error}') from None
    if base > MAX_SEQ:
        raise ProbeError(f'PROBE base {base} out of range')
    if end == len(view):
        return ProbeBody(echo, base)
    if len(view) - end < PMTU_FIXED.size:
        raise ProbeError(f'{len(view) - end} bytes after the PROBE body')
    probe_id, ack_id, ack_size = PMTU_FIXED.unpack_from(view, end)
    padding = view[end + PMTU_FIXED.size:]
    if not (probe_id or ack_id) or (ack_id == 0) != (ack_size == 0):
        raise ProbeError('probe with an empty or inconsistent path MTU part')
    if padding and (not probe_id or bytes(padding).count(0) != len(padding)):
        raise ProbeError('probe padding that is not zeros of a path MTU probe')
    return ProbeBody(echo, base, probe_id, ack_id, ack_size)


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
