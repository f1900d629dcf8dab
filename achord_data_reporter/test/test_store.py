"""The SQLite store: batched commits survive kill -9, corrupt files are moved aside."""

import os
import sqlite3
import subprocess
import sys
import textwrap

from achord_data_reporter.store import row_crc, Store, StoreError
import pytest

# The send queue of a store before its rows had checksums (schemas 1 and 2), with one row.
OLD_SEND_QUEUE = """CREATE TABLE send_queue(destination TEXT NOT NULL, topic TEXT NOT NULL,
            seq INTEGER NOT NULL, codec INTEGER NOT NULL, raw_size INTEGER NOT NULL,
            stamp REAL NOT NULL, payload BLOB NOT NULL, PRIMARY KEY(destination, topic, seq));
        INSERT INTO send_queue VALUES ('base', 'map', 7, 0, 3, 1.0, x'616263');"""


def test_committed_state_round_trips(tmp_path):
    path = str(tmp_path / 'r.sqlite3')
    s = Store(path)
    s.stage_enqueue(('base', 'map', 1, 1, 10, 5.0, b'abc'))
    s.stage_enqueue(('base', 'map', 2, 1, 10, 6.0, b'def'))
    s.stage_dequeue('base', 'map', 1)
    s.stage_next_seq('map', 3)
    s.stage_skip('base', 'map', 7, False)
    s.stage_seen('map', (123, 4))
    s.stage_recv_state('spot1', 'art', 2, 'std_msgs/msg/String', 4, '6-7')
    s.stage_hold('spot1', 'art', 6, b'six')
    s.stage_hold('spot1', 'art', 7, b'seven')
    s.stage_release('spot1', 'art', 7)
    s.stage_release('spot1', 'art', 8)  # a new epoch reuses a seq in the same commit
    s.stage_hold('spot1', 'art', 8, b'eight, new epoch')
    s.stage_pending(('spot1', 'art', 5, 3, 2, 'std_msgs/msg/String', b'three'))
    assert s.flush() == 13 and s.flush() == 0
    epoch = s.epoch
    s.close()
    again = Store(path)
    assert again.epoch == epoch != 0, 'the epoch belongs to the file'
    loaded = again.load()
    assert loaded.queue == [('base', 'map', 2, 1, 10, 6.0, b'def')]
    assert loaded.next_seq == {'map': 3}
    assert loaded.skips == {('base', 'map'): (7, False)}
    assert loaded.seen == {'map': [(123, 4)]}
    row = loaded.recv[('spot1', 'art')]
    assert (row.cumulative, row.ranges) == (4, [(6, 7)])
    assert row.held == {6: b'six', 8: b'eight, new epoch'}
    assert loaded.pending == [('spot1', 'art', 5, 3, 2, 'std_msgs/msg/String', b'three')]
    again.stage_published('spot1', 'art', 5, 3)
    again.close()
    assert Store(path).load().pending == []


def test_every_new_store_has_its_own_epoch(tmp_path):
    epochs = {Store(str(tmp_path / f'{i}.sqlite3')).epoch for i in range(5)}
    epochs |= {Store('').epoch for _ in range(5)}
    assert len(epochs) == 10 and 0 not in epochs


def test_a_schema_1_store_is_migrated_in_place(tmp_path):
    path = str(tmp_path / 'v1.sqlite3')
    db = sqlite3.connect(path)
    db.executescript(f'''
        CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
        INSERT INTO meta VALUES ('schema', '1');
        CREATE TABLE recv_state(source TEXT NOT NULL, topic TEXT NOT NULL,
            data_class INTEGER NOT NULL, type_name TEXT NOT NULL, cumulative INTEGER NOT NULL,
            ranges TEXT NOT NULL, PRIMARY KEY(source, topic));
        INSERT INTO recv_state VALUES ('spot1', 'map', 1, 'std_msgs/msg/String', 41, '43-44');
        {OLD_SEND_QUEUE}
    ''')
    db.commit()
    db.close()
    s = Store(path)
    assert s.moved_aside is None and s.epoch != 0
    loaded = s.load()
    row = loaded.recv[('spot1', 'map')]
    assert (row.cumulative, row.ranges, row.epoch, row.retired) == (41, [(43, 44)], 0, ())
    assert loaded.queue == [('base', 'map', 7, 0, 3, 1.0, b'abc')]
    s.stage_recv_state('spot1', 'map', 1, 'std_msgs/msg/String', 44, '', 77, (5, 6))
    s.close()
    row = Store(path).load().recv[('spot1', 'map')]
    assert (row.cumulative, row.epoch, row.retired) == (44, 77, (5, 6))


