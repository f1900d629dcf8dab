"""
End-to-end authentication of Envelopes and Acks with the team key (HMAC-SHA256).

The source reporter tags every Envelope and the receiving reporter every Ack, so a relay, a
bridge or a local DDS participant without the key can neither forge nor alter one: every
field that decides what happens to the data is covered. Only `stamp` is not (it is
informational and does not survive a float round trip exactly).

Envelope tag over: source, destination, topic, type_name, data_class, seq, codec, raw_size,
epoch, floor, the skip flag and the payload. Ack tag over: source, destination, topic,
cumulative, every range, epoch, max_message_bytes (v2: a forged limit would make a source
drop data as refused). Strings and byte strings are length-prefixed, numbers fixed width, and
each kind has its own subkey and label, so no two messages share an encoding.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import struct

from achord_common.team_key import derive, TeamKeys
from achord_data_reporter.records import AckData, EnvelopeData

TAG_BYTES = 16
_ENVELOPE_LABEL = b'achord envelope v1\x00'
_ACK_LABEL = b'achord ack v2\x00'
_ENVELOPE_FIXED = struct.Struct('!BQBIQQB')
_ACK_FIXED = struct.Struct('!QQQI')
_RANGE = struct.Struct('!QQ')
_LENGTH = struct.Struct('!I')


class Check(enum.Enum):
    """What verification says about one message."""

    VALID = 'valid'
    VALID_PREVIOUS_KEY = 'valid_previous_key'  # a peer that has not rotated yet
    MISSING = 'missing'  # no tag: the peer runs without a key, or a forgery
    BAD = 'bad'  # a tag that does not match: altered, forged, or another team's key
    OPEN = 'open'  # this node runs without a key and checks nothing


def _text(mac, value: str) -> None:
    data = value.encode('utf-8')
    mac.update(_LENGTH.pack(len(data)))
    mac.update(data)


def _envelope_tag(key: bytes, env: EnvelopeData) -> bytes:
    mac = hmac.new(key, _ENVELOPE_LABEL, hashlib.sha256)
    for text in (env.source, env.destination, env.topic, env.type_name):
        _text(mac, text)
    mac.update(_ENVELOPE_FIXED.pack(env.data_class, env.seq, env.codec, env.raw_size,
                                    env.epoch, env.floor, int(env.is_skip_marker)))
    mac.update(_LENGTH.pack(len(env.payload)))
    mac.update(env.payload)
    return mac.digest()[:TAG_BYTES]


def _ack_tag(key: bytes, ack: AckData) -> bytes:
    mac = hmac.new(key, _ACK_LABEL, hashlib.sha256)
    for text in (ack.source, ack.destination, ack.topic):
        _text(mac, text)
    mac.update(_ACK_FIXED.pack(ack.cumulative, ack.epoch, ack.max_message_bytes,
                               len(ack.ranges)))
    for first, last in ack.ranges:
        mac.update(_RANGE.pack(first, last))
    return mac.digest()[:TAG_BYTES]


class EndToEndAuth:
    """Tag and check Envelopes and Acks with a team's keys (or nothing, running open)."""

    def __init__(self, keys: TeamKeys) -> None:
        accepted = keys.accepted()
        self._envelope_keys = tuple(derive(k, 'envelope') for k in accepted)
        self._ack_keys = tuple(derive(k, 'ack') for k in accepted)

    @property
    def enabled(self) -> bool:
        """Return whether messages are tagged and checked."""
        return bool(self._envelope_keys)

    def sign_envelope(self, env: EnvelopeData) -> bytes:
        """Return the tag of an Envelope (empty running open)."""
        return _envelope_tag(self._envelope_keys[0], env) if self._envelope_keys else b''

    def sign_ack(self, ack: AckData) -> bytes:
        """Return the tag of an Ack (empty running open)."""
        return _ack_tag(self._ack_keys[0], ack) if self._ack_keys else b''

    def check_envelope(self, env: EnvelopeData) -> Check:
        """Say whether an Envelope's tag is valid, with the current or the previous key."""
        return self._check(env.auth, self._envelope_keys, lambda k: _envelope_tag(k, env))

    def check_ack(self, ack: AckData) -> Check:
        """Say whether an Ack's tag is valid, with the current or the previous key."""
        return self._check(ack.auth, self._ack_keys, lambda k: _ack_tag(k, ack))

    @staticmethod
    def _check(tag: bytes, keys: tuple[bytes, ...], compute) -> Check:
        if not keys:
            return Check.OPEN
        if not tag:
            return Check.MISSING
        try:
            for i, key in enumerate(keys):
                if hmac.compare_digest(compute(key), tag):
                    return Check.VALID if i == 0 else Check.VALID_PREVIOUS_KEY
        except struct.error:  # a field out of its message range: not a real message
            return Check.BAD
        return Check.BAD
