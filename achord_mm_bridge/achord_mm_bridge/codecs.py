"""Per-topic compression behind one small interface; ids equal achord_msgs/Envelope.CODEC_*."""

from __future__ import annotations

import bz2
import lzma
import zlib

from achord_common.payload_codec import Codec, CodecError as PayloadCodecError
from achord_common.payload_codec import inflate_bounded

CODEC_NONE = 0
CODEC_BZIP2 = 1
CODEC_ZLIB = 2
CODEC_LZMA = 3

NAMES = {'none': CODEC_NONE, 'bzip2': CODEC_BZIP2, 'zlib': CODEC_ZLIB, 'lzma': CODEC_LZMA}


class CodecError(ValueError):
    """Data that does not decompress, or decompresses to more than allowed."""


def parse(name: str) -> int:
    """Return the codec id of a parameter spelling ('bzip2', 'zlib', 'lzma', 'none')."""
    try:
        return NAMES[name.strip().lower()]
    except KeyError:
        raise ValueError(
            f"unknown codec '{name}' (expected one of: {', '.join(NAMES)})") from None


def compress(codec: int, data: bytes) -> tuple[int, bytes]:
    """Compress; return (codec actually used, bytes). Falls back to none if not smaller."""
    if codec == CODEC_NONE:
        return CODEC_NONE, data
    if codec == CODEC_BZIP2:
        out = bz2.compress(data, 9)
    elif codec == CODEC_ZLIB:
        out = zlib.compress(data, 6)
    elif codec == CODEC_LZMA:
        out = lzma.compress(data, preset=1)
    else:
        raise ValueError(f'unknown codec id {codec}')
    if len(out) >= len(data):
        return CODEC_NONE, data
    return codec, out


def decompress(codec: int, data: bytes, *, max_bytes: int) -> bytes:
    """
    Decompress, refusing output larger than max_bytes (a peer's bug must not eat memory).

    Decoded in steps (achord_common.payload_codec.inflate_bounded): refused as soon as
    the output passes max_bytes, so nothing beyond the bound is ever allocated.
    """
    try:
        kind = Codec(codec)
    except ValueError:
        raise CodecError(f'unknown codec id {codec}') from None
    try:
        return inflate_bounded(kind, data, max_bytes)
    except PayloadCodecError as error:
        if error.reason == 'payload_too_large':
            raise CodecError(f'codec {codec}: output exceeds {max_bytes} bytes') from None
        raise CodecError(f'codec {codec}: {error}') from None