def test_only_flushed_changes_survive_a_kill_9(tmp_path):
    path = str(tmp_path / 'k.sqlite3')
    code = textwrap.dedent(f'''
        import os, signal
        from achord_data_reporter.store import row_crc, Store
        s = Store({path!r})
        for seq in range(1, 501):
            s.stage_enqueue(('base', 't', seq, 0, 1, 0.0, b'x' * 1000))
        s.stage_next_seq('t', 501)
        s.flush()
        s.stage_enqueue(('base', 't', 501, 0, 1, 0.0, b'lost'))
        s.stage_next_seq('t', 502)
        os.kill(os.getpid(), signal.SIGKILL)
    ''')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run([sys.executable, '-c', code], env=env, timeout=60)
    assert proc.returncode == -9
    loaded = Store(path).load()
    assert len(loaded.queue) == 500 and loaded.next_seq == {'t': 501}


def test_replay_memory_is_a_ring_of_the_newest_identities(tmp_path):
    path = str(tmp_path / 'ring.sqlite3')
    s = Store(path, seen_capacity=3)
    for i in range(5):
        s.stage_seen('t', (i, i))
        s.flush()
    s.close()
    again = Store(path, seen_capacity=3)
    assert again.load().seen == {'t': [(2, 2), (3, 3), (4, 4)]}
    again.stage_seen('t', (9, 9))
    again.flush()
    again.close()
    assert Store(path, seen_capacity=3).load().seen == {'t': [(3, 3), (4, 4), (9, 9)]}


@pytest.mark.parametrize('content', [b'this is not a database at all' * 100, b''])
def test_corrupt_file_is_moved_aside_with_a_timestamp_not_deleted(tmp_path, content):
    path = tmp_path / 'bad.sqlite3'
    good = Store(str(path))
    good.stage_next_seq('t', 9)
    good.close()
    if content:
        path.write_bytes(content)
    else:
        with sqlite3.connect(path) as db:
            # As a newer reporter writes it: a valid checksum, a schema this one lacks.
            db.execute("UPDATE meta SET value = '99', crc = ? WHERE key = 'schema'",
                       (row_crc('meta', ('schema', '99')),))
        db.close()
    logs = []
    s = Store(str(path), log=logs.append, stamp=lambda: '20260101T000000Z')
    aside = str(path) + '.corrupt-20260101T000000Z'
    assert s.moved_aside == aside and os.path.exists(aside)
    assert 'moved it to' in logs[0] and 'bad.sqlite3' in logs[0]
    assert s.load().next_seq == {}
    if content:
        assert open(aside, 'rb').read() == content


@pytest.mark.parametrize('damage', [
    "UPDATE next_seq SET next_seq = 'x9' WHERE topic = 'u'",  # text in an INTEGER column
    "UPDATE send_queue SET payload = 'text' WHERE seq = 1",  # text in the BLOB column
])
def test_a_value_of_the_wrong_type_moves_the_file_aside_and_keeps_the_other_rows(
        tmp_path, damage):
    # A damaged record header can change a value's storage class; quick_check does not
    # look at values, so the row's checksum is what finds it.
    path = tmp_path / 'typed.sqlite3'
    good = Store(str(path))
    good.stage_next_seq('t', 9)
    good.stage_next_seq('u', 3)
    good.stage_enqueue(('base', 'u', 1, 0, 3, 5.0, b'abc'))
    good.stage_enqueue(('base', 'u', 2, 0, 3, 6.0, b'def'))
    good.close()
    with sqlite3.connect(path) as db:
        db.execute(damage)
    db.close()
    logs = []
    s = Store(str(path), log=logs.append)
    assert s.moved_aside and os.path.exists(s.moved_aside)
    assert s.salvage is not None and s.salvage.lost_rows == 1, s.salvage
    assert 'moved it to' in logs[0]
    # The sending side was damaged: a new epoch, the intact queued messages renumbered.
    assert not s.salvage.epoch_kept
    queued = [row[:3] for row in s.load().queue]
    assert queued == ([('base', 'u', 1)] if 'payload' in damage else
                      [('base', 'u', 1), ('base', 'u', 2)])
    s.close()


