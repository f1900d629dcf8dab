"""
Reassembly of messages from the pieces DATA segments carry, at the receiver.

A message travels as pieces (byte ranges) in DATA segments: several messages may share a
datagram and a message may span many (framing.py). Reassembly keeps a partial message only
while pieces keep coming (`timeout_s` without one frees it) and within a byte budget, so a
sender that dies mid-message (or a forged piece in open mode) cannot hold memory forever.
Pieces of one message never overlap (a retransmission repeats a whole datagram, which the
ARQ window already rejects when it is a copy), except that a piece may lie inside one that
arrived: a datagram the path no longer carried was rebuilt smaller (path MTU, engine.py)
after the original had arrived after all. Such a piece is a duplicate; any other overlap or
a disagreement about the message's size, topic or flags is contradictory and changes
nothing.
Completed message ids are remembered in a sliding window so a message is delivered once.
"""

from __future__ import annotations

from bisect import bisect_left
from dataclasses import dataclass
import enum
from typing import Iterator

from achord_mm_bridge.auth import SlidingWindow


def chunk_spans(size: int, chunk_bytes: int) -> Iterator[tuple[int, int]]:
    """Yield (start, end) of each chunk of a message of `size` bytes (one empty chunk if 0)."""
    if chunk_bytes < 1:
        raise ValueError(f'chunk size {chunk_bytes} must be >= 1')
    if size == 0:
        yield 0, 0
        return
    for start in range(0, size, chunk_bytes):
        yield start, min(start + chunk_bytes, size)


def chunk_count(size: int, chunk_bytes: int) -> int:
    """Return how many chunks a message of `size` bytes needs."""
    return max(1, -(-size // chunk_bytes))


class Outcome(enum.IntEnum):
    """What happened to one piece."""

    PENDING = 0
    COMPLETE = 1
    DUPLICATE_MESSAGE = 2
    DUPLICATE_CHUNK = 3
    CONTRADICTORY = 4
    TOO_LARGE = 5
    TOO_OLD = 6


@dataclass
class Message:
    """A reassembled message with the metadata its segments carried."""

    msg_id: int
    topic_id: int
    flags: int
    data: bytes


class _Partial:
    __slots__ = ('total', 'topic_id', 'flags', 'starts', 'pieces', 'size', 'progress')

    def __init__(self, total: int, topic_id: int, flags: int, progress: float) -> None:
        self.total = total
        self.topic_id = topic_id
        self.flags = flags
        # Piece starts, sorted, and the piece at each start.
        self.starts: list[int] = []
        self.pieces: dict[int, memoryview | bytes] = {}
        self.size = 0
        self.progress = progress


class Reassembler:
    """Reassemble one sender's messages (one instance per peer and session epoch)."""

    def __init__(self, *, timeout_s: float, max_partial_bytes: int, max_message_bytes: int,
                 done_span: int = 65536) -> None:
        self.timeout_s = timeout_s
        self.max_partial_bytes = max_partial_bytes
        self.max_message_bytes = max_message_bytes
        self.partial: dict[int, _Partial] = {}
        self.partial_bytes = 0
        self.done = SlidingWindow(done_span)
        self.expired = 0
        self.evicted = 0

    def add(self, msg_id: int, offset: int, total: int, topic_id: int, flags: int,
            piece: memoryview | bytes, now: float) -> tuple[Outcome, Message | None]:
        """Add the piece at `offset` of a `total`-byte message; return outcome and message."""
        seen = self.done.seen(msg_id)
        if seen:
            return Outcome.DUPLICATE_MESSAGE, None
        if seen is None:
            return Outcome.TOO_OLD, None
        length = len(piece)
        if offset < 0 or offset + length > total or (length == 0 and total != 0):
            return Outcome.CONTRADICTORY, None
        part = self.partial.get(msg_id)
        if total > self.max_message_bytes:
            if part is not None:
                self._drop(msg_id)
            return Outcome.TOO_LARGE, None
        if part is None:
            if length == total:
                self.done.add(msg_id)
                return Outcome.COMPLETE, Message(msg_id, topic_id, flags, bytes(piece))
            part = _Partial(total, topic_id, flags, now)
            self.partial[msg_id] = part
        elif part.total != total or part.topic_id != topic_id or part.flags != flags:
            return Outcome.CONTRADICTORY, None
        starts = part.starts
        i = bisect_left(starts, offset)
        if i < len(starts) and starts[i] == offset:
            if len(part.pieces[offset]) >= length:
                return Outcome.DUPLICATE_CHUNK, None  # the same piece, or inside it
            return Outcome.CONTRADICTORY, None
        if i < len(starts) and starts[i] < offset + length:
            return Outcome.CONTRADICTORY, None
        if i > 0:
            before = starts[i - 1]
            end = before + len(part.pieces[before])
            if end > offset:
                return (Outcome.DUPLICATE_CHUNK if end >= offset + length
                        else Outcome.CONTRADICTORY), None
        starts.insert(i, offset)
        part.pieces[offset] = piece
        part.progress = now
        part.size += length
        self.partial_bytes += length
        if part.size < total:
            if self.partial_bytes > self.max_partial_bytes:
                self._evict_oldest(keep=msg_id)
            return Outcome.PENDING, None
        del self.partial[msg_id]
        self.partial_bytes -= part.size
        self.done.add(msg_id)
        pieces = part.pieces
        data = b''.join([pieces[start] for start in starts])
        return Outcome.COMPLETE, Message(msg_id, topic_id, flags, data)

    def _drop(self, msg_id: int) -> None:
        self.partial_bytes -= self.partial.pop(msg_id).size

    def restart_clocks(self, now: float) -> None:
        """Count every partial message's timeout from now (its sender is reachable again)."""
        for part in self.partial.values():
            part.progress = now

    def expire(self, now: float) -> int:
        """Free partial messages without a new piece for the timeout; return how many."""
        stale = [mid for mid, p in self.partial.items() if now - p.progress >= self.timeout_s]
        for mid in stale:
            self._drop(mid)
        self.expired += len(stale)
        return len(stale)

    def _evict_oldest(self, *, keep: int) -> None:
        while self.partial_bytes > self.max_partial_bytes and len(self.partial) > 1:
            oldest = next(mid for mid in self.partial if mid != keep)
            self._drop(oldest)
            self.evicted += 1
