"""
Authentication of achord_msgs/LinkStatus with the team key (HMAC-SHA256), and its freshness.

The MM bridge publishes link_status on local DDS and the Data Reporter acts on it: a peer's
`connected` and `send_rate_bytes_per_s` decide when and how fast it sends, `queued_bytes`
what the transport still holds, `max_message_bytes` which messages it refuses or withholds.
Unauthenticated, any local DDS participant could stall sending or make data be dropped by
policy. So the bridge tags every LinkStatus with a 'link_status' subkey of the team key, and
numbers it: `epoch` (the bridge's session, the wall clock in ns at its start) and `seq` (one
per publication, from 1). The reporter takes a LinkStatus only if its tag is valid and its
(epoch, seq) is newer than the last one it took: a captured genuine status replayed later is
refused, a restarted bridge (a newer epoch) is followed at once.

The tag covers every field but `auth` itself: header (stamp, frame_id), robot,
max_message_bytes, epoch, seq and every field of every peer, in order. Strings are
length-prefixed UTF-8, numbers fixed width big-endian, floats IEEE doubles (every NaN encoded
as one canonical NaN), after a label of its own, so no other message shares the encoding.

Pure: the messages are read by attribute (achord_msgs objects or any look-alike), so this
base package depends on no message package.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import math
import struct

from achord_common.team_key import derive, TeamKeys

TAG_BYTES = 16
PURPOSE = 'link_status'
_LABEL = b'achord link_status v1\x00'
_HEADER = struct.Struct('!iI')
_FIXED = struct.Struct('!QQQI')
_PEER_FLOATS = ('rtt_s', 'loss', 'goodput_bytes_per_s', 'send_rate_bytes_per_s',
                'tokens_bytes', 'snr_db', 'last_heard_age_s', 'path_rate_bytes_per_s',
                'budget_bytes_per_s', 'min_rtt_s')
_PEER = struct.Struct('!BQ' + 'd' * len(_PEER_FLOATS))
_LENGTH = struct.Struct('!I')


class Verdict(enum.Enum):
    """What the reporter's check says about one LinkStatus."""

    VALID = 'valid'
    VALID_PREVIOUS_KEY = 'valid_previous_key'  # a bridge that has not rotated yet
    OPEN = 'open'  # no key: nothing is checked, every status is taken (as before)
    MISSING = 'missing'  # no tag: a bridge without a key, or a forgery
    BAD = 'bad'  # a tag that does not match: altered, forged, or another team's key
    REPLAYED = 'replayed'  # (epoch, seq) not newer than the last one taken

    @property
    def accepted(self) -> bool:
        """Return whether the status is to be acted on."""
        return self in (Verdict.VALID, Verdict.VALID_PREVIOUS_KEY, Verdict.OPEN)


def _text(mac, value: str) -> None:
    data = value.encode('utf-8')
    mac.update(_LENGTH.pack(len(data)))
    mac.update(data)


def _float(value: float) -> float:
    value = float(value)
    return math.nan if math.isnan(value) else value


def tag(key: bytes, msg) -> bytes:
    """
    Return the tag of a LinkStatus under one 'link_status' subkey (`derive(key, PURPOSE)`).

    Raises struct.error (or TypeError, ValueError) for a field outside its message range.
    """
    mac = hmac.new(key, _LABEL, hashlib.sha256)
    mac.update(_HEADER.pack(msg.header.stamp.sec, msg.header.stamp.nanosec))
    _text(mac, msg.header.frame_id)
    _text(mac, msg.robot)
    mac.update(_FIXED.pack(msg.max_message_bytes, msg.epoch, msg.seq, len(msg.peers)))
    for peer in msg.peers:
        _text(mac, peer.peer)
        mac.update(_PEER.pack(int(bool(peer.connected)), peer.queued_bytes,
                              *(_float(getattr(peer, name)) for name in _PEER_FLOATS)))
    return mac.digest()[:TAG_BYTES]


class LinkStatusSigner:
    """The bridge's side: number and tag every LinkStatus it publishes (number only, open)."""

    def __init__(self, keys: TeamKeys, *, epoch: int) -> None:
        self._key = derive(keys.current, PURPOSE) if keys.current is not None else None
        self.epoch = epoch
        self.seq = 0

    @property
    def enabled(self) -> bool:
        """Return whether statuses are tagged."""
        return self._key is not None

    def sign(self, msg) -> None:
        """Set msg's epoch, next seq and auth (empty without a key), in place."""
        self.seq += 1
        msg.epoch = self.epoch
        msg.seq = self.seq
        msg.auth = tag(self._key, msg) if self._key is not None else b''


class LinkStatusVerifier:
    """The reporter's side: take only authentic LinkStatus newer than the last one taken."""

    def __init__(self, keys: TeamKeys) -> None:
        self._keys = tuple(derive(k, PURPOSE) for k in keys.accepted())
        #: (epoch, seq) of the last status taken (None: none yet).
        self.last: tuple[int, int] | None = None

    @property
    def enabled(self) -> bool:
        """Return whether statuses are checked."""
        return bool(self._keys)

    def check(self, msg) -> Verdict:
        """Say whether to act on msg; a valid, newer one becomes the last taken."""
        if not self._keys:
            return Verdict.OPEN
        auth = bytes(msg.auth)
        if not auth:
            return Verdict.MISSING
        verdict = Verdict.BAD
        try:
            for i, key in enumerate(self._keys):
                if hmac.compare_digest(tag(key, msg), auth):
                    verdict = Verdict.VALID if i == 0 else Verdict.VALID_PREVIOUS_KEY
                    break
        except (struct.error, TypeError, ValueError, OverflowError):
            return Verdict.BAD  # a field out of its message range: not a real message
        if not verdict.accepted:
            return verdict
        number = (int(msg.epoch), int(msg.seq))
        if self.last is not None and number <= self.last:
            return Verdict.REPLAYED
        self.last = number
        return verdict
