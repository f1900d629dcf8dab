"""
Read and write the plain CDR (XCDR1) of the two messages the bridge carries, without rclpy.

The bridge takes Envelopes and Acks off DDS as serialized bytes and publishes serialized bytes,
so it never needs their Python classes; on the radio it sends them in a compact form
(compact_messages.py). This module is the other half: the field schemas of Envelope and Ack
and a strict reader and writer of their CDR, both byte orders in, little-endian out (what
rmw_fastrtps and rmw_cyclonedds publish on Jazzy). XCDR2 is refused: ROS 2 publishers do not
send it, and its headers for appendable types would be parsed by nothing else here.

Field kinds: 'string', 'u8', 'u32', 'u64', 'time' (int32 sec + uint32 nanosec), 'bytes'
(uint8[]), 'ranges' (SeqRange[]: pairs of uint64).
"""

from __future__ import annotations

import struct
from typing import Any

# Encapsulation ids (first two bytes, big-endian): CDR_BE, CDR_LE.
_ENCAPSULATIONS = {0x0000: '>', 0x0001: '<'}
CDR_LE_HEADER = b'\x00\x01\x00\x00'

ENVELOPE_FIELDS: tuple[tuple[str, str], ...] = (
    ('source', 'string'), ('destination', 'string'), ('topic', 'string'),
    ('type_name', 'string'), ('data_class', 'u8'), ('seq', 'u64'), ('codec', 'u8'),
    ('raw_size', 'u32'), ('payload', 'bytes'), ('stamp', 'time'), ('epoch', 'u64'),
    ('floor', 'u64'), ('auth', 'bytes'))
ACK_FIELDS: tuple[tuple[str, str], ...] = (
    ('source', 'string'), ('destination', 'string'), ('topic', 'string'),
    ('cumulative', 'u64'), ('ranges', 'ranges'), ('stamp', 'time'), ('epoch', 'u64'),
    ('max_message_bytes', 'u64'), ('auth', 'bytes'))


class CdrError(ValueError):
    """Bytes that are not a serialized message of the expected shape."""


class _Reader:
    def __init__(self, data: bytes | memoryview) -> None:
        if len(data) < 4:
            raise CdrError('shorter than the CDR encapsulation header')
        kind = (data[0] << 8) | data[1]
        if kind not in _ENCAPSULATIONS:
            raise CdrError(f'CDR encapsulation 0x{kind:04x} is not plain CDR (XCDR1)')
        self.endian = _ENCAPSULATIONS[kind]
        self.data = memoryview(data)
        self.pos = 4

    def _take(self, size: int, align: int) -> int:
        self.pos += (-(self.pos - 4)) % align
        at = self.pos
        self.pos = at + size
        if self.pos > len(self.data):
            raise CdrError('truncated')
        return at

    def number(self, code: str, size: int) -> Any:
        return struct.unpack_from(self.endian + code, self.data, self._take(size, size))[0]

    def u8(self) -> int:
        return self.data[self._take(1, 1)]

    def bytes_(self) -> memoryview:
        length = self.number('I', 4)
        at = self._take(length, 1)
        return self.data[at:at + length]

    def string(self) -> str:
        raw = self.bytes_()
        if len(raw) == 0 or raw[-1] != 0:
            raise CdrError('malformed string')
        try:
            return str(raw[:-1], 'utf-8')
        except UnicodeDecodeError:
            raise CdrError('string is not UTF-8') from None

    def read(self, kind: str) -> Any:
        if kind == 'string':
            return self.string()
        if kind == 'u8':
            return self.u8()
        if kind == 'u32':
            return self.number('I', 4)
        if kind == 'u64':
            return self.number('Q', 8)
        if kind == 'time':
            return (self.number('i', 4), self.number('I', 4))
        if kind == 'bytes':
            return self.bytes_()
        count = self.number('I', 4)  # 'ranges'
        if count * 16 > len(self.data) - self.pos:
            raise CdrError('truncated')
        return [(self.number('Q', 8), self.number('Q', 8)) for _ in range(count)]


def read(fields: tuple[tuple[str, str], ...], data: bytes | memoryview) -> dict[str, Any]:
    """Return the fields of serialized bytes (byte fields as views into `data`)."""
    reader = _Reader(data)
    out = {name: reader.read(kind) for name, kind in fields}
    # Serializers pad the end to a multiple of 4 at most.
    if len(reader.data) - reader.pos > 3:
        raise CdrError(f'{len(reader.data) - reader.pos} bytes after the last field')
    return out


class _Writer:
    def __init__(self) -> None:
        self.parts: list[bytes | memoryview] = [CDR_LE_HEADER]
        self.size = 0  # bytes after the encapsulation header

    def _pad(self, align: int) -> None:
        pad = (-self.size) % align
        if pad:
            self.parts.append(b'\x00' * pad)
            self.size += pad

    def put(self, code: str, size: int, value: Any) -> None:
        self._pad(size)
        self.parts.append(struct.pack('<' + code, value))
        self.size += size

    def raw(self, data: bytes | memoryview) -> None:
        self.put('I', 4, len(data))
        self.parts.append(data)
        self.size += len(data)

    def write(self, kind: str, value: Any) -> None:
        if kind == 'string':
            self.raw(value.encode('utf-8') + b'\x00')
        elif kind == 'u8':
            self.put('B', 1, value)
        elif kind == 'u32':
            self.put('I', 4, value)
        elif kind == 'u64':
            self.put('Q', 8, value)
        elif kind == 'time':
            self.put('i', 4, value[0])
            self.put('I', 4, value[1])
        elif kind == 'bytes':
            self.raw(value)
        else:  # 'ranges'
            self.put('I', 4, len(value))
            for first, last in value:
                self.put('Q', 8, first)
                self.put('Q', 8, last)


def write(fields: tuple[tuple[str, str], ...], values: dict[str, Any]) -> bytes:
    """Return little-endian plain CDR of `values` (struct.error if a value does not fit)."""
    writer = _Writer()
    for name, kind in fields:
        writer.write(kind, values[name])
    return b''.join(writer.parts)
