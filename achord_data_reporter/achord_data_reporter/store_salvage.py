"""
Read every intact row out of a damaged SQLite file, page by page, without SQLite.

SQLite refuses a file whose b-tree is damaged (or stops at the first bad page), so a store
with one bad page would lose every row behind it. This reads the file format directly
(https://www.sqlite.org/fileformat2.html): the committed frames of the -wal file are laid
over the main file, the schema table gives each table's root page, each table's b-tree is
walked and every cell of every leaf decoded; leaf pages that no readable b-tree reaches
(their parent page is the damaged one) are decoded too and given to the one table whose
column types their rows match. Pages on the freelist are never read as data (they hold
deleted rows). A row counts as intact only if its record decodes exactly (sizes add up,
text is UTF-8, every column has its table's type). Rows that the table's primary-key index
lists but no readable page holds, and cells that do not decode, are counted as lost.

Pure: bytes in, rows out; no sqlite3, no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import struct
from typing import Any, Callable, Mapping

_MAGIC = b'SQLite format 3\x00'
_WAL_MAGIC = (0x377f0682, 0x377f0683)
_TABLE_INTERIOR, _TABLE_LEAF, _INDEX_INTERIOR, _INDEX_LEAF = 5, 13, 2, 10
_MAX_PAGES = 1 << 24  # bounds a damaged header's claims


class PageError(ValueError):
    """A page or cell does not decode."""


@dataclass(frozen=True)
class Column:
    """One column of a table: its declared type ('TEXT', 'INTEGER', 'REAL', 'BLOB')."""

    kind: str
    #: The value a row written before the column was added reads as (None: required).
    default: Any = None


@dataclass(frozen=True)
class Table:
    """What a row of one table looks like."""

    columns: tuple[Column, ...]
    #: Number of leading columns that form the primary key.
    key_columns: int


@dataclass
class Salvage:
    """What could be read out of a damaged file."""

    #: Intact rows per table, one per primary key.
    rows: dict[str, list[tuple]] = field(default_factory=dict)
    #: Rows known to have existed that no readable page holds (or whose cell is damaged).
    lost: dict[str, int] = field(default_factory=dict)
    #: Tables whose b-tree was read from its root to every leaf without a damaged page.
    complete: set[str] = field(default_factory=set)
    #: Pages that are neither free, nor a readable part of a b-tree.
    unreadable_pages: int = 0
    #: Why the file could not be read at all ('' if it could).
    error: str = ''

    @property
    def salvaged_rows(self) -> int:
        """Return the number of intact rows."""
        return sum(len(r) for r in self.rows.values())

    @property
    def lost_rows(self) -> int:
        """Return the number of rows known lost."""
        return sum(self.lost.values())


def varint(buf: bytes, pos: int) -> tuple[int, int]:
    """Decode an SQLite varint at `pos`; return (value, next position)."""
    value = 0
    for i in range(9):
        if pos + i >= len(buf):
            raise PageError('varint runs past the page')
        byte = buf[pos + i]
        if i == 8:
            return (value << 8) | byte, pos + 9
        value = (value << 7) | (byte & 0x7f)
        if not byte & 0x80:
            return value, pos + i + 1
    raise AssertionError('unreachable')


def decode_record(payload: bytes) -> tuple:
    """Decode one record (header of serial types, then values); strict about sizes."""
    header_size, pos = varint(payload, 0)
    if header_size < 1 or header_size > len(payload):
        raise PageError(f'record header size {header_size} of a {len(payload)}-byte record')
    types = []
    while pos < header_size:
        serial, pos = varint(payload, pos)
        types.append(serial)
    if pos != header_size:
        raise PageError('record header overruns its size')
    values: list[Any] = []
    for serial in types:
        if serial == 0:
            values.append(None)
        elif serial in (8, 9):
            values.append(serial - 8)
        elif 1 <= serial <= 6:
            size = (0, 1, 2, 3, 4, 6, 8)[serial]
            values.append(int.from_bytes(payload[pos:pos + size], 'big', signed=True))
            pos += size
        elif serial == 7:
            values.append(struct.unpack('>d', payload[pos:pos + 8])[0])
            pos += 8
        elif serial >= 12:
            size = (serial - 12) // 2
            data = payload[pos:pos + size]
            if len(data) != size:
                raise PageError('record value runs past its payload')
            if serial % 2:
                try:
                    values.append(data.decode('utf-8'))
                except UnicodeDecodeError:
                    raise PageError('text value is not UTF-8') from None
            else:
                values.append(bytes(data))
            pos += size
        else:
            raise PageError(f'reserved serial type {serial}')
        if pos > len(payload):
            raise PageError('record value runs past its payload')
    if pos != len(payload):
        raise PageError(f'record is {len(payload)} bytes, its values {pos}')
    return tuple(values)


def conform(values: tuple, table: Table) -> tuple | None:
    """Return the row as the table's columns (defaults filled in), or None if it is not one."""
    columns = table.columns
    if len(values) > len(columns):
        return None
    out = []
    for i, column in enumerate(columns):
        if i >= len(values):
            if column.default is None:
                return None
            out.append(column.default)
            continue
        value = values[i]
        if column.kind == 'TEXT' and isinstance(value, str):
            out.append(value)
        elif column.kind == 'INTEGER' and isinstance(value, int):
            out.append(value)
        elif column.kind == 'REAL' and isinstance(value, (int, float)):
            out.append(float(value))
        elif column.kind == 'BLOB' and isinstance(value, bytes):
            out.append(value)
        else:
            return None
    return tuple(out)


