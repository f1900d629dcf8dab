"""A damaged store keeps every intact row: real SQLite files with bytes overwritten in pages."""

import os
import random
import shutil
import sqlite3

from achord_common.payload_codec import compress, Codec
from achord_data_reporter.store import Store
from achord_data_reporter.store_salvage import wal_pages
import pytest

PAGE = 4096
QUEUED = 418


def _payload(i: int) -> bytes:
    # A marker that identifies the row in the raw file, then filler: about 10 rows a page.
    return b'<MSG%05d>' % i + random.Random(i).randbytes(330)


def _build(path: str) -> dict:
    """Write a store like a busy reporter's: queued messages, receive state, held data."""
    s = Store(path)
    for i in range(1, QUEUED + 1):
        topic = 'telemetry' if i % 2 else 'artifacts'
        s.stage_enqueue(('base', topic, i, int(Codec.NONE), 340, 1000.0 + i, _payload(i)))
    s.stage_next_seq('telemetry', QUEUED + 1)
    s.stage_next_seq('artifacts', QUEUED + 1)
    s.stage_recv_state('spot2', 'map', 1, 'std_msgs/msg/String', 7, '9-9', 42)
    s.stage_hold('spot2', 'map', 9, b'held nine')
    s.flush()
    epoch = s.epoch
    s.close()
    with sqlite3.connect(path) as db:
        rows = db.execute('SELECT destination, topic, seq, codec, raw_size, stamp, payload '
                          'FROM send_queue ORDER BY topic, seq').fetchall()
        pages = dict(db.execute(
            "SELECT name, group_concat(pageno) FROM dbstat GROUP BY name").fetchall())
        kinds = dict(db.execute(
            "SELECT pageno, pagetype FROM dbstat WHERE name = 'send_queue'").fetchall())
    db.close()
    return {'rows': rows, 'epoch': epoch, 'kinds': kinds,
            'pages': {k: [int(p) for p in v.split(',')] for k, v in pages.items()}}


def _overwrite(path: str, offset: int, size: int, seed: int) -> bytes:
    data = bytearray(open(path, 'rb').read())
    before = bytes(data)
    data[offset:offset + size] = random.Random(seed).randbytes(size)
    open(path, 'wb').write(bytes(data))
    return before


def _markers_in(raw: bytes) -> set[int]:
    found, pos = set(), raw.find(b'<MSG')
    while pos >= 0:
        found.add(int(raw[pos + 4:pos + 9]))
        pos = raw.find(b'<MSG', pos + 1)
    return found


def _queued_ids(store: Store) -> list[tuple[str, int]]:
    return [(row[1], int(row[6][4:9])) for row in store.load().queue]


def test_random_bytes_in_an_index_page_lose_nothing_and_keep_the_epoch(tmp_path):
    """The issue's case: the file fails its check, yet all 418 queued rows are readable."""
    path = str(tmp_path / 'r.sqlite3')
    built = _build(path)
    index_root = built['pages']['sqlite_autoindex_send_queue_1'][0]
    _overwrite(path, (index_root - 1) * PAGE, PAGE, seed=1)
    logs = []
    s = Store(path, log=logs.append)
    assert s.moved_aside is not None and os.path.exists(s.moved_aside)
    assert s.salvage.queued_messages == QUEUED and s.salvage.lost_rows == 0
    assert s.salvage.epoch_kept and s.epoch == built['epoch']
    loaded = s.load()
    assert sorted(loaded.queue, key=lambda r: (r[1], r[2])) == built['rows']
    assert loaded.next_seq == {'telemetry': QUEUED + 1, 'artifacts': QUEUED + 1}
    assert loaded.recv[('spot2', 'map')].held == {9: b'held nine'}
    assert 'salvaged' in logs[0] and f'({QUEUED} queued messages), lost 0 rows' in logs[0]
    s.close()
    again = Store(path)  # the fresh store is a sound store: no second move
    assert again.moved_aside is None and len(again.load().queue) == QUEUED