@pytest.mark.parametrize('column, value', [
    ('ranges', "x'ff'"),  # decode_ranges of a blob raised TypeError
    ('retired', "x'35'"),  # bytes.split(',') raised TypeError
    ('type_name', "x'ff'"),  # loaded as bytes: a type name that is no str
    ('topic', "x'6d6170'"),  # a stream keyed by bytes, not by its topic name
])
def test_a_migrated_row_without_checksum_of_the_wrong_type_is_moved_aside(
        tmp_path, column, value):
    # A schema-2 store has no crc column: its rows read crc -1 and have no checksum to
    # fail, so the type of each value is what must find the damaged one.
    path = tmp_path / 'v2.sqlite3'
    recv = {'source': "'spot1'", 'topic': "'map'", 'type_name': "'std_msgs/msg/String'",
            'ranges': "'43-44'", 'retired': "''", column: value}
    db = sqlite3.connect(path)
    db.executescript(f'''
        CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
        INSERT INTO meta VALUES ('schema', '2');
        CREATE TABLE recv_state(source TEXT NOT NULL, topic TEXT NOT NULL,
            data_class INTEGER NOT NULL, type_name TEXT NOT NULL, cumulative INTEGER NOT NULL,
            ranges TEXT NOT NULL, epoch INTEGER NOT NULL DEFAULT 0,
            retired TEXT NOT NULL DEFAULT '', PRIMARY KEY(source, topic));
        INSERT INTO recv_state VALUES ('spot1', {recv['topic']}, 1, {recv['type_name']}, 41,
            {recv['ranges']}, 5, {recv['retired']});
        INSERT INTO recv_state VALUES ('spot2', 'map', 1, 'std_msgs/msg/String', 8, '', 6, '');
        CREATE TABLE next_seq(topic TEXT PRIMARY KEY, next_seq INTEGER NOT NULL);
        INSERT INTO next_seq VALUES ('map', 8);
        {OLD_SEND_QUEUE}
    ''')
    db.commit()
    db.close()
    logs = []
    s = Store(str(path), log=logs.append)
    assert s.moved_aside and os.path.exists(s.moved_aside)
    assert 'fails its checksum' in logs[0] and 'recv_state' in logs[0], logs
    assert s.salvage is not None and s.salvage.lost_rows == 1, s.salvage
    loaded = s.load()
    assert list(loaded.recv) == [('spot2', 'map')]  # the damaged stream only is lost
    assert loaded.recv[('spot2', 'map')].cumulative == 8
    assert loaded.queue == [('base', 'map', 7, 0, 3, 1.0, b'abc')]  # sending side intact
    assert s.salvage.epoch_kept  # nothing of the sending side was damaged
    s.close()


def test_a_file_with_no_intact_row_reports_nothing_salvaged(tmp_path):
    path = tmp_path / 'noise.sqlite3'
    path.write_bytes(b'SQLite format 3\0' + bytes(range(256)) * 16)
    s = Store(str(path))
    assert s.moved_aside and s.salvage is not None
    # The fresh store's own new epoch is no salvaged row.
    assert (s.salvage.salvaged_rows, s.salvage.epoch_kept) == (0, False), s.salvage
    s.close()


def test_second_node_on_the_same_file_is_a_clear_error(tmp_path):
    path = str(tmp_path / 'l.sqlite3')
    first = Store(path)
    with pytest.raises(StoreError, match='in use by another running node'):
        Store(path)
    first.close()
    Store(path).close()


def test_unusable_directory_is_a_clear_error(tmp_path):
    (tmp_path / 'file').write_text('x')
    with pytest.raises(StoreError, match='store_dir'):
        Store(str(tmp_path / 'file' / 'sub' / 'r.sqlite3'))


def test_in_memory_store_works_without_a_directory():
    s = Store('')
    s.stage_next_seq('t', 2)
    assert s.flush() == 1
    s.close()
