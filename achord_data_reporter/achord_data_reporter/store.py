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
(with its -wal/-shm files) and a fresh store is started: never deleted, never half-used. Before
the fresh store is used, every intact row is salvaged out of the damaged file into it
(`store_salvage`, which reads the file page by page, so one bad page loses only the rows it
held); `salvage` says how many rows were salvaged and lost. If anything on the sending side
(next sequence numbers, queued messages, shed points) was damaged, the fresh store takes a new
epoch and renumbers the salvaged queued messages of each topic from 1 in their order: a
receiver then starts those streams afresh instead of waiting for a lost sequence number.
A file written by a newer schema is moved aside without salvage.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import datetime
import fcntl
import itertools
import os
import sqlite3
import time
from typing import Any, Callable, IO, Iterable, Sequence
import zlib

from achord_common.payload_codec import CodecError, decompress
from achord_data_reporter.ack_ranges import decode_ranges
from achord_data_reporter.store_salvage import Column, conform, salvage, Table

SCHEMA_VERSION = '3'
#: Largest integer a store holds (SQLite's signed 64 bits); a message's uint64 fields may pass it.
MAX_STORED_INT = 2**63 - 1

# Every row carries a CRC-32 of its other columns (`row_crc`): SQLite checks its b-trees,
# not the bytes of a value, so a damaged payload would otherwise read back as a good one.
_CRC = 'crc INTEGER NOT NULL DEFAULT -1'
_SCHEMA = (
    f'CREATE TABLE IF NOT EXISTS meta(key TEXT PRIMARY KEY, value TEXT NOT NULL, {_CRC})',
    'CREATE TABLE IF NOT EXISTS next_seq(topic TEXT PRIMARY KEY, next_seq INTEGER NOT NULL, '
    f'{_CRC})',
    'CREATE TABLE IF NOT EXISTS send_queue(destination TEXT NOT NULL, topic TEXT NOT NULL, '
    'seq INTEGER NOT NULL, codec INTEGER NOT NULL, raw_size INTEGER NOT NULL, '
    f'stamp REAL NOT NULL, payload BLOB NOT NULL, {_CRC}, PRIMARY KEY(destination, topic, seq))',
    'CREATE TABLE IF NOT EXISTS send_skip(destination TEXT NOT NULL, topic TEXT NOT NULL, '
    f'skip_through INTEGER NOT NULL, acked INTEGER NOT NULL, {_CRC}, '
    'PRIMARY KEY(destination, topic))',
    'CREATE TABLE IF NOT EXISTS local_seen(topic TEXT NOT NULL, slot INTEGER NOT NULL, '
    f'n INTEGER NOT NULL, stamp_ns INTEGER NOT NULL, pub_seq INTEGER NOT NULL, {_CRC}, '
    'PRIMARY KEY(topic, slot))',
    'CREATE TABLE IF NOT EXISTS recv_state(source TEXT NOT NULL, topic TEXT NOT NULL, '
    'data_class INTEGER NOT NULL, type_name TEXT NOT NULL, cumulative INTEGER NOT NULL, '
    "ranges TEXT NOT NULL, epoch INTEGER NOT NULL DEFAULT 0, retired TEXT NOT NULL DEFAULT '', "
    f'{_CRC}, PRIMARY KEY(source, topic))',
    'CREATE TABLE IF NOT EXISTS recv_held(source TEXT NOT NULL, topic TEXT NOT NULL, '
    f'seq INTEGER NOT NULL, payload BLOB NOT NULL, {_CRC}, PRIMARY KEY(source, topic, seq))',
    'CREATE TABLE IF NOT EXISTS recv_pending(source TEXT NOT NULL, topic TEXT NOT NULL, '
    'epoch INTEGER NOT NULL, seq INTEGER NOT NULL, data_class INTEGER NOT NULL, '
    f'type_name TEXT NOT NULL, payload BLOB NOT NULL, {_CRC}, '
    'PRIMARY KEY(source, topic, epoch, seq))',
)
# What a store of an older schema needs to read as this one (tables it lacks are created,
# and every table without a crc column gets one: rows written before checksums read crc -1,
# and only the types of their values are checked).
_MIGRATIONS = {
    '1': ('ALTER TABLE recv_state ADD COLUMN epoch INTEGER NOT NULL DEFAULT 0',
          "ALTER TABLE recv_state ADD COLUMN retired TEXT NOT NULL DEFAULT ''",
          # Schema 1 had no pending table (only development builds had one without epoch).
          'DROP TABLE recv_pending', _SCHEMA[-1]),
    '2': (),
}


