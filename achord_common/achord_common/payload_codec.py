"""
Compression of Envelope payloads; the codec numbers equal achord_msgs/Envelope.CODEC_*.

Decompression never allocates beyond a bound the receiver configured: a declared raw size
above the limit is refused before anything is decoded, and the rest is decoded incrementally,
`PIECE_BYTES` of output at a time, and refused as soon as the output passes the smaller of
the declared size and the limit. A hostile payload (a 1 MB zlib bomb claiming 4 GiB) costs at
most the limit, and usually nothing. The bridge decodes whole Envelopes with the same code
(`inflate_bounded`).
"""

from __future__ import annotations

import bz2
import enum
import lzma
from typing import Any
import zlib

# Output decoded per step: what a payload may overshoot the bound by before it is refused.
PIECE_BYTES = 1 << 20

#: Default of `max_message_bytes`, the one message-size limit of the whole path (the Data
#: Reporter's intake and receive side, and the MM bridge).
DEFAULT_MAX_MESSAGE_BYTES = 64 * 1024 * 1024


def envelope_bytes_for(max_message_bytes: int) -> int:
    """
    Return the largest serialized Envelope that carries a message of at most the limit.

    A payload that does not compress grows a little (bzip2's worst case is under 1 %, zlib's
    and lzma's far less), and the Envelope adds its names and numbers (CDR strings; names are
    at most a few hundred bytes): the bridge carries up to this, so that everything the
    reporter accepted under the same `max_message_bytes` also fits the bridge.
    """
    return max_message_bytes + max_message_bytes // 64 + 65536


class Codec(enum.IntEnum):
    """Payload codec, as carried in Envelope.codec."""

    NONE = 0
    BZIP2 = 1
    ZLIB = 2
    LZMA = 3

    @classmethod
    def parse(cls, text: str) -> 'Codec':
        """Read a codec name from a parameter such as 'bzip2' or 'none'."""
        name = text.strip().upper()
        if name in cls.__members__:
            return cls[name]
        raise ValueError(f"unknown codec '{text}' (expected one of: {', '.join(CODEC_NAMES)})")

    @property
    def label(self) -> str:
        """Return the spelling used in parameter files."""
        return self.name.lower()


CODEC_NAMES = tuple(c.label for c in Codec)


class CodecError(ValueError):
    """A payload could not be decoded: unknown codec, corrupt data or wrong size."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        #: Counter name: 'bad_codec', 'decompress_failed' or 'payload_too_large'.
        self.reason = reason


def compress(codec: Codec, data: bytes) -> bytes:
    """Compress one serialized message."""
    if codec is Codec.NONE:
        return bytes(data)
    if codec is Codec.BZIP2:
        # Messages fit one 100 kB block: level 1 compresses them exactly as well as level 9.
        return bz2.compress(data, 1 if len(data) <= 100_000 else 9)
    if codec is Codec.ZLIB:
        return zlib.compress(data, 6)
    return lzma.compress(data, preset=1)


def inflate_bounded(codec: Codec, data: bytes, limit: int) -> bytes:
    """
    Decode a payload in steps, refusing it as soon as its output passes `limit` bytes.

    Raises CodecError ('payload_too_large' past the limit, 'decompress_failed' when corrupt
    or truncated). Peak allocation: about twice the output (the steps, then their join),
    and never more than twice `limit` plus one step.
    """
    if codec is Codec.NONE:
        if len(data) > limit:
            raise CodecError('payload_too_large',
                             f'payload of {len(data)} bytes exceeds the limit of {limit}')
        return bytes(data)
    step = max(1, min(PIECE_BYTES, limit + 1))
    decoder: Any
    if codec is Codec.ZLIB:
        decoder = zlib.decompressobj()
    elif codec is Codec.BZIP2:
        decoder = bz2.BZ2Decompressor()
    else:
        decoder = lzma.LZMADecompressor()
    parts: list[bytes] = []
    total = 0
    pending = data
    try:
        while True:
            if codec is Codec.ZLIB:
                out = decoder.decompress(pending, step)
                pending = decoder.unconsumed_tail
                more = bool(pending) or len(out) == step
            else:
                out = decoder.decompress(pending, max_length=step)
                pending = b''
                more = not decoder.needs_input
            total += len(out)
            if total > limit:
                raise CodecError('payload_too_large',
                                 f'{codec.label} payload expands beyond the limit of {limit} '
                                 f'bytes (refused after {total})')
            parts.append(out)
            if decoder.eof:
                break
            if not more:
                raise CodecError('decompress_failed', f'{codec.label} payload is truncated')
    except (OSError, EOFError, ValueError, zlib.error, lzma.LZMAError) as error:
        if isinstance(error, CodecError):
            raise
        raise CodecError('decompress_failed',
                         f'{codec.label} payload does not decompress: {error}') from None
    return parts[0] if len(parts) == 1 else b''.join(parts)


def decompress(codec_value: int, data: bytes, raw_size: int, *,
               max_bytes: int = 64 * 1024 * 1024) -> bytes:
    """
    Decode a payload that must expand to exactly `raw_size` bytes, at most `max_bytes`.

    A `raw_size` above `max_bytes` is refused before decoding ('payload_too_large'); the
    output is never allowed past `raw_size`, so a lie about the size is refused early too.
    """
    try:
        codec = Codec(codec_value)
    except ValueError:
        raise CodecError('bad_codec', f'unknown codec {codec_value} (expected 0..3)') from None
    if raw_size > max_bytes:
        raise CodecError('payload_too_large',
                         f'envelope says raw_size = {raw_size}, above the limit of '
                         f'{max_bytes} bytes (max_message_bytes)')
    if raw_size < 0:
        raise CodecError('decompress_failed', f'envelope says raw_size = {raw_size}')
    try:
        out = inflate_bounded(codec, data, raw_size)
    except CodecError as error:
        if error.reason != 'payload_too_large' or raw_size == max_bytes:
            raise
        # Within the limit but longer than declared: a wrong size, not an oversized message.
        raise CodecError('decompress_failed',
                         f'{codec.label} payload expands to more than the envelope\'s '
                         f'raw_size = {raw_size}') from None
    if len(out) != raw_size:
        raise CodecError('decompress_failed',
                         f'{codec.label} payload expands to {len(out)} bytes, '
                         f'envelope says raw_size = {raw_size}')
    return out
