"""
The dispenser's framed serial protocol: one request, one reply, CRC-protected.

A frame is `START | code | slot | length | payload | crc16` with the CRC-16/CCITT-FALSE
(poly 0x1021, init 0xFFFF, big-endian on the wire) over `code | slot | length | payload`.
Every request carries a one-byte tag as its payload and every reply starts its payload with
the tag of the request it answers, followed by the reply's data: a reply that arrives after the
robot gave up waiting is then recognised as stale instead of being taken for the answer to the
retry. Serial lines pick up noise and lose bytes, so `FrameParser` resynchronises on the next
start byte after anything it cannot trust, and counts every byte it throws away.
"""

from __future__ import annotations

import binascii
from dataclasses import dataclass
import enum

START = 0xA5
"""First byte of every frame."""
MAX_PAYLOAD = 32
"""Longest payload in bytes; a header claiming more is garbage, not a frame to wait for."""
HEADER_LEN = 4
CRC_LEN = 2


class Command(enum.IntEnum):
    """Requests from the robot to the dispenser."""

    STATUS = 0x01
    DROP = 0x02
    RESET = 0x03


class Reply(enum.IntEnum):
    """Answers from the dispenser."""

    OK = 0x81
    JAMMED = 0x82
    EMPTY = 0x83
    ERROR = 0x84


class SlotState(enum.IntEnum):
    """What one slot holds, as a STATUS reply's payload reports it (one byte per slot)."""

    LOADED = 0
    EMPTY = 1
    JAMMED = 2


class ErrorCode(enum.IntEnum):
    """Payload byte of an ERROR reply."""

    BAD_SLOT = 1
    NOT_A_REQUEST = 2
    BAD_PAYLOAD = 3


class ProtocolError(ValueError):
    """Bytes that are not one valid frame."""


class BadStartByte(ProtocolError):
    """The first byte is not START."""


class Truncated(ProtocolError):
    """Fewer bytes than the header announces."""


class BadLength(ProtocolError):
    """The header announces a payload longer than MAX_PAYLOAD."""


class BadCrc(ProtocolError):
    """The checksum does not match: the frame was corrupted on the line."""


class UnknownCommand(ProtocolError):
    """The code byte is neither a Command nor a Reply."""


class TrailingBytes(ProtocolError):
    """Bytes follow a complete frame where exactly one frame was expected."""


@dataclass(frozen=True)
class Frame:
    """One request or reply."""

    code: Command | Reply
    # Slot index the frame refers to (0 when it refers to none).
    slot: int = 0
    payload: bytes = b''

    def __post_init__(self) -> None:
        """Refuse frames that cannot be put on the wire."""
        if not 0 <= self.slot <= 0xFF:
            raise ValueError(f'slot = {self.slot}, expected 0..255')
        if len(self.payload) > MAX_PAYLOAD:
            raise ValueError(f'payload is {len(self.payload)} bytes, at most {MAX_PAYLOAD}')


def crc16_ccitt(data: bytes, crc: int = 0xFFFF) -> int:
    """
    Return the CRC-16/CCITT-FALSE of data (check value 0x29B1 for b'123456789').

    binascii.crc_hqx is this CRC (poly 0x1021, not reflected, no final XOR) from the initial
    value given: 0xFFFF makes it CCITT-FALSE (0 would make it XMODEM).
    """
    return binascii.crc_hqx(data, crc)


def encode(frame: Frame) -> bytes:
    """Return the bytes of one frame."""
    body = bytes((int(frame.code), frame.slot, len(frame.payload))) + frame.payload
    return bytes((START,)) + body + crc16_ccitt(body).to_bytes(2, 'big')


def parse_code(value: int) -> Command | Reply:
    """Return the Command or Reply for a code byte, or raise UnknownCommand."""
    for kind in (Command, Reply):
        try:
            return kind(value)
        except ValueError:
            continue
    raise UnknownCommand(f'unknown command code 0x{value:02X} (expected one of: '
                         + ', '.join(f'{c.name}=0x{c.value:02X}' for c in (*Command, *Reply))
                         + ')')


