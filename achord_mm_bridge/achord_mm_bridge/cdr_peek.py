"""
Read the routing fields at the start of a serialized Envelope or Ack without rclpy.

The bridge carries Envelopes and Acks as their CDR bytes; to route one it only needs the
leading strings (source, destination, topic) and, for an Envelope, data_class and codec.
Reading those few fields here avoids deserializing and re-serializing megabyte payloads.
Both plain CDR (XCDR1, 8-byte alignment of 64-bit fields) and XCDR2 (4-byte) are handled.
"""

from __future__ import annotations

from dataclasses import dataclass
import struct

# Encapsulation ids (first two bytes, big-endian): CDR_BE, CDR_LE, PLAIN_CDR2_BE/LE.
_ENCAPSULATIONS = {0x0000: ('>', 8), 0x0001: ('<', 8), 0x0006: ('>', 4), 0x0007: ('<', 4),
                   0x0008: ('>', 4), 0x0009: ('<', 4)}


class CdrError(ValueError):
    """Bytes that are not a serialized message of the expected shape."""


@dataclass(frozen=True)
class Route:
    """Routing fields of an Envelope (data_class and codec are 0 for an Ack)."""

    source: str
    destination: str
    topic: str
    data_class: int = 0
    codec: int = 0


class _Reader:
    def __init__(self, data: bytes | memoryview) -> None:
        if len(data) < 4:
            raise CdrError('shorter than the CDR encapsulation header')
        kind = (data[0] << 8) | data[1]
        if kind not in _ENCAPSULATIONS:
            raise CdrError(f'unknown CDR encapsulation 0x{kind:04x}')
        self.endian, self.align8 = _ENCAPSULATIONS[kind]
        self.data = data
        self.pos = 4

    def _align(self, size: int) -> None:
        rel = self.pos - 4
        self.pos += (-rel) % size

    def u8(self) -> int:
        if self.pos >= len(self.data):
            raise CdrError('truncated')
        value = self.data[self.pos]
        self.pos += 1
        return value

    def u32(self) -> int:
        self._align(4)
        end = self.pos + 4
        if end > len(self.data):
            raise CdrError('truncated')
        (value,) = struct.unpack_from(self.endian + 'I', self.data, self.pos)
        self.pos = end
        return value

    def skip_u64(self) -> None:
        self._align(self.align8)
        self.pos += 8
        if self.pos > len(self.data):
            raise CdrError('truncated')

    def string(self) -> str:
        length = self.u32()
        end = self.pos + length
        if length == 0 or end > len(self.data) or self.data[end - 1] != 0:
            raise CdrError('malformed string')
        try:
            text = bytes(self.data[self.pos:end - 1]).decode('utf-8')
        except UnicodeDecodeError:
            raise CdrError('string is not UTF-8') from None
        self.pos = end
        return text


def peek_envelope(data: bytes | memoryview) -> Route:
    """Return source, destination, topic, data_class and codec of a serialized Envelope."""
    reader = _Reader(data)
    source, destination, topic = reader.string(), reader.string(), reader.string()
    reader.string()  # type_name
    data_class = reader.u8()
    reader.skip_u64()  # seq
    codec = reader.u8()
    return Route(source, destination, topic, data_class, codec)


def peek_ack(data: bytes | memoryview) -> Route:
    """Return source, destination and topic of a serialized Ack."""
    reader = _Reader(data)
    return Route(reader.string(), reader.string(), reader.string())
