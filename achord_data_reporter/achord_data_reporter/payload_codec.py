"""
Compression of Envelope payloads; the codec numbers equal achord_msgs/Envelope.CODEC_*.

Decompression is bounded by the declared raw size, so a corrupt or hostile payload cannot
make the receiver allocate more than the sender said the message was.
"""

from __future__ import annotations

import bz2
import enum
import lzma
import zlib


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
        #: Counter name for the failure ('bad_codec' or 'decompress_failed').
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


def decompress(codec_value: int, data: bytes, raw_size: int) -> bytes:
    """Decode a payload that must expand to exactly `raw_size` bytes."""
    try:
        codec = Codec(codec_value)
    except ValueError:
        raise CodecError('bad_codec', f'unknown codec {codec_value} (expected 0..3)') from None
    try:
        if codec is Codec.NONE:
            out = bytes(data)
        elif codec is Codec.BZIP2:
            decoder = bz2.BZ2Decompressor()
            out = decoder.decompress(data, max_length=raw_size + 1)
            if not decoder.eof and len(out) <= raw_size:
                raise CodecError('decompress_failed', 'bzip2 payload is truncated')
        elif codec is Codec.ZLIB:
            zdecoder = zlib.decompressobj()
            out = zdecoder.decompress(data, raw_size + 1)
            if not zdecoder.eof and len(out) <= raw_size:
                raise CodecError('decompress_failed', 'zlib payload is truncated')
        else:
            ldecoder = lzma.LZMADecompressor()
            out = ldecoder.decompress(data, max_length=raw_size + 1)
            if not ldecoder.eof and len(out) <= raw_size:
                raise CodecError('decompress_failed', 'lzma payload is truncated')
    except (OSError, EOFError, ValueError, zlib.error, lzma.LZMAError) as error:
        if isinstance(error, CodecError):
            raise
        raise CodecError('decompress_failed',
                         f'{codec.label} payload does not decompress: {error}') from None
    if len(out) != raw_size:
        raise CodecError('decompress_failed',
                         f'{codec.label} payload expands to {len(out)} bytes, '
                         f'envelope says raw_size = {raw_size}')
    return out
