"""
Unsigned LEB128 varints: the one encoder and strict decoder of the bridge's wire formats.

Segment headers (framing.py) and compact Envelopes and Acks (compact_messages.py) both count
in varints; each caller turns a `VarintError` into its own drop class.
"""

from __future__ import annotations


class VarintError(ValueError):
    """Bytes that are not a varint within the caller's limits."""


def size(value: int) -> int:
    """Return how many bytes the varint of a non-negative value takes."""
    return max(1, (value.bit_length() + 6) // 7)


def put(value: int, out: bytearray) -> None:
    """Append the varint of a non-negative value to `out`."""
    if value < 0:
        raise ValueError(f'varint of negative {value}')
    while value > 0x7F:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)


def get(view: memoryview, at: int, end: int, *, max_bytes: int,
        minimal: bool = False) -> tuple[int, int]:
    """
    Return (value, position after it) of the varint at `at`, reading no further than `end`.

    Raise VarintError when it runs past `end`, is longer than `max_bytes` or, with
    `minimal`, has a redundant zero last byte.
    """
    value = shift = 0
    for i in range(max_bytes):
        if at >= end:
            raise VarintError('truncated varint')
        byte = view[at]
        at += 1
        value |= (byte & 0x7F) << shift
        if not byte & 0x80:
            if minimal and byte == 0 and i:
                raise VarintError('overlong varint')
            return value, at
        shift += 7
    raise VarintError(f'varint longer than {max_bytes} bytes')
