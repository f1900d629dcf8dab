"""
The per-session name dictionary of one peer link (since protocol version 5).

Every Envelope names its source, destination, topic and type (an Ack its source, destination
and topic): about 50 bytes that repeat in every message of a stream. Each message the engine
queues to a peer starts with a *name header*; once the peer is known to hold a definition,
the header is a one- or two-byte index instead of the strings.

Name header (in front of the message's bytes, inside its DATA segments, before any codec):
  ref      unsigned LEB128 varint (minimal, at most 3 bytes)
           ref = 0        full form, defines nothing (no names, or the dictionary is full)
           ref = 2k + 2   full form that defines index k (0 <= k < MAX_ENTRIES)
           ref = 2k + 1   short form: the names of index k; nothing else follows
  count    (full form only) varint, at most MAX_NAMES; at least 1 when it defines
  names    (full form only) count times: varint length (at most MAX_NAME_BYTES), UTF-8
The message's own bytes follow the header.

Rules. Sender (`NameEncoder`, one per link and session): an index is assigned to a name tuple
the first time it is queued and never changes within the session; messages carry the full
form with that index until a message that carried the definition is fully acknowledged by
the hop ARQ (`confirm`), and the short form after that; past MAX_ENTRIES tuples, the full
form without an index. Receiver (`NameDecoder`, one per link and peer epoch): a definition
is recorded when the message carrying it is complete, before it is delivered, so a
hop-acknowledged definition is known to every later message; a redefinition with the same
names is a no-op. Either side forgets everything when the session changes (a new epoch on
either end: engine `_new_peer_epoch`, a fresh engine), and the sender's queued messages are
rewritten in full form.
A receiver that meets a short index it does not hold (its state was lost without a new
session: the message that defined it was acknowledged but discarded by reassembly, say)
counts the drop and sets the names-lost flag (framing.FLAG_NAMES_LOST) in its next few ACKs
while that index stays undefined;
the sender then treats every index as unconfirmed (same indexes: no definition ever
changes meaning) and rewrites its queued short forms in full, so the Data Reporter's
end-to-end resend of what was dropped arrives with its names.
Strictness (`NamesError`, counters): a short index the receiver does not hold is
`unknown_name` (e.g. a receiver that lost its state before the sender noticed: the Data
Reporter's end-to-end resend recovers the message); an index out of range, a redefinition
with other names, an overlong or truncated varint, too many names, a name too long or not
UTF-8 are `bad_names`.
"""

from __future__ import annotations

from achord_mm_bridge import varint

#: Entries per link and session; name tuples past it travel in full form.
MAX_ENTRIES = 1024
#: Strings in one name tuple (an Envelope has 4, an Ack 3).
MAX_NAMES = 8
#: Bytes of one name (UTF-8).
MAX_NAME_BYTES = 4096
_MAX_REF_BYTES = 3  # 2 * MAX_ENTRIES + 2 fits 2 bytes; 3 leaves room, strictly bounded
_MAX_SMALL_VARINT_BYTES = 2

Names = tuple[str, ...]
_EMPTY_FULL = b'\x00\x00'  # ref 0, count 0


class NamesError(ValueError):
    """A name header that cannot be resolved; `counter` names the drop."""

    counter = 'bad_names'


class UnknownNameError(NamesError):
    """A short-form index the receiver holds no definition for."""

    counter = 'unknown_name'


def full_header(names: Names, index: int | None) -> bytes:
    """Return the full-form header of `names`, defining `index` (None: defines nothing)."""
    if len(names) > MAX_NAMES:
        raise ValueError(f'{len(names)} names, at most {MAX_NAMES}')
    out = bytearray()
    varint.put(0 if index is None else 2 * index + 2, out)
    varint.put(len(names), out)
    for name in names:
        raw = name.encode('utf-8')
        if len(raw) > MAX_NAME_BYTES:
            raise ValueError(f'a name of {len(raw)} bytes, at most {MAX_NAME_BYTES}')
        varint.put(len(raw), out)
        out += raw
    return bytes(out)


def short_header(index: int) -> bytes:
    """Return the short-form header of `index`."""
    out = bytearray()
    varint.put(2 * index + 1, out)
    return bytes(out)