def decode_frame(data: bytes) -> Frame:
    """Decode exactly one frame; raise the specific ProtocolError when it is not one."""
    if not data:
        raise Truncated('empty input, expected a frame')
    if data[0] != START:
        raise BadStartByte(f'first byte is 0x{data[0]:02X}, expected start byte 0x{START:02X}')
    if len(data) < HEADER_LEN:
        raise Truncated(f'{len(data)} bytes, a frame header needs {HEADER_LEN}')
    code = parse_code(data[1])
    length = data[3]
    if length > MAX_PAYLOAD:
        raise BadLength(f'payload length {length} exceeds the maximum {MAX_PAYLOAD}')
    total = HEADER_LEN + length + CRC_LEN
    if len(data) < total:
        raise Truncated(f'{len(data)} bytes, the header announces a {total}-byte frame')
    if len(data) > total:
        raise TrailingBytes(f'{len(data) - total} bytes after a complete {total}-byte frame')
    expected = crc16_ccitt(data[1:HEADER_LEN + length])
    found = int.from_bytes(data[HEADER_LEN + length:total], 'big')
    if found != expected:
        raise BadCrc(f'CRC is 0x{found:04X}, computed 0x{expected:04X}: frame corrupted')
    return Frame(code, data[2], bytes(data[HEADER_LEN:HEADER_LEN + length]))


class FrameParser:
    """Incremental decoder for a byte stream that may carry noise between frames."""

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.counters: dict[str, int] = {
            'frames': 0, 'discarded_bytes': 0, 'bad_crc': 0, 'unknown_command': 0,
            'bad_length': 0, 'truncated': 0,
        }

    @property
    def pending(self) -> int:
        """Return how many bytes wait for the rest of a frame."""
        return len(self._buffer)

    def feed(self, data: bytes) -> list[Frame]:
        """Add received bytes; return every complete valid frame they finish."""
        self._buffer += data
        return self._parse()

    def flush(self) -> list[Frame]:
        """End of stream (or inter-byte timeout): give up on a partial frame and rescan."""
        frames: list[Frame] = []
        while self._buffer:
            frames += self._parse()
            if self._buffer:
                self._reject('truncated')
        return frames

    def _reject(self, reason: str) -> None:
        # Drop only the start byte: a real frame may begin inside what looked like a header.
        self.counters[reason] += 1
        self._discard(1)

    def _discard(self, count: int) -> None:
        self.counters['discarded_bytes'] += count
        del self._buffer[:count]

    def _parse(self) -> list[Frame]:
        frames: list[Frame] = []
        buffer = self._buffer
        while buffer:
            start = buffer.find(START)
            if start < 0:
                self._discard(len(buffer))
                break
            if start:
                self._discard(start)
            if len(buffer) >= 2:
                try:
                    code = parse_code(buffer[1])
                except UnknownCommand:
                    self._reject('unknown_command')
                    continue
            if len(buffer) < HEADER_LEN:
                break
            length = buffer[3]
            if length > MAX_PAYLOAD:
                self._reject('bad_length')
                continue
            total = HEADER_LEN + length + CRC_LEN
            if len(buffer) < total:
                break
            crc = int.from_bytes(buffer[HEADER_LEN + length:total], 'big')
            if crc != crc16_ccitt(bytes(buffer[1:HEADER_LEN + length])):
                self._reject('bad_crc')
                continue
            frames.append(Frame(code, buffer[2], bytes(buffer[HEADER_LEN:HEADER_LEN + length])))
            self.counters['frames'] += 1
            del buffer[:total]
        return frames


def request(command: Command, *, tag: int, slot: int = 0) -> Frame:
    """Return a request frame carrying its tag."""
    return Frame(command, slot, bytes((tag,)))


def reply(code: Reply, *, tag: int, slot: int = 0, data: bytes = b'') -> Frame:
    """Return a reply frame: the request's tag, then the reply's data."""
    return Frame(code, slot, bytes((tag,)) + data)


def tag_of(frame: Frame) -> int | None:
    """Return the tag a frame carries (None when its payload is empty)."""
    return frame.payload[0] if frame.payload else None


def data_of(frame: Frame) -> bytes:
    """Return a reply's data after the tag (STATUS slot states, ERROR code)."""
    return frame.payload[1:]