def test_a_destroyed_interior_page_loses_no_row_below_it(tmp_path):
    """The page scan reaches the leaves under a bad interior page, which SQLite cannot."""
    path = str(tmp_path / 'r.sqlite3')
    built = _build(path)
    root = built['pages']['send_queue'][0]
    assert built['kinds'][root] == 'internal'
    _overwrite(path, (root - 1) * PAGE, PAGE, seed=2)
    s = Store(path)
    assert s.salvage.queued_messages == QUEUED and s.salvage.lost_rows == 0
    # The queue's b-tree was damaged: a new epoch, each topic renumbered from 1 in order.
    assert not s.salvage.epoch_kept and s.epoch != built['epoch']
    loaded = s.load()
    for topic in ('telemetry', 'artifacts'):
        rows = sorted((r for r in loaded.queue if r[1] == topic), key=lambda r: r[2])
        assert [r[2] for r in rows] == list(range(1, QUEUED // 2 + 1))
        assert rows == sorted(rows, key=lambda r: r[5])  # original order kept
        assert loaded.next_seq[topic] == QUEUED // 2 + 1
    assert _queued_ids(s) and {i for _, i in _queued_ids(s)} == set(range(1, QUEUED + 1))
    s.close()


def test_a_destroyed_leaf_page_loses_exactly_its_rows(tmp_path):
    path = str(tmp_path / 'r.sqlite3')
    built = _build(path)
    leaf = [p for p in built['pages']['send_queue'] if built['kinds'][p] == 'leaf'][3]
    before = _overwrite(path, (leaf - 1) * PAGE, PAGE, seed=3)
    destroyed = _markers_in(before[(leaf - 1) * PAGE:leaf * PAGE])
    assert 5 <= len(destroyed) <= 20
    s = Store(path)
    kept = {i for _, i in _queued_ids(s)}
    assert kept == set(range(1, QUEUED + 1)) - destroyed
    assert s.salvage.lost_rows == len(destroyed)  # known from the primary-key index
    s.close()


@pytest.mark.parametrize('seed', range(12))
def test_four_kilobytes_anywhere_keep_every_row_on_untouched_pages(tmp_path, seed):
    path = str(tmp_path / 'r.sqlite3')
    _build(path)
    size = os.path.getsize(path)
    offset = random.Random(seed).randrange(PAGE, size - PAGE)  # page 1 is the next test
    print(f'seed {seed}: 4096 random bytes at offset {offset} of {size}')
    before = _overwrite(path, offset, PAGE, seed=seed)
    first, last = offset // PAGE, (offset + PAGE - 1) // PAGE
    touched = _markers_in(before[first * PAGE:(last + 1) * PAGE])
    s = Store(path)
    kept = {i for _, i in _queued_ids(s)}
    if s.moved_aside is None:  # the bytes hit free space SQLite does not check
        assert kept == set(range(1, QUEUED + 1))
        return
    assert set(range(1, QUEUED + 1)) - touched <= kept
    assert kept <= set(range(1, QUEUED + 1))
    for row in s.load().queue:  # nothing damaged is sent: every kept payload is the original
        assert row[6] == _payload(int(row[6][4:9]))
    assert s.salvage.queued_messages == len(kept)
    s.close()


def test_a_destroyed_schema_page_still_salvages_by_row_shape(tmp_path):
    path = str(tmp_path / 'r.sqlite3')
    _build(path)
    _overwrite(path, 0, PAGE, seed=4)
    s = Store(path)
    assert {i for _, i in _queued_ids(s)} == set(range(1, QUEUED + 1))
    assert s.load().recv[('spot2', 'map')].held == {9: b'held nine'}
    assert not s.salvage.epoch_kept  # the epoch was on the destroyed page
    s.close()


def test_committed_rows_only_in_the_wal_are_salvaged(tmp_path):
    """After a kill -9 the newest commits are in the -wal file, not yet in the main file."""
    path = str(tmp_path / 'live.sqlite3')
    s = Store(path)
    for i in range(1, 201):
        s.stage_enqueue(('base', 't', i, int(Codec.NONE), 340, 5.0, _payload(i)))
    s.stage_next_seq('t', 201)
    s.flush()
    with sqlite3.connect(path) as db:  # the first 200 now live in the main file
        db.execute('PRAGMA wal_checkpoint(TRUNCATE)')
    db.close()
    for i in range(201, 241):  # these only in the -wal file
        s.stage_enqueue(('base', 't', i, int(Codec.NONE), 340, 5.0, _payload(i)))
        s.stage_next_seq('t', i + 1)
        s.flush()
    killed = tmp_path / 'killed'
    killed.mkdir()
    main = str(killed / 'r.sqlite3')
    for suffix in ('', '-wal'):  # what a kill -9 leaves: the files as they are
        shutil.copy(path + suffix, main + suffix)
    s.close()
    in_wal = set(wal_pages(open(main + '-wal', 'rb').read())[1])
    raw = open(main, 'rb').read()
    leaf = next(n for n in range(2, len(raw) // PAGE) if n not in in_wal
                and raw[(n - 1) * PAGE] == 13 and _markers_in(raw[(n - 1) * PAGE:n * PAGE]))
    destroyed = _markers_in(raw[(leaf - 1) * PAGE:leaf * PAGE])
    assert not destroyed & set(range(201, 241))
    _overwrite(main, (leaf - 1) * PAGE, PAGE, seed=5)
    again = Store(main)
    assert again.moved_aside is not None
    assert {i for _, i in _queued_ids(again)} == set(range(1, 241)) - destroyed
    again.close()


def test_a_damaged_payload_that_still_parses_is_lost_not_sent(tmp_path):
    path = str(tmp_path / 'r.sqlite3')
    s = Store(path)
    for i in range(1, 4):
        s.stage_enqueue(('base', 't', i, int(Codec.BZIP2), 340, 1.0,
                         compress(Codec.BZIP2, _payload(i))))
    s.stage_next_seq('t', 4)
    s.flush()
    s.close()
    data = bytearray(open(path, 'rb').read())
    good = compress(Codec.BZIP2, _payload(2))
    at = data.find(good)
    data[at + 20:at + 24] = b'\xff\xfe\xfd\xfc'  # inside the compressed bytes
    with sqlite3.connect(path) as db:
        index_root = db.execute("SELECT rootpage FROM sqlite_master "
                                "WHERE name = 'sqlite_autoindex_send_queue_1'").fetchone()[0]
    db.close()
    data[(index_root - 1) * PAGE:index_root * PAGE] = bytes(PAGE)  # and fail the check
    open(path, 'wb').write(bytes(data))
    again = Store(path)
    assert [r[2] for r in again.load().queue] == [1, 2]  # renumbered: 1 and 3 remain
    assert again.salvage.lost_rows == 1 and not again.salvage.epoch_kept
    assert again.load().queue[1][6] == compress(Codec.BZIP2, _payload(3))
    again.close()


@pytest.mark.parametrize('damage', ['internal', 'leaf'])
def test_a_salvaged_queue_reaches_the_receiver_in_order_once_without_a_stall(tmp_path, damage):
    """The sender's store is damaged while it is down; after the restart nothing waits."""
    from reporter_harness import FakeClock, Pair
    clock = FakeClock()
    spot = str(tmp_path / 's.sqlite3')
    topics = [{'name': 'map', 'type': 'std_msgs/msg/String', 'data_class': 'key',
               'destinations': ['base'], 'codec': 'none'}]
    pair = Pair(clock, paths=(spot, str(tmp_path / 'r.sqlite3')), topics=topics,
                min_rto_s=0.05)
    for i in range(1, 51):
        pair.sender.on_local('map', _payload(i), None, clock())
    pair.run(2.0)
    assert len(pair.delivered) == 50 and pair.sender.buffer_status(clock()).total_messages == 0
    pair.connected = False
    for i in range(51, 301):
        pair.sender.on_local('map', _payload(i), None, clock())
    pair.run(0.5)
    pair.sender.close()
    pair.receiver.store._db.close()  # the receiver stays as it is (restarted on its store)
    pair.receiver.store._lock.close()
    with sqlite3.connect(spot) as db:
        pages = dict(db.execute("SELECT pageno, pagetype FROM dbstat "
                                "WHERE name = 'send_queue'").fetchall())
    db.close()
    page = min(p for p, kind in pages.items() if kind == damage)
    before = _overwrite(spot, (page - 1) * PAGE, PAGE, seed=6)
    destroyed = _markers_in(before[(page - 1) * PAGE:page * PAGE]) if damage == 'leaf' else set()
    pair.sender = pair._make('spot1', 0)
    pair.receiver = pair._make('base', 1)
    assert pair.sender.store.salvage.queued_messages == 250 - len(destroyed)
    pair.connected = True
    pair.run(5.0)
    got = [int(d.payload[4:9]) for d in pair.delivered]
    assert got == [i for i in range(1, 301) if i not in destroyed]  # in order, each once
    assert pair.sender.buffer_status(clock()).total_messages == 0  # nothing stranded


def test_salvage_never_raises_on_random_or_mutated_files(tmp_path):
    """Whatever the bytes, salvage returns (possibly nothing); the node never crashes on it."""
    from achord_data_reporter.store import _intact, _SHAPES
    from achord_data_reporter.store_salvage import salvage
    path = str(tmp_path / 'r.sqlite3')
    built = _build(path)
    originals = set(built['rows'])
    good = open(path, 'rb').read()
    salvaged_queue = 0
    rng = random.Random(7)
    for trial in range(60):
        data = bytearray(good)
        for _ in range(rng.randrange(1, 40)):  # scattered damage: bytes, words, runs
            at = rng.randrange(len(data))
            data[at:at + rng.choice((1, 2, 4, 64))] = rng.randbytes(4)
        found = salvage(bytes(data), rng.randbytes(rng.choice((0, 40, 5000))), _SHAPES,
                        check=_intact)
        # What it returns is what was written: a damaged row is lost, never changed.
        queue = [row[:-1] for row in found.rows['send_queue']]
        assert set(queue) <= originals and len(set(queue)) == len(queue), trial
        salvaged_queue += len(queue)
    assert salvaged_queue > 0  # the check above was not vacuous
    assert salvage(b'', b'', _SHAPES).error
    assert salvage(rng.randbytes(20000), b'', _SHAPES).salvaged_rows == 0