class NameEncoder:
    """The sender's dictionary towards one peer, for one session."""

    def __init__(self, max_entries: int = MAX_ENTRIES) -> None:
        self.max_entries = max_entries
        self.index: dict[Names, int] = {}
        self.confirmed: set[int] = set()
        #: Messages queued in short form / full form that defines / full form without index.
        self.short = self.defining = self.unindexed = 0

    def header(self, names: Names) -> tuple[bytes, int | None]:
        """
        Return the header for a message of `names` queued now, and the index it defines.

        ValueError for names the header cannot carry (more than MAX_NAMES, or one longer
        than MAX_NAME_BYTES in UTF-8).
        """
        if not names:
            return _EMPTY_FULL, None
        k = self.index.get(names)
        if k is not None and k in self.confirmed:
            self.short += 1
            return short_header(k), None
        if k is None:
            if len(self.index) >= self.max_entries:
                self.unindexed += 1
                return full_header(names, None), None
            header = full_header(names, len(self.index))  # ValueError before any index
            k = self.index[names] = len(self.index)
            self.defining += 1
            return header, k
        self.defining += 1
        return full_header(names, k), k

    def confirm(self, index: int) -> None:
        """Record that the peer holds `index` (a message defining it was fully acked)."""
        self.confirmed.add(index)

    def unconfirm(self) -> None:
        """Send every tuple in full again, with the same indexes (the peer lacks one)."""
        self.confirmed.clear()

    def reset(self) -> None:
        """Forget every index (a new session): the next messages define afresh."""
        self.index.clear()
        self.confirmed.clear()


def _uint(view: memoryview, at: int, max_bytes: int) -> tuple[int, int]:
    try:
        return varint.get(view, at, len(view), max_bytes=max_bytes, minimal=True)
    except varint.VarintError as error:
        raise NamesError(f'name header: {error}') from None


class NameDecoder:
    """The receiver's dictionary of one peer's session."""

    def __init__(self, max_entries: int = MAX_ENTRIES) -> None:
        self.max_entries = max_entries
        self.entries: dict[int, Names] = {}
        #: Short indexes met without a definition and not defined since (names-lost flag).
        self.missing: set[int] = set()

    def read(self, data: bytes | memoryview) -> tuple[Names, int]:
        """
        Return the names of a complete message and where its own bytes start.

        A definition it carries is recorded. Raise `UnknownNameError` for a short index not
        held, `NamesError` for anything malformed (nothing is recorded then).
        """
        view = memoryview(data)
        ref, at = _uint(view, 0, _MAX_REF_BYTES)
        if ref & 1:
            k = ref >> 1
            if k >= self.max_entries:
                raise NamesError(f'short index {k} out of range 0..{self.max_entries - 1}')
            names = self.entries.get(k)
            if names is None:
                if len(self.missing) < self.max_entries:
                    self.missing.add(k)
                raise UnknownNameError(f'short index {k} was never defined in this session')
            return names, at
        k = (ref >> 1) - 1 if ref else None
        if k is not None and k >= self.max_entries:
            raise NamesError(f'definition index {k} out of range 0..{self.max_entries - 1}')
        count, at = _uint(view, at, _MAX_SMALL_VARINT_BYTES)
        if count > MAX_NAMES or (k is not None and count == 0):
            raise NamesError(f'{count} names in a name header (1..{MAX_NAMES} to define)')
        names = []
        for _ in range(count):
            length, at = _uint(view, at, _MAX_SMALL_VARINT_BYTES)
            if length > MAX_NAME_BYTES or at + length > len(view):
                raise NamesError(f'a name of {length} bytes overruns the header')
            try:
                names.append(str(view[at:at + length], 'utf-8'))
            except UnicodeDecodeError:
                raise NamesError('a name is not UTF-8') from None
            at += length
        result = tuple(names)
        if k is not None:
            known = self.entries.get(k)
            if known is None:
                self.entries[k] = result
                self.missing.discard(k)
            elif known != result:
                raise NamesError(f'index {k} redefined as {result!r}, was {known!r}')
        return result, at
