"""
Chunking of messages into datagram payloads, and their reassembly at the receiver.

Reassembly keeps a partial message only while chunks keep coming (`timeout_s` without one
frees it) and within a byte budget, so a sender that dies mid-message (or a forged chunk in
open mode) cannot hold memory forever.
Completed message ids are remembered in a sliding window so a message is delivered once.
"""

from __future__ import annotations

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
    """What happened to one chunk."""

    PENDING = 0
    COMPLETE = 1
    DUPLICATE_MESSAGE = 2
    DUPLICATE_CHUNK = 3
    CONTRADICTORY = 4
    TOO_LARGE = 5
    TOO_OLD = 6


@dataclass
class Message:
    """A reassembled message with the metadata its chunks carried."""

    msg_id: int
    topic_id: int
    flags: int
    data: bytes


class _Partial:
    __slots__ = ('count', 'topic_id', 'flags', 'chunks', 'missing', 'size', 'progress')

    def __init__(self, count: int, topic_id: int, flags: int, progress: float) -> None:
        self.count = count
        self.topic_id = topic_id
        self.flags = flags
        self.chunks: list[memoryview | bytes | None] = [None] * count
        self.missing = count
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

    def add(self, msg_id: int, index: int, count: int, topic_id: int, flags: int,
            chunk: memoryview | bytes, now: float) -> tuple[Outcome, Message | None]:
        """Add one chunk; return the outcome and the message once it is complete."""
        seen = self.done.seen(msg_id)
        if seen:
            return Outcome.DUPLICATE_MESSAGE, None
        if seen is None:
            return Outcome.TOO_OLD, None
        if count == 1:
            if len(chunk) > self.max_message_bytes:
                return Outcome.TOO_LARGE, None
            self.done.add(msg_id)
            return Outcome.COMPLETE, Message(msg_id, topic_id, flags, bytes(chunk))
        part = self.partial.get(msg_id)
        if part is None:
            part = _Partial(count, topic_id, flags, now)
            self.partial[msg_id] = part
        elif part.count != count or part.topic_id != topic_id or part.flags != flags:
            return Outcome.CONTRADICTORY, None
        if part.chunks[index] is not None:
            return Outcome.DUPLICATE_CHUNK, None
        if part.size + len(chunk) > self.max_message_bytes:
            del self.partial[msg_id]
            self.partial_bytes -= part.size
            return Outcome.TOO_LARGE, None
        part.chunks[index] = chunk
        part.progress = now
        part.missing -= 1
        part.size += len(chunk)
        self.partial_bytes += len(chunk)
        if part.missing:
            if self.partial_bytes > self.max_partial_bytes:
                self._evict_oldest(keep=msg_id)
            return Outcome.PENDING, None
        del self.partial[msg_id]
        self.partial_bytes -= part.size
        self.done.add(msg_id)
        data = b''.join(part.chunks)  # type: ignore[arg-type]
        return Outcome.COMPLETE, Message(msg_id, topic_id, flags, data)

    def restart_clocks(self, now: float) -> None:
        """Count every partial message's timeout from now (its sender is reachable again)."""
        for part in self.partial.values():
            part.progress = now

    def expire(self, now: float) -> int:
        """Free partial messages without a new chunk for the timeout; return how many."""
        stale = [mid for mid, p in self.partial.items() if now - p.progress >= self.timeout_s]
        for mid in stale:
            self.partial_bytes -= self.partial.pop(mid).size
        self.expired += len(stale)
        return len(stale)

    def _evict_oldest(self, *, keep: int) -> None:
        while self.partial_bytes > self.max_partial_bytes and len(self.partial) > 1:
            oldest = next(mid for mid in self.partial if mid != keep)
            self.partial_bytes -= self.partial.pop(oldest).size
            self.evicted += 1
