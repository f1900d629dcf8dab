"""Per-topic compression behind one small interface; ids equal achord_msgs/Envelope.CODEC_*."""

from __future__ import annotations

import bz2
import lzma
import zlib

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
    """Decompress, refusing output larger than max_bytes (a peer's bug must not eat memory)."""
    if codec == CODEC_NONE:
        return data
    if codec == CODEC_BZIP2:
        engine = bz2.BZ2Decompressor()
    elif codec == CODEC_ZLIB:
        engine = zlib.decompressobj()
    elif codec == CODEC_LZMA:
        engine = lzma.LZMADecompressor()
    else:
        raise CodecError(f'unknown codec id {codec}')
    try:
        out = engine.decompress(data, max_bytes + 1)
    except (OSError, EOFError, ValueError, lzma.LZMAError, zlib.error) as error:
        raise CodecError(f'codec {codec}: {error}') from None
    if len(out) > max_bytes:
        raise CodecError(f'codec {codec}: output exceeds {max_bytes} bytes')
    finished = engine.eof if hasattr(engine, 'eof') else True
    if not finished:
        raise CodecError(f'codec {codec}: truncated stream')
    return out