def _add_checksums(db: sqlite3.Connection) -> None:
    """Give every table of an older schema its crc column."""
    for (table,) in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")\
            .fetchall():
        names = [row[1] for row in db.execute(f'PRAGMA table_info({table})')]
        if 'crc' not in names:
            db.execute(f'ALTER TABLE {table} ADD COLUMN {_CRC}')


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


@dataclass(frozen=True)
class SalvageSummary:
    """What was carried over from a store that had to be moved aside."""

    salvaged_rows: int
    lost_rows: int
    unreadable_pages: int
    #: Queued messages among the salvaged rows (sent again from the fresh store).
    queued_messages: int
    #: Whether the fresh store kept the old epoch (nothing of the sending side was damaged).
    epoch_kept: bool
    #: Why nothing was salvaged ('' if rows were salvaged).
    skipped: str = ''

    def describe(self) -> str:
        """Return the counts as one log phrase."""
        if self.skipped:
            return f'nothing salvaged ({self.skipped})'
        epoch = ('epoch kept' if self.epoch_kept else
                 'new epoch, queued messages renumbered from 1 per topic')
        return (f'salvaged {self.salvaged_rows} rows ({self.queued_messages} queued messages), '
                f'lost {self.lost_rows} rows, {self.unreadable_pages} unreadable pages; {epoch}')


def _table_shapes() -> dict[str, Table]:
    """Return each table's column types and key length, read from the schema itself."""
    db = sqlite3.connect(':memory:')
    try:
        for statement in _SCHEMA:
            db.execute(statement)
        shapes = {}
        for (name,) in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'"):
            columns, keys = [], 0
            for _, _, kind, _, default, pk in db.execute(f'PRAGMA table_info({name})'):
                value = None
                if default is not None:
                    value = default.strip("'") if kind == 'TEXT' else int(default)
                columns.append(Column(kind, value))
                keys += pk > 0
            shapes[name] = Table(tuple(columns), keys)
        return shapes
    finally:
        db.close()


_SHAPES = _table_shapes()


_KINDS = {name: tuple(c.kind for c in table.columns[:-1]) for name, table in _SHAPES.items()}
_CAST = {'TEXT': str, 'INTEGER': int, 'REAL': float}


def row_crc(table: str, values: Sequence[Any]) -> int:
    """Return the CRC-32 of a row's columns (all but crc), each as its column type reads."""
    kinds = _KINDS[table]
    scalars = repr(tuple(_CAST[k](v) for k, v in zip(kinds, values) if k != 'BLOB'))
    crc = zlib.crc32(scalars.encode())
    for kind, value in zip(kinds, values):
        if kind == 'BLOB':
            crc = zlib.crc32(value, crc)
    return crc


def _with_crc(table: str, rows: Iterable[Sequence[Any]]) -> list[tuple]:
    return [(*row, row_crc(table, row)) for row in rows]


def _intact(table: str, row: Sequence[Any]) -> bool:
    """
    Return whether a row read back (crc last) matches its checksum (-1: written without).

    Every value must also be of its column's type, as salvage reads it: SQLite keeps a value
    of another type (a blob in a TEXT column), and a row without a checksum has only this check.
    """
    if conform(tuple(row), _SHAPES[table]) is None:
        return False
    try:
        crc = row_crc(table, row[:-1])
    except (TypeError, ValueError):
        return False  # a value of another type than its column (a damaged record header)
    return row[-1] == -1 or row[-1] == crc


_SEND_TABLES = ('next_seq', 'send_queue', 'send_skip')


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


