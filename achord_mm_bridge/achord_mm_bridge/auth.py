"""
Datagram authentication (truncated HMAC-SHA256) and the per-sender replay window.

A bridge with no key runs open (tag length 0) only when its deployment allows it, and says
so at start-up; with a key every datagram carries a tag over what the sender puts before it
(`implicit`: framing.implicit, the full epoch and seq its header carries only in part),
then header and payload, and anything with a wrong tag is dropped before any state changes.
During a key rotation a second (previous) key is accepted when verifying, never used to
sign. The replay window is also the ARQ receiver's record of which sequence numbers
arrived, so "seen" lives in exactly one place.
"""

from __future__ import annotations

import enum
import hashlib
import hmac

from achord_common.team_key import KeyFileError, load_key  # noqa: F401 - re-exported

from achord_mm_bridge.framing import TAG_BYTES


def _keyed_sha256(key: bytes):
    """
    Return an HMAC-SHA256 object with the key absorbed, to `copy()` per datagram.

    OpenSSL's HMAC object straight from _hashlib skips the pure-Python wrapper of
    `hmac.HMAC` (1.46 vs 1.82 us per 1200-byte datagram here); same API, same tags.
    """
    try:
        import _hashlib
        return _hashlib.hmac_new(key, digestmod='sha256')
    except (ImportError, AttributeError, ValueError):
        return hmac.new(key, digestmod=hashlib.sha256)


class Authenticator:
    """Sign and verify datagrams with one pre-shared key, or pass everything when open."""

    encrypts = False  # aead.AeadSealer is the encrypting counterpart

    def __init__(self, key: bytes | None, *, previous: bytes | None = None) -> None:
        if previous is not None and key is None:
            raise ValueError('a previous key needs a current key')
        self.key = key
        self.tag_bytes = TAG_BYTES if key else 0
        self._inner = _keyed_sha256(key) if key else None
        self._previous = _keyed_sha256(previous) if previous else None
        #: Datagrams that verified only with the previous key (a peer not yet rotated).
        self.verified_with_previous = 0

    @property
    def enabled(self) -> bool:
        """Return whether datagrams are authenticated."""
        return self._inner is not None

    @property
    def overhead_bytes(self) -> int:
        """Return the bytes this adds to a datagram's header and payload."""
        return self.tag_bytes

    def seal(self, plain: bytes, implicit: bytes = b'') -> bytes:
        """Return header and payload with their tag (over `implicit`, then them) appended."""
        if self._inner is None:
            return plain
        mac = self._inner.copy()
        mac.update(implicit)
        mac.update(plain)
        return plain + mac.digest()[:TAG_BYTES]

    def tag(self, data: bytes | memoryview, implicit: bytes = b'') -> bytes:
        """Return the truncated tag of `implicit` and `data` (empty when open)."""
        if self._inner is None:
            return b''
        mac = self._inner.copy()
        mac.update(implicit)
        mac.update(data)
        return mac.digest()[:TAG_BYTES]

    def verify(self, datagram: bytes | memoryview, implicit: bytes = b'') -> bool:
        """Check the tag at the end of a datagram, sealed with `implicit` (true when open)."""
        if self._inner is None:
            return True
        view = memoryview(datagram)
        if len(view) < TAG_BYTES:
            return False
        body, tag = view[:-TAG_BYTES], view[-TAG_BYTES:]
        mac = self._inner.copy()
        mac.update(implicit)
        mac.update(body)
        if hmac.compare_digest(mac.digest()[:TAG_BYTES], tag):
            return True
        if self._previous is None:
            return False
        mac = self._previous.copy()
        mac.update(implicit)
        mac.update(body)
        if hmac.compare_digest(mac.digest()[:TAG_BYTES], tag):
            self.verified_with_previous += 1
            return True
        return False


class Verdict(enum.IntEnum):
    """What the replay window says about one sequence number."""

    ACCEPT = 0
    DUPLICATE = 1
    TOO_OLD = 2
    AHEAD = 3