def _wal_checksum(data: bytes, big_endian: bool, s0: int, s1: int) -> tuple[int, int]:
    words = struct.unpack(('>' if big_endian else '<') + f'{len(data) // 4}I', data)
    for i in range(0, len(words), 2):
        s0 = (s0 + words[i] + s1) & 0xffffffff
        s1 = (s1 + words[i + 1] + s0) & 0xffffffff
    return s0, s1


def wal_pages(wal: bytes) -> tuple[int, dict[int, bytes], int]:
    """Return (page size, committed pages by number, database pages) of a -wal file."""
    if len(wal) < 32:
        return 0, {}, 0
    magic, _, page_size, _, salt1, salt2, c1, c2 = struct.unpack('>8I', wal[:32])
    if magic not in _WAL_MAGIC or page_size < 512 or page_size > 65536 or \
            page_size & (page_size - 1):
        return 0, {}, 0
    big = magic == 0x377f0683
    s0, s1 = _wal_checksum(wal[:24], big, 0, 0)
    if (s0, s1) != (c1, c2):
        return 0, {}, 0
    committed: dict[int, bytes] = {}
    pending: dict[int, bytes] = {}
    db_pages = 0
    pos = 32
    while pos + 24 + page_size <= len(wal):
        number, commit, f1, f2, k1, k2 = struct.unpack('>6I', wal[pos:pos + 24])
        page = wal[pos + 24:pos + 24 + page_size]
        s0, s1 = _wal_checksum(wal[pos:pos + 8], big, s0, s1)
        s0, s1 = _wal_checksum(page, big, s0, s1)
        if (f1, f2) != (salt1, salt2) or (s0, s1) != (k1, k2) or number == 0:
            break  # the end of the valid log, as SQLite reads it
        pending[number] = page
        if commit:
            committed.update(pending)
            pending.clear()
            db_pages = commit
        pos += 24 + page_size
    return page_size, committed, db_pages


class _File:
    """The pages of a database file with its committed WAL frames laid over it."""

    def __init__(self, data: bytes, wal: bytes) -> None:
        wal_size, frames, wal_db_pages = wal_pages(wal)
        header = frames.get(1, data)[:100]
        size = 0
        if header[:16] == _MAGIC:
            size = struct.unpack('>H', header[16:18])[0]
            size = 65536 if size == 1 else size
        if size < 512 or size > 65536 or size & (size - 1):
            size = wal_size or 4096
            header = b''
        self.page_size = size
        reserved = header[20] if len(header) > 20 else 0
        self.usable = size - reserved
        if self.usable < 480:
            self.usable = size
        self._data = data
        self._frames = frames if wal_size == size else {}
        self.count = min(_MAX_PAGES, max(len(data) // size, wal_db_pages or 0,
                                         max(self._frames, default=0)))
        self.header = header

    def page(self, number: int) -> bytes:
        if number < 1 or number > self.count:
            raise PageError(f'page {number} is outside the file (1..{self.count})')
        frame = self._frames.get(number)
        if frame is not None:
            return frame
        start = (number - 1) * self.page_size
        page = self._data[start:start + self.page_size]
        if len(page) != self.page_size:
            raise PageError(f'page {number} is cut short')
        return page