def _renumbered(queue: list[tuple]) -> dict[str, list[tuple]]:
    """Return queued rows numbered 1, 2, ... per topic in their order, and the next seqs."""
    by_topic: dict[str, set[int]] = {}
    for _, topic, seq, *_ in queue:
        by_topic.setdefault(topic, set()).add(seq)
    number = {topic: {seq: i + 1 for i, seq in enumerate(sorted(seqs))}
              for topic, seqs in by_topic.items()}
    rows = [(dest, topic, number[topic][seq], *rest[:-1]) for dest, topic, seq, *rest in queue]
    return {'send_queue': _with_crc('send_queue', rows),
            'next_seq': _with_crc('next_seq', [(topic, len(seqs) + 1)
                                               for topic, seqs in by_topic.items()])}


class Store:
    """The durable state of one reporter node."""

    def __init__(self, path: str, *, seen_capacity: int = 1024,
                 log: Callable[[str], None] | None = None,
                 stamp: Callable[[], str] = _utc_stamp) -> None:
        self.path = path
        self.seen_capacity = seen_capacity
        self.moved_aside: str | None = None
        self.salvage: SalvageSummary | None = None
        self._log = log or (lambda text: None)
        self._stamp = stamp
        self._lock: IO[str] | None = None
        self.commits = 0
        #: The last commit's error while commits fail ('' once one succeeds again).
        self.failing = ''
        self.epoch = 0
        self._reset_staged()
        if path:
            self._take_lock()
        try:
            self._db = self._open()
        except sqlite3.DatabaseError as error:
            if not path:
                raise StoreError(f'in-memory store failed: {error}') from error
            self._move_aside()
            seed = self._salvage(self.moved_aside or '')
            try:
                try:
                    self._db = self._open(seed)
                except sqlite3.Error as refused:
                    if not seed:
                        raise
                    # Salvaged rows the fresh store refuses: start empty, the file keeps them.
                    self.salvage = SalvageSummary(0, 0, 0, 0, False,
                                                  f'the fresh store refused them: {refused}')
                    self._db = self._open()
            except sqlite3.Error as again:
                raise StoreError(f'cannot create a fresh store at {path}: {again}') from again
            assert self.salvage is not None
            self._log(f'store {path} is unreadable ({error}); moved it to {self.moved_aside} '
                      f'and started a fresh store: {self.salvage.describe()}')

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

    def _open(self, seed: dict[str, list[tuple]] | None = None) -> sqlite3.Connection:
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
                db.executemany('INSERT INTO meta VALUES (?, ?, ?)',
                               _with_crc('meta', [('schema', SCHEMA_VERSION)]))
            elif row[0] in _MIGRATIONS:
                for statement in _MIGRATIONS[row[0]]:
                    db.execute(statement)
                _add_checksums(db)
                db.executemany('INSERT OR REPLACE INTO meta VALUES (?, ?, ?)',
                               _with_crc('meta', [('schema', SCHEMA_VERSION)]))
            elif row[0] != SCHEMA_VERSION:
                raise sqlite3.DatabaseError(
                    f'schema version {row[0]!r}, this reporter reads {SCHEMA_VERSION!r}')
            for table, rows in (seed or {}).items():
                if rows:
                    marks = ', '.join('?' * len(rows[0]))
                    db.executemany(f'INSERT OR REPLACE INTO {table} VALUES ({marks})', rows)
            if db.execute("SELECT value FROM meta WHERE key = 'epoch'").fetchone() is None:
                db.executemany('INSERT INTO meta VALUES (?, ?, ?)',
                               _with_crc('meta', [('epoch', str(new_epoch()))]))
            db.execute('COMMIT')
            self._load_raw(db)
        except sqlite3.DatabaseError:
            db.close()
            raise
        return db

    def _move_aside(self) -> None:
        target = f'{self.path}.corrupt-{self._stamp()}'
        try:
            for suffix in ('', '-wal', '-shm'):
                if os.path.exists(self.path + suffix):
                    os.replace(self.path + suffix, target + suffix)
        except OSError as move_error:
            raise StoreError(f'store {self.path} is unreadable and could not be moved aside: '
                             f'{move_error.strerror}') from move_error
        self.moved_aside = target

    def _salvage(self, aside: str) -> dict[str, list[tuple]]:
        """Read the intact rows of the moved file; return what the fresh store starts with."""
        try:
            with open(aside, 'rb') as f:
                data = f.read()
            wal = b''
            if os.path.exists(aside + '-wal'):
                with open(aside + '-wal', 'rb') as f:
                    wal = f.read()
        except OSError as error:
            self.salvage = SalvageSummary(0, 0, 0, 0, False, f'unreadable: {error.strerror}')
            return {}
        try:
            found = salvage(data, wal, _SHAPES, check=_intact)
        except Exception as error:  # noqa: B902 - a parser bug must not stop the node
            self.salvage = SalvageSummary(0, 0, 0, 0, False, f'salvage failed: {error!r}')
            return {}
        meta = {row[0]: row[1] for row in found.rows['meta']}
        if meta.get('schema', SCHEMA_VERSION) not in (SCHEMA_VERSION, *_MIGRATIONS):
            self.salvage = SalvageSummary(0, 0, found.unreadable_pages, 0, False,
                                          f"written by schema {meta['schema']!r}, this "
                                          f'reporter reads {SCHEMA_VERSION!r}')
            return {}
        rows = {name: list(r) for name, r in found.rows.items() if name != 'meta'}
        lost = found.lost_rows
        queue = []
        for row in rows['send_queue']:
            try:  # a damaged payload that still decodes as a row is lost, not sent
                decompress(row[3], row[6], row[4])
                queue.append(row)
            except CodecError:
                lost += 1
        streams = set()
        recv = []
        for row in rows['recv_state']:
            try:
                decode_ranges(row[5])
                [int(e) for e in row[7].split(',') if e]
            except ValueError:
                lost += 1
                continue
            recv.append(row)
            streams.add(row[:2])
        held = [row for row in rows['recv_held'] if row[:2] in streams]
        lost += len(rows['recv_held']) - len(held)
        rows.update(send_queue=queue, recv_state=recv, recv_held=held)
        salvaged = sum(len(r) for r in rows.values())
        epoch = meta.get('epoch', '')
        damaged = len(queue) != len(found.rows['send_queue']) or any(
            found.lost[t] or t not in found.complete for t in _SEND_TABLES)
        nxt = {row[0]: row[1] for row in rows['next_seq']}
        keep = epoch.isdigit() and int(epoch) > 0 and not damaged and all(
            nxt.get(topic, 0) > seq for _, topic, seq, *_ in queue)
        if not keep:
            rows.update(_renumbered(queue), send_skip=[])
            epoch = str(new_epoch())
        rows['meta'] = _with_crc('meta', [('epoch', epoch)])
        self.salvage = SalvageSummary(
            salvaged_rows=salvaged + int(keep), lost_rows=lost,  # and the epoch, if kept
            unreadable_pages=found.unreadable_pages, queued_messages=len(queue),
            epoch_kept=keep)
        return rows

    def _load_raw(self, db: sqlite3.Connection) -> None:
        def read(table: str, order: str = '') -> Iterable[tuple]:
            for row in db.execute(f'SELECT * FROM {table} {order}'):
                if not _intact(table, row):
                    raise sqlite3.DatabaseError(f'a row of {table} fails its checksum: '
                                                f'{row[:3]!r}...')
                yield row[:-1]

        state = StoreState()
        for topic, nxt in read('next_seq'):
            state.next_seq[topic] = int(nxt)
        state.queue = [(d, t, int(q), int(c), int(r), float(st), bytes(p))
                       for d, t, q, c, r, st, p in read('send_queue',
                                                        'ORDER BY destination, topic, seq')]
        for dest, topic, skip, acked in read('send_skip'):
            state.skips[(dest, topic)] = (int(skip), bool(acked))
        for topic, _, n, ts, pub in read('local_seen', 'ORDER BY topic, n'):
            state.seen.setdefault(topic, []).append((int(ts), int(pub)))
            state.seen_next[topic] = max(state.seen_next.get(topic, 0), int(n) + 1)
        for src, topic, dc, type_name, cum, ranges, epoch, retired in read('recv_state'):
            try:
                parsed = decode_ranges(ranges)
                old = tuple(int(e) for e in retired.split(',') if e)
            except ValueError:
                raise sqlite3.DatabaseError(
                    f'receive state of {src}/{topic} is unreadable: ranges {ranges!r}, '
                    f'retired epochs {retired!r}') from None
            state.recv[(src, topic)] = RecvRow(int(dc), type_name, int(cum), parsed,
                                               epoch=int(epoch), retired=old)
        for src, topic, seq, payload in read('recv_held', 'ORDER BY seq'):
            row = state.recv.get((src, topic))
            if row is None:
                raise sqlite3.DatabaseError(f'held message of unknown stream {src}/{topic}')
            row.held[int(seq)] = bytes(payload)
        state.pending = [(src, topic, int(epoch), int(seq), int(dc), type_name, bytes(payload))
                         for src, topic, epoch, seq, dc, type_name, payload in read(
                             'recv_pending', 'ORDER BY source, topic, epoch, seq')]
        meta = dict(read('meta'))
        try:
            self.epoch = int(meta['epoch'])
        except (KeyError, ValueError):
            raise sqlite3.DatabaseError('store epoch is not a number') from None
        self._loaded = state
        self._seen_next = dict(state.seen_next)

    def load(self) -> StoreState:
        """Return what the store held at start-up."""
        return self._loaded

    # -- staging: nothing reaches the file before flush() ------------------------------------

    def _reset_staged(self) -> None:
        #: Payload bytes staged but not committed: what a failing disk keeps in memory.
        self.staged_bytes = 0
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
        self.staged_bytes += len(row[6])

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
        self.staged_bytes += len(payload)

    def stage_release(self, source: str, topic: str, seq: int) -> None:
        """Stage removal of a held message that was delivered."""
        self._held_ops.append((False, (source, topic, seq)))

    def stage_pending(self, row: PendingRow) -> None:
        """Stage a delivery about to be published."""
        self._pending_ins.append(row)
        self.staged_bytes += len(row[6])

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
            db.executemany('INSERT OR REPLACE INTO send_queue VALUES (?, ?, ?, ?, ?, ?, ?, ?)',
                           _with_crc('send_queue', self._q_ins))
            db.executemany('DELETE FROM send_queue WHERE destination = ? AND topic = ? '
                           'AND seq = ?', self._q_del)
            db.executemany('INSERT OR REPLACE INTO next_seq VALUES (?, ?, ?)',
                           _with_crc('next_seq', self._seq.items()))
            db.executemany('INSERT OR REPLACE INTO send_skip VALUES (?, ?, ?, ?, ?)',
                           _with_crc('send_skip', [(d, t, s, int(a))
                                                   for (d, t), (s, a) in self._skip.items()]))
            db.executemany('INSERT OR REPLACE INTO local_seen VALUES (?, ?, ?, ?, ?, ?)',
                           _with_crc('local_seen', self._seen))
            db.executemany('INSERT OR REPLACE INTO recv_state VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)',
                           _with_crc('recv_state', [k + v for k, v in self._recv.items()]))
            for insert, ops in itertools.groupby(self._held_ops, key=lambda op: op[0]):
                rows = [row for _, row in ops]
                if insert:
                    db.executemany('INSERT OR REPLACE INTO recv_held VALUES (?, ?, ?, ?, ?)',
                                   _with_crc('recv_held', rows))
                else:
                    db.executemany('DELETE FROM recv_held WHERE source = ? AND topic = ? '
                                   'AND seq = ?', rows)
            db.executemany('DELETE FROM recv_pending WHERE source = ? AND topic = ? '
                           'AND epoch = ? AND seq = ?', self._pending_del)
            db.executemany('INSERT OR REPLACE INTO recv_pending VALUES (?, ?, ?, ?, ?, ?, ?, ?)',
                           _with_crc('recv_pending', self._pending_ins))
            if self._epoch is not None:
                db.executemany('INSERT OR REPLACE INTO meta VALUES (?, ?, ?)',
                               _with_crc('meta', [('epoch', str(self._epoch))]))
            db.execute('COMMIT')
        except sqlite3.Error as error:
            if db.in_transaction:
                try:
                    db.execute('ROLLBACK')
                except sqlite3.Error:
                    pass  # SQLite rolled back on its own (a full disk does)
            self.failing = str(error)
            raise StoreError(f'store commit failed ({error}); the changes stay staged and are '
                             'retried') from error
        if self._epoch is not None:
            self.epoch = self._epoch
        self._reset_staged()
        self.failing = ''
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
