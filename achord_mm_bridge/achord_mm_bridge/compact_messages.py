"""
The compact form in which Envelopes and Acks cross the radio (since protocol version 2).

A serialized Envelope spends about 130 bytes of CDR on a 2 KB message: four length-prefixed,
NUL-terminated strings, 64-bit counters that are small, and alignment padding. On a link that
charges airtime per byte that is 6 %, so the bridge sends the same fields compactly and the
receiving bridge rebuilds the CDR before it publishes: every field survives exactly (the Data
Reporter's end-to-end tag covers them, so a change would be caught there too); only CDR's
padding, which carries nothing, is not kept.

Since protocol version 5 the names (source, destination, topic and, for an Envelope,
type_name: `NAME_FIELDS`) are not in the compact form: `compact` returns them apart and the
engine sends them in the message's name header (names.py), in full until the next hop holds
them and then as an index into a per-link, per-session dictionary; `fields` takes them
back from the delivery.

Layout: the other fields in schema order (cdr.ENVELOPE_FIELDS, cdr.ACK_FIELDS); counters and
lengths as unsigned LEB128 varints; 'string' and 'bytes' as a varint length and the bytes (UTF-8);
'u8' one byte; epochs (random 64-bit) 8 bytes little-endian; 'time' 8 bytes (int32 sec,
uint32 nanosec); 'ranges' a varint count, then each range as two zigzag varints: first minus
the previous range's last, and last minus first (small when sorted, exact when not).
The compact form itself is stateless: it decodes alone, whatever was lost or reordered; the
state is all in the name header, which each hop reads and writes with its own dictionary
(a relay resolves the names from its inbound link and sends them on with its outbound
one). The Envelope's payload is the last field written (the rest of the message), so
decoding it copies nothing.
"""

from __future__ import annotations

import struct
from typing import Any, NamedTuple

from achord_mm_bridge import cdr, varint
from achord_mm_bridge.cdr import CdrError

_TIME = struct.Struct('<iI')
_FIXED64 = struct.Struct('<Q')
MAX_VARINT_BYTES = 10
# Fields sent as 8 fixed bytes (random, a varint would take 10).
_FIXED = frozenset({'epoch'})


#: The fields that travel in the name header (names.py), in this order.
ENVELOPE_NAME_FIELDS = ('source', 'destination', 'topic', 'type_name')
ACK_NAME_FIELDS = ('source', 'destination', 'topic')