def _u16(buf: bytes, pos: int) -> int:
    return (buf[pos] << 8) | buf[pos + 1]


def _u32(buf: bytes, pos: int) -> int:
    return struct.unpack_from('>I', buf, pos)[0]


class _Reader:
    """Decodes b-tree pages of one file."""

    def __init__(self, file: _File) -> None:
        self.file = file
        self.used: set[int] = set()  # pages that were read as part of a b-tree or overflow

    def cells(self, number: int) -> tuple[int, list[int], int, bytes]:
        """Return (page type, cell offsets, right-most child, page) of a b-tree page."""
        page = self.file.page(number)
        off = 100 if number == 1 else 0
        kind = page[off]
        if kind not in (_TABLE_INTERIOR, _TABLE_LEAF, _INDEX_INTERIOR, _INDEX_LEAF):
            raise PageError(f'page {number} is not a b-tree page (type {kind})')
        count = _u16(page, off + 3)
        leaf = kind in (_TABLE_LEAF, _INDEX_LEAF)
        start = off + (8 if leaf else 12)
        if start + 2 * count > self.file.usable:
            raise PageError(f'page {number} claims {count} cells')
        right = 0 if leaf else _u32(page, off + 8)
        offsets = [_u16(page, start + 2 * i) for i in range(count)]
        for cell in offsets:
            if cell < start + 2 * count or cell >= self.file.usable:
                raise PageError(f'page {number} has a cell pointer {cell} outside its content')
        return kind, offsets, right, page

    def payload(self, page: bytes, pos: int, size: int, *, index: bool) -> bytes:
        """Return a cell's payload of `size` bytes starting at `pos`, with its overflow."""
        usable = self.file.usable
        most = ((usable - 12) * 64 // 255 - 23) if index else usable - 35
        least = (usable - 12) * 32 // 255 - 23
        if size <= most:
            local = size
        else:
            local = least + (size - least) % (usable - 4)
            if local > most:
                local = least
        if pos + local > usable:
            raise PageError('cell runs past its page')
        out = bytearray(page[pos:pos + local])
        if local == size:
            return bytes(out)
        if pos + local + 4 > usable:
            raise PageError('overflow pointer runs past its page')
        nxt = _u32(page, pos + local)
        seen: set[int] = set()
        while len(out) < size:
            if nxt in seen or nxt == 0:
                raise PageError('overflow chain ends early or loops')
            seen.add(nxt)
            over = self.file.page(nxt)
            out += over[4:usable][:size - len(out)]
            nxt = _u32(over, 0)
        self.used.update(seen)
        return bytes(out)

    def table_cell(self, page: bytes, pos: int) -> tuple:
        size, pos = varint(page, pos)
        _, pos = varint(page, pos)  # rowid
        return decode_record(self.payload(page, pos, size, index=False))

    def index_cell(self, page: bytes, pos: int, interior: bool) -> tuple:
        if interior:
            pos += 4
        size, pos = varint(page, pos)
        return decode_record(self.payload(page, pos, size, index=True))

    def walk(self, root: int, *, index: bool, visited: set[int]
             ) -> tuple[list[tuple], int, bool]:
        """Return (records, cells that did not decode, whether every page read) of a b-tree."""
        records: list[tuple] = []
        bad = 0
        whole = True
        stack = [root]
        while stack:
            number = stack.pop()
            if number in visited:
                whole = False  # a loop or a page shared by two trees: damage
                continue
            visited.add(number)
            try:
                kind, offsets, right, page = self.cells(number)
                if (kind in (_INDEX_INTERIOR, _INDEX_LEAF)) != index:
                    raise PageError(f'page {number} belongs to another kind of tree')
            except PageError:
                visited.discard(number)  # left for the orphan scan to judge
                whole = False
                continue
            self.used.add(number)
            interior = kind in (_TABLE_INTERIOR, _INDEX_INTERIOR)
            if interior:
                stack.append(right)
            for cell in offsets:
                try:
                    if interior:
                        stack.append(_u32(page, cell))
                    if kind == _TABLE_LEAF:
                        records.append(self.table_cell(page, cell))
                    elif index:
                        records.append(self.index_cell(page, cell, interior))
                except (PageError, struct.error, IndexError):
                    bad += 1
                    whole = False
        return records, bad, whole

    def free_pages(self) -> set[int]:
        """Return the freelist's pages (trunks and leaves), as far as it reads."""
        header = self.file.header
        if len(header) < 40:
            return set()
        free: set[int] = set()
        trunk = _u32(header, 32)
        while trunk and trunk not in free and 1 < trunk <= self.file.count:
            free.add(trunk)
            try:
                page = self.file.page(trunk)
            except PageError:
                break
            count = _u32(page, 4)
            if count > self.file.usable // 4 - 2:
                break
            free.update(n for n in struct.unpack_from(f'>{count}I', page, 8)
                        if 1 < n <= self.file.count)
            trunk = _u32(page, 0)
        return free


def _schema(reader: _Reader) -> dict[str, int]:
    """Return root page by name from the schema table (page 1), as far as it reads."""
    records, _, _ = reader.walk(1, index=False, visited=set())
    roots = {}
    for record in records:
        if len(record) == 5 and isinstance(record[1], str) and isinstance(record[3], int):
            roots[record[1]] = record[3]
    return roots


def salvage(data: bytes, wal: bytes, tables: Mapping[str, Table], *,
            check: Callable[[str, tuple], bool] = lambda table, row: True) -> Salvage:
    """
    Return every intact row of `tables` in a database file (and its -wal content).

    `check(table, row)` may refuse a row that decodes but is damaged (a checksum column):
    it then counts as lost, and never takes the place of an intact row with its key.
    """
    result = Salvage(rows={name: [] for name in tables}, lost={name: 0 for name in tables})
    file = _File(data, wal)
    if file.count == 0:
        result.error = 'the file holds no pages'
        return result
    reader = _Reader(file)
    roots = _schema(reader)
    visited: set[int] = {1}
    found: dict[str, dict[tuple, tuple]] = {name: {} for name in tables}
    listed: dict[str, set[tuple]] = {}
    for name, table in tables.items():
        root = roots.get(name)
        if root is None:
            continue
        records, bad, whole = reader.walk(root, index=False, visited=visited)
        for record in records:
            row = conform(record, table)
            if row is None or not check(name, row):
                bad += 1
            else:
                found[name].setdefault(row[:table.key_columns], row)
        result.lost[name] += bad
        if whole and not bad:
            result.complete.add(name)
        index_root = roots.get(f'sqlite_autoindex_{name}_1')
        if index_root is not None:
            keys, _, _ = reader.walk(index_root, index=True, visited=visited)
            listed[name] = {tuple(k[:table.key_columns]) for k in keys
                            if len(k) == table.key_columns + 1}
    free = reader.free_pages()
    unread = []
    for number in range(2, file.count + 1):
        if number in visited or number in reader.used or number in free:
            continue
        try:
            kind, offsets, _, page = reader.cells(number)
        except PageError:
            unread.append(number)
            continue
        if kind != _TABLE_LEAF:
            continue  # an orphaned interior page: its leaves are scanned on their own
        for cell in offsets:
            try:
                record = reader.table_cell(page, cell)
            except (PageError, struct.error, IndexError):
                continue
            owners = [(name, row) for name, table in tables.items()
                      if (row := conform(record, table)) is not None and check(name, row)]
            if len(owners) == 1:
                name, row = owners[0]
                found[name].setdefault(row[:tables[name].key_columns], row)
                result.complete.discard(name)
    # Overflow pages of orphaned rows are known only once those rows were read.
    result.unreadable_pages = sum(1 for n in unread if n not in reader.used)
    for name, rows in found.items():
        result.rows[name] = list(rows.values())
        missing = len(listed.get(name, set()) - rows.keys())
        result.lost[name] = max(result.lost[name], missing)
    return result
