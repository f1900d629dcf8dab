"""A minimal PNG writer (8-bit RGB) on zlib and struct, so maps export without Pillow."""

from __future__ import annotations

import struct
import zlib

import numpy as np
from numpy.typing import NDArray

_SIGNATURE = b'\x89PNG\r\n\x1a\n'


def encode_png(rgb: NDArray[np.uint8], *, compression: int = 6) -> bytes:
    """Return the PNG file bytes of an (height, width, 3) uint8 image, row 0 at the top."""
    image = np.asarray(rgb)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f'image must be (height, width, 3) uint8, got {image.shape} '
                         f'{image.dtype}')
    height, width = image.shape[:2]
    if height == 0 or width == 0:
        raise ValueError('image must have at least one pixel')
    # Each scanline starts with filter type 0 (none).
    rows = np.zeros((height, 1 + 3 * width), dtype=np.uint8)
    rows[:, 1:] = image.reshape(height, 3 * width)
    header = struct.pack('>IIBBBBB', width, height, 8, 2, 0, 0, 0)
    return b''.join([_SIGNATURE, _chunk(b'IHDR', header),
                     _chunk(b'IDAT', zlib.compress(rows.tobytes(), compression)),
                     _chunk(b'IEND', b'')])


def decode_png_size(data: bytes) -> tuple[int, int]:
    """Return (width, height) from PNG bytes (checks the signature and IHDR CRC)."""
    if data[:8] != _SIGNATURE:
        raise ValueError('not a PNG file (bad signature)')
    length, kind = struct.unpack('>I4s', data[8:16])
    body = data[16:16 + length]
    (crc,) = struct.unpack('>I', data[16 + length:20 + length])
    if kind != b'IHDR' or crc != zlib.crc32(kind + body) & 0xFFFFFFFF:
        raise ValueError('PNG IHDR chunk is missing or corrupt')
    width, height = struct.unpack('>II', body[:8])
    return width, height


def _chunk(kind: bytes, body: bytes) -> bytes:
    crc = zlib.crc32(kind + body) & 0xFFFFFFFF
    return struct.pack('>I', len(body)) + kind + body + struct.pack('>I', crc)