class ReplayWindow:
    """
    Which sequence numbers of one sender epoch arrived: a cumulative point and a bitmap.

    Every seq < `cum` arrived or was declared abandoned by the sender; bit i of `mask` says
    seq cum + 1 + i arrived (`cum` itself never has). A seq at or beyond cum + span is
    refused: an honest sender never runs that far ahead of what it saw acknowledged.
    """

    __slots__ = ('cum', 'mask', 'span', 'started')

    def __init__(self, span: int) -> None:
        if span < 1:
            raise ValueError(f'replay window span {span} must be >= 1')
        self.span = span
        self.cum = 0
        self.mask = 0
        self.started = False

    def start(self, first_seq: int) -> None:
        """Begin at a sender's declared base (nothing below it will ever be accepted)."""
        self.cum = first_seq
        self.mask = 0
        self.started = True

    def check(self, seq: int) -> Verdict:
        """Say whether seq would be accepted, without recording it."""
        if not self.started:
            return Verdict.ACCEPT
        offset = seq - self.cum
        if offset < 0:
            return Verdict.TOO_OLD
        if offset >= self.span:
            return Verdict.AHEAD
        if offset and (self.mask >> (offset - 1)) & 1:
            return Verdict.DUPLICATE
        return Verdict.ACCEPT

    def accept(self, seq: int) -> Verdict:
        """Record seq if it is new and inside the window; return the verdict either way."""
        if not self.started:
            self.start(seq)
        offset = seq - self.cum
        if offset < 0:
            return Verdict.TOO_OLD
        if offset >= self.span:
            return Verdict.AHEAD
        if offset == 0:
            mask = self.mask
            # Absorb the run of arrivals that now follows cum.
            ones = (~mask & (mask + 1)).bit_length() - 1
            self.cum += 1 + ones
            self.mask = mask >> (ones + 1)
            return Verdict.ACCEPT
        bit = 1 << (offset - 1)
        if self.mask & bit:
            return Verdict.DUPLICATE
        self.mask |= bit
        return Verdict.ACCEPT

    def advance_to(self, base: int) -> None:
        """Forget everything below base: the sender will never send it again."""
        if not self.started:
            self.start(base)
            return
        if base <= self.cum:
            return
        shift = base - self.cum
        base_arrived = (self.mask >> (shift - 1)) & 1
        self.mask >>= shift
        self.cum = base
        if base_arrived:
            self.accept(base)


class SlidingWindow:
    """
    Sliding record of ids seen: the highest one plus a bitmap of the `span` below it.

    For ids that may be lost for good (control frames, abandoned messages): a hole never
    blocks the window, and anything older than the span counts as seen.
    """

    __slots__ = ('highest', 'mask', 'span', '_keep')

    def __init__(self, span: int) -> None:
        if span < 1:
            raise ValueError(f'sliding window span {span} must be >= 1')
        self.span = span
        self.highest = -1
        self.mask = 0
        self._keep = (1 << span) - 1

    def seen(self, ident: int) -> bool | None:
        """Return True if seen, False if not, None if too old to tell."""
        if ident > self.highest:
            return False
        back = self.highest - ident
        if back >= self.span:
            return None
        return bool((self.mask >> back) & 1)

    def add(self, ident: int) -> None:
        """Record an id as seen."""
        if ident > self.highest:
            shift = ident - self.highest
            self.mask = ((self.mask << shift) | 1) & self._keep
            self.highest = ident
        else:
            self.mask |= 1 << (self.highest - ident)

    def accept(self, ident: int) -> Verdict:
        """Record an id if fresh; say DUPLICATE or TOO_OLD otherwise."""
        seen = self.seen(ident)
        if seen is None:
            return Verdict.TOO_OLD
        if seen:
            return Verdict.DUPLICATE
        self.add(ident)
        return Verdict.ACCEPT