def _compact_schema(fields: tuple[tuple[str, str], ...],
                    names: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    # Without the names; the Envelope's payload moves to the end: it is the rest of the
    # message, no length.
    kept = tuple(field for field in fields if field[0] not in names)
    payload = tuple(field for field in kept if field[0] == 'payload')
    return tuple(field for field in kept if field[0] != 'payload') + payload


_ENVELOPE = _compact_schema(cdr.ENVELOPE_FIELDS, ENVELOPE_NAME_FIELDS)
_ACK = _compact_schema(cdr.ACK_FIELDS, ACK_NAME_FIELDS)


def _zigzag(value: int) -> int:
    return value * 2 if value >= 0 else -value * 2 - 1


def _unzigzag(value: int) -> int:
    return value >> 1 if not value & 1 else -((value + 1) >> 1)


class _Cursor:
    def __init__(self, data: bytes | memoryview) -> None:
        self.data = memoryview(data)
        self.pos = 0

    def uint(self) -> int:
        try:
            value, self.pos = varint.get(self.data, self.pos, len(self.data),
                                         max_bytes=MAX_VARINT_BYTES)
        except varint.VarintError as error:
            raise CdrError(str(error)) from None
        if value >> 65:
            raise CdrError('varint over 65 bits')
        return value

    def take(self, size: int) -> memoryview:
        end = self.pos + size
        if end > len(self.data):
            raise CdrError('truncated')
        view = self.data[self.pos:end]
        self.pos = end
        return view


def _encode(schema: tuple[tuple[str, str], ...], values: dict[str, Any]) -> bytes:
    out = bytearray()
    tail: bytes | memoryview = b''
    for name, kind in schema:
        value = values[name]
        if name == 'payload':
            tail = value
        elif kind == 'string':
            raw = value.encode('utf-8')
            varint.put(len(raw), out)
            out += raw
        elif kind == 'bytes':
            varint.put(len(value), out)
            out += value
        elif kind == 'u8':
            out.append(value)
        elif kind == 'time':
            out += _TIME.pack(*value)
        elif name in _FIXED:
            out += _FIXED64.pack(value)
        elif kind == 'ranges':
            varint.put(len(value), out)
            previous = 0
            for first, last in value:
                varint.put(_zigzag(first - previous), out)
                varint.put(_zigzag(last - first), out)
                previous = last
        else:  # 'u32', 'u64'
            varint.put(value, out)
    return bytes(out) + tail if tail else bytes(out)


def _decode(schema: tuple[tuple[str, str], ...], data: bytes | memoryview) -> dict[str, Any]:
    cur = _Cursor(data)
    values: dict[str, Any] = {}
    for name, kind in schema:
        if name == 'payload':
            values[name] = cur.take(len(cur.data) - cur.pos)
        elif kind == 'string':
            try:
                values[name] = str(cur.take(cur.uint()), 'utf-8')
            except UnicodeDecodeError:
                raise CdrError(f'{name} is not UTF-8') from None
        elif kind == 'bytes':
            values[name] = cur.take(cur.uint())
        elif kind == 'u8':
            values[name] = cur.take(1)[0]
        elif kind == 'time':
            values[name] = _TIME.unpack(cur.take(_TIME.size))
        elif name in _FIXED:
            values[name] = _FIXED64.unpack(cur.take(8))[0]
        elif kind == 'ranges':
            count = cur.uint()
            if count * 2 > len(cur.data) - cur.pos:
                raise CdrError('truncated ranges')
            ranges = []
            previous = 0
            for _ in range(count):
                first = previous + _unzigzag(cur.uint())
                last = first + _unzigzag(cur.uint())
                if first < 0 or last < 0 or first >> 64 or last >> 64:
                    raise CdrError('range over 64 bits')
                ranges.append((first, last))
                previous = last
            values[name] = ranges
        else:
            value = cur.uint()
            if value >> (32 if kind == 'u32' else 64):
                raise CdrError(f'{name} does not fit {kind}')
            values[name] = value
    if cur.pos != len(cur.data):
        raise CdrError(f'{len(cur.data) - cur.pos} bytes after the last field')
    return values


def _schemas(is_ack: bool) -> tuple[tuple[tuple[str, str], ...], tuple[tuple[str, str], ...]]:
    return (cdr.ACK_FIELDS, _ACK) if is_ack else (cdr.ENVELOPE_FIELDS, _ENVELOPE)


class Route(NamedTuple):
    """What the bridge routes by (data_class and codec are 0 for an Ack)."""

    source: str
    destination: str
    topic: str
    data_class: int = 0
    codec: int = 0


def route(values: dict[str, Any]) -> Route:
    """Return the routing fields of decoded fields."""
    return Route(values['source'], values['destination'], values['topic'],
                 values.get('data_class', 0), values.get('codec', 0))


def name_fields(*, is_ack: bool) -> tuple[str, ...]:
    """Return the fields that travel in the name header, in order."""
    return ACK_NAME_FIELDS if is_ack else ENVELOPE_NAME_FIELDS


def compact(data: bytes | memoryview, *, is_ack: bool
            ) -> tuple[Route, tuple[str, ...], bytes]:
    """
    Return route, names and compact form of a serialized Envelope (or Ack); CdrError if bad.

    The names (`name_fields`) are not in the compact form: the engine carries them.
    """
    fields, schema = _schemas(is_ack)
    values = cdr.read(fields, data)
    names = tuple(values[name] for name in name_fields(is_ack=is_ack))
    return route(values), names, _encode(schema, values)


def fields(data: bytes | memoryview, *, is_ack: bool,
           names: tuple[str, ...]) -> dict[str, Any]:
    """
    Return the fields of a compact message and its names (byte fields as views).

    CdrError if malformed, or if `names` are not one per name field.
    """
    expected = name_fields(is_ack=is_ack)
    if len(names) != len(expected):
        raise CdrError(f'{len(names)} names, expected {len(expected)} ({", ".join(expected)})')
    values = dict(zip(expected, names))
    values.update(_decode(_schemas(is_ack)[1], data))
    return values


def expand(values: dict[str, Any], *, is_ack: bool) -> bytes:
    """Return the serialized (CDR) message of fields decoded by `fields`."""
    try:
        return cdr.write(_schemas(is_ack)[0], values)
    except struct.error as error:  # a value the CDR field cannot hold
        raise CdrError(str(error)) from None
