"""
Crash-safe store of the reporter's queues and receive state (SQLite, WAL, batched commits).

One file per node. Changes are staged in memory and committed together every commit period
(`flush`), with no fsync per message: WAL with synchronous=NORMAL survives a kill -9 of the
process (what the OS has been given is kept); only a power loss can take the last commits.
The reporter sends an Envelope only after the message and its sequence number are committed,
and acknowledges received data only after the receive state is committed. A delivery is
committed as pending in the same transaction as the receive state that accepts it, and its
row is deleted by the next commit, after it was published: a kill between the two publishes
it again at start-up (at least once locally) instead of losing it.

A file that is not a readable store of this schema is renamed to `<file>.corrupt-<UTC time>`
(with its -wal/-shm files) and a fresh store is started: never deleted, never half-used.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import datetime
import fcntl
import itertools
import os
import sqlite3
import time
from typing import Callable, IO

from achord_data_reporter.ack_ranges import decode_ranges

SCHEMA_VERSION = '2'

_SCHEMA = (
    'CREATE TABLE IF NOT EXISTS meta(key TEXT PRIMARY KEY, value TEXT NOT NULL)',
    'CREATE TABLE IF NOT EXISTS next_seq(topic TEXT PRIMARY KEY, next_seq INTEGER NOT NULL)',
    'CREATE TABLE IF NOT EXISTS send_queue(destination TEXT NOT NULL, topic TEXT NOT NULL, '
    'seq INTEGER NOT NULL, codec INTEGER NOT NULL, raw_size INTEGER NOT NULL, '
    'stamp REAL NOT NULL, payload BLOB NOT NULL, PRIMARY KEY(destination, topic, seq))',
    'CREATE TABLE IF NOT EXISTS send_skip(destination TEXT NOT NULL, topic TEXT NOT NULL, '
    'skip_through INTEGER NOT NULL, acked INTEGER NOT NULL, PRIMARY KEY(destination, topic))',
    'CREATE TABLE IF NOT EXISTS local_seen(topic TEXT NOT NULL, slot INTEGER NOT NULL, '
    'n INTEGER NOT NULL, stamp_ns INTEGER NOT NULL, pub_seq INTEGER NOT NULL, '
    'PRIMARY KEY(topic, slot))',
    'CREATE TABLE IF NOT EXISTS recv_state(source TEXT NOT NULL, topic TEXT NOT NULL, '
    'data_class INTEGER NOT NULL, type_name TEXT NOT NULL, cumulative INTEGER NOT NULL, '
    "ranges TEXT NOT NULL, epoch INTEGER NOT NULL DEFAULT 0, retired TEXT NOT NULL DEFAULT '', "
    'PRIMARY KEY(source, topic))',
    'CREATE TABLE IF NOT EXISTS recv_held(source TEXT NOT NULL, topic TEXT NOT NULL, '
    'seq INTEGER NOT NULL, payload BLOB NOT NULL, PRIMARY KEY(source, topic, seq))',
    'CREATE TABLE IF NOT EXISTS recv_pending(source TEXT NOT NULL, topic TEXT NOT NULL, '
    'epoch INTEGER NOT NULL, seq INTEGER NOT NULL, data_class INTEGER NOT NULL, '
    'type_name TEXT NOT NULL, payload BLOB NOT NULL, PRIMARY KEY(source, topic, epoch, seq))',
)
# What a store of an older schema needs to read as this one (tables it lacks are created).
_MIGRATIONS = {
    '1': ('ALTER TABLE recv_state ADD COLUMN epoch INTEGER NOT NULL DEFAULT 0',
          "ALTER TABLE recv_state ADD COLUMN retired TEXT NOT NULL DEFAULT ''",
          # Schema 1 had no pending table (only development builds had one without epoch).
          'DROP TABLE recv_pending', _SCHEMA[-1]),
}

QueueRow = tuple[str, str, int, int, int, float, bytes]
# source, topic, epoch, seq, data_class, type_name, payload: accepted, maybe not published.
PendingRow = tuple[str, str, int, int, int, str, bytes]


class StoreError(RuntimeError):
    """The store cannot be used (not writable, locked by another node, disk error)."""


@dataclass
class RecvRow:
    """Durable state of one receive stream."""

    data_class: int
    type_name: str
    cumulative: int
    ranges: list[tuple[int, int]]
    held: dict[int, bytes] = field(default_factory=dict)
    epoch: int = 0  # 0: not known yet (a store written before epochs)
    retired: tuple[int, ...] = ()


@dataclass
class StoreState:
    """Everything loaded at start-up."""

    next_seq: dict[str, int] = field(default_factory=dict)
    queue: list[QueueRow] = field(default_factory=list)
    skips: dict[tuple[str, str], tuple[int, bool]] = field(default_factory=dict)
    seen: dict[str, list[tuple[int, int]]] = field(default_factory=dict)
    seen_next: dict[str, int] = field(default_factory=dict)
    recv: dict[tuple[str, str], RecvRow] = field(default_factory=dict)
    pending: list[PendingRow] = field(default_factory=list)


_last_epoch = 0


def new_epoch(*, above: int = 0) -> int:
    """
    Return a fresh store epoch: the wall clock in ns, above every one this process made.

    Epochs only move forward, so a receiver can refuse any epoch older than the one it
    follows (a replayed Envelope of a former store cannot reset a stream). A store made
    while the clock was behind gets an epoch that is too small: its receivers answer with
    the newer epoch they know and the reporter moves past it (`above`, Reporter.on_ack).
    Fits a signed 64-bit SQLite integer until the year 2262.
    """
    global _last_epoch
    _last_epoch = max(time.time_ns(), _last_epoch + 1, above + 1)
    return _last_epoch


def _utc_stamp() -> str:
    return datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%dT%H%M%SZ')


class Store:
    """The durable state of one reporter node."""

    def __init__(self, path: str, *, seen_capacity: int = 1024,
                 log: Callable[[str], None] | None = None,
                 stamp: Callable[[], str] = _utc_stamp) -> None:
        self.path = path
        self.seen_capacity = seen_capacity
        self.moved_aside: str | None = None
        self._log = log or (lambda text: None)
        self._stamp = stamp
        self._lock: IO[str] | None = None
        self.commits = 0
        self.epoch = 0
        self._reset_staged()
        if path:
            self._take_lock()
        try:
            self._db = self._open()
        except sqlite3.DatabaseError as error:
            if not path:
                raise StoreError(f'in-memory store failed: {error}') from error
            self._move_aside(error)
            try:
                self._db = self._open()
            except sqlite3.Error as again:
                raise StoreError(f'cannot create a fresh store at {path}: {again}') from again

    def _take_lock(self) -> None:
        directory = os.path.dirname(self.path) or '.'
        try:
            os.makedirs(directory, exist_ok=True)
            self._lock = open(self.path + '.lock', 'a')
        except OSError as error:
            raise StoreError(f'cannot use store directory {directory!r}: {error.strerror} '
                             '(check the store_dir parameter and permissions)') from error
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._lock.close()
            self._lock = None
            raise StoreError(f'store {self.path} is in use by another running node; give each '
                             'node its own robot_id/node name or store_dir') from None

    def _open(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.path or ':memory:', isolation_level=None,
                             check_same_thread=False)
        try:
            if self.path:
                mode = db.execute('PRAGMA journal_mode=WAL').fetchone()[0]
                if str(mode).lower() != 'wal':
                    raise sqlite3.DatabaseError(f'cannot switch to WAL mode (got {mode})')
            db.execute('PRAGMA synchronous=NORMAL')
            check = db.execute('PRAGMA quick_check').fetchone()[0]
            if check != 'ok':
                raise sqlite3.DatabaseError(f'integrity check failed: {check}')
            db.execute('BEGIN IMMEDIATE')
            for statement in _SCHEMA:
                db.execute(statement)
            row = db.execute("SELECT value FROM meta WHERE key = 'schema'").fetchone()
            if row is None:
                db.execute("INSERT INTO meta VALUES ('schema', ?)", (SCHEMA_VERSION,))
            elif row[0] in _MIGRATIONS:
                for statement in _MIGRATIONS[row[0]]:
                    db.execute(statement)
                db.execute("UPDATE meta SET value = ? WHERE key = 'schema'", (SCHEMA_VERSION,))
            elif row[0] != SCHEMA_VERSION:
                raise sqlite3.DatabaseError(
                    f'schema version {row[0]!r}, this reporter reads {SCHEMA_VERSION!r}')
            if db.execute("SELECT value FROM meta WHERE key = 'epoch'").fetchone() is None:
                db.execute("INSERT INTO meta VALUES ('epoch', ?)", (str(new_epoch()),))
            db.execute('COMMIT')
            self._load_raw(db)
        except sqlite3.DatabaseError:
            db.close()
            raise
        return db

    def _move_aside(self, error: Exception) -> None:
        target = f'{self.path}.corrupt-{self._stamp()}'
        try:
            for suffix in ('', '-wal', '-shm'):
                if os.path.exists(self.path + suffix):
                    os.replace(self.path + suffix, target + suffix)
        except OSError as move_error:
            raise StoreError(f'store {self.path} is unreadable ({error}) and could not be '
                             f'moved aside: {move_error.strerror}') from move_error
        self.moved_aside = target
        self._log(f'store {self.path} is unreadable ({error}); moved it to {target} and '
                  'started a fresh store (queued data in the old file is not sent)')

    def _load_raw(self, db: sqlite3.Connection) -> None:
        state = StoreState()
        for topic, nxt in db.execute('SELECT topic, next_seq FROM next_seq'):
            state.next_seq[topic] = int(nxt)
        state.queue = [tuple(r) for r in db.execute(  # type: ignore[misc]
            'SELECT destination, topic, seq, codec, raw_size, stamp, payload FROM send_queue '
            'ORDER BY destination, topic, seq')]
        for dest, topic, skip, acked in db.execute('SELECT * FROM send_skip'):
            state.skips[(dest, topic)] = (int(skip), bool(acked))
        for topic, _, n, ts, pub in db.execute(
                'SELECT topic, slot, n, stamp_ns, pub_seq FROM local_seen ORDER BY topic, n'):
            state.seen.setdefault(topic, []).append((int(ts), int(pub)))
            state.seen_next[topic] = max(state.seen_next.get(topic, 0), int(n) + 1)
        for src, topic, dc, type_name, cum, ranges, epoch, retired in db.execute(
                'SELECT source, topic, data_class, type_name, cumulative, ranges, epoch, '
                'retired FROM recv_state'):
            try:
                parsed = decode_ranges(ranges)
                old = tuple(int(e) for e in retired.split(',') if e)
            except ValueError:
                raise sqlite3.DatabaseError(
                    f'receive state of {src}/{topic} is unreadable: ranges {ranges!r}, '
                    f'retired epochs {retired!r}') from None
            state.recv[(src, topic)] = RecvRow(int(dc), type_name, int(cum), parsed,
                                               epoch=int(epoch), retired=old)
        for src, topic, seq, payload in db.execute(
                'SELECT source, topic, seq, payload FROM recv_held ORDER BY seq'):
            row = state.recv.get((src, topic))
            if row is None:
                raise sqlite3.DatabaseError(f'held message of unknown stream {src}/{topic}')
            row.held[int(seq)] = bytes(payload)
        state.pending = [(src, topic, int(epoch), int(seq), int(dc), type_name, bytes(payload))
                         for src, topic, epoch, seq, dc, type_name, payload in db.execute(
                             'SELECT source, topic, epoch, seq, data_class, type_name, payload '
                             'FROM recv_pending ORDER BY source, topic, epoch, seq')]
        try:
            self.epoch = int(db.execute("SELECT value FROM meta WHERE key = 'epoch'")
                             .fetchone()[0])
        except ValueError:
            raise sqlite3.DatabaseError('store epoch is not a number') from None
        self._loaded = state
        self._seen_next = dict(state.seen_next)

    def load(self) -> StoreState:
        """Return what the store held at start-up."""
        return self._loaded

    # -- staging: nothing reaches the file before flush() ------------------------------------

    def _reset_staged(self) -> None:
        self._q_ins: list[QueueRow] = []
        self._q_del: list[tuple[str, str, int]] = []
        self._seq: dict[str, int] = {}
        self._skip: dict[tuple[str, str], tuple[int, bool]] = {}
        self._seen: list[tuple[str, int, int, int, int]] = []
        self._recv: dict[tuple[str, str], tuple[int, str, int, str, int, str]] = {}
        # Held rows are keyed by seq alone, which a source's new epoch reuses: holds and
        # releases are applied in the order they were staged.
        self._held_ops: list[tuple[bool, tuple]] = []
        self._pending_ins: list[PendingRow] = []
        self._pending_del: list[tuple[str, str, int, int]] = []
        self._epoch: int | None = None

    def stage_epoch(self, epoch: int) -> None:
        """Stage a new epoch for this store (it moves past an epoch a receiver knows)."""
        self._epoch = epoch

    def stage_enqueue(self, row: QueueRow) -> None:
        """Stage one queued message copy (destination, topic, seq, codec, raw, stamp, data)."""
        self._q_ins.append(row)

    def stage_dequeue(self, destination: str, topic: str, seq: int) -> None:
        """Stage removal of an acknowledged or shed message."""
        self._q_del.append((destination, topic, seq))

    def stage_next_seq(self, topic: str, next_seq: int) -> None:
        """Stage the next sequence number of a topic."""
        self._seq[topic] = next_seq

    def stage_skip(self, destination: str, topic: str, skip_through: int, acked: bool) -> None:
        """Stage the shed point of a queue."""
        self._skip[(destination, topic)] = (skip_through, acked)

    def stage_seen(self, topic: str, ident: tuple[int, int]) -> None:
        """Stage the identity of a message taken from a local publisher."""
        n = self._seen_next.get(topic, 0)
        self._seen_next[topic] = n + 1
        self._seen.append((topic, n % self.seen_capacity, n, ident[0], ident[1]))

    def stage_recv_state(self, source: str, topic: str, data_class: int, type_name: str,
                         cumulative: int, ranges: str, epoch: int = 0,
                         retired: tuple[int, ...] = ()) -> None:
        """Stage the received set of a stream."""
        self._recv[(source, topic)] = (data_class, type_name, cumulative, ranges, epoch,
                                       ','.join(str(e) for e in retired))

    def stage_hold(self, source: str, topic: str, seq: int, payload: bytes) -> None:
        """Stage a key message held for in-order delivery."""
        self._held_ops.append((True, (source, topic, seq, payload)))

    def stage_release(self, source: str, topic: str, seq: int) -> None:
        """Stage removal of a held message that was delivered."""
        self._held_ops.append((False, (source, topic, seq)))

    def stage_pending(self, row: PendingRow) -> None:
        """Stage a delivery about to be published."""
        self._pending_ins.append(row)

    def stage_published(self, source: str, topic: str, epoch: int, seq: int) -> None:
        """Stage removal of a pending delivery that was published."""
        self._pending_del.append((source, topic, epoch, seq))

    def staged(self) -> int:
        """Return the number of staged changes."""
        return (len(self._q_ins) + len(self._q_del) + len(self._seq) + len(self._skip)
                + len(self._seen) + len(self._recv) + len(self._held_ops)
                + len(self._pending_ins) + len(self._pending_del)
                + (self._epoch is not None))

    def flush(self) -> int:
        """Commit every staged change in one transaction; return how many there were."""
        count = self.staged()
        if count == 0:
            return 0
        db = self._db
        try:
            db.execute('BEGIN')
            db.executemany('INSERT OR REPLACE INTO send_queue VALUES (?, ?, ?, ?, ?, ?, ?)',
                           self._q_ins)
            db.executemany('DELETE FROM send_queue WHERE destination = ? AND topic = ? '
                           'AND seq = ?', self._q_del)
            db.executemany('INSERT OR REPLACE INTO next_seq VALUES (?, ?)', self._seq.items())
            db.executemany('INSERT OR REPLACE INTO send_skip VALUES (?, ?, ?, ?)',
                           [(d, t, s, int(a)) for (d, t), (s, a) in self._skip.items()])
            db.executemany('INSERT OR REPLACE INTO local_seen VALUES (?, ?, ?, ?, ?)',
                           self._seen)
            db.executemany('INSERT OR REPLACE INTO recv_state VALUES (?, ?, ?, ?, ?, ?, ?, ?)',
                           [k + v for k, v in self._recv.items()])
            for insert, rows in itertools.groupby(self._held_ops, key=lambda op: op[0]):
                db.executemany('INSERT OR REPLACE INTO recv_held VALUES (?, ?, ?, ?)' if insert
                               else 'DELETE FROM recv_held WHERE source = ? AND topic = ? '
                               'AND seq = ?', [row for _, row in rows])
            db.executemany('DELETE FROM recv_pending WHERE source = ? AND topic = ? '
                           'AND epoch = ? AND seq = ?', self._pending_del)
            db.executemany('INSERT OR REPLACE INTO recv_pending VALUES (?, ?, ?, ?, ?, ?, ?)',
                           self._pending_ins)
            if self._epoch is not None:
                db.execute("UPDATE meta SET value = ? WHERE key = 'epoch'", (str(self._epoch),))
            db.execute('COMMIT')
        except sqlite3.Error as error:
            if db.in_transaction:
                db.execute('ROLLBACK')
            raise StoreError(f'store commit failed ({error}); the changes stay staged and are '
                             'retried') from error
        if self._epoch is not None:
            self.epoch = self._epoch
        self._reset_staged()
        self.commits += 1
        return count

    def close(self, *, flush: bool = True) -> None:
        """Close the file, first committing what is staged unless told not to."""
        try:
            if flush:
                self.flush()
        finally:
            self._db.close()
            if self._lock is not None:
                self._lock.close()
                self._lock = None
