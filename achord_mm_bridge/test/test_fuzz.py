"""Random and mutated datagrams: no crash, no bogus delivery, every rejection counted."""

import random
import socket
import struct
import time

from achord_mm_bridge.auth import Verdict
from achord_mm_bridge.framing import (
    DATA_HEADER, DATA_HEADER_BYTES, encode_ack, encode_probe, encode_segment_header, FLAG_ACK,
    FrameType, HEADER, implicit, MAGIC, make_flags, pack_short_header, VERSION)
from simnet import make_pair, SimNet
from test_transport import _collect, _linked, _port

FUZZ_DATAGRAMS = 100_000


def _established(seed):
    a, b = make_pair(rate=5e6)
    net = SimNet({'a': a, 'b': b}, seed=seed)
    rng = random.Random(seed)
    msgs = [rng.randbytes(rng.randint(0, 8000)) for _ in range(60)]
    for m in msgs:
        a.submit('b', 'map', m)
    assert net.run_until(lambda: len(b.delivered) == len(msgs), limit_s=30)
    valid = [d for addr, d in net.tap if addr == 'b']
    return a, b, net, msgs, valid


def _mutate(rng, datagram):
    kind = rng.randrange(11)
    raw = bytearray(datagram)
    if kind == 0:  # flip bits
        for _ in range(rng.randint(1, 4)):
            i = rng.randrange(len(raw))
            raw[i] ^= 1 << rng.randrange(8)
    elif kind == 1:  # truncate
        del raw[rng.randrange(len(raw)):]
    elif kind == 2:  # extend
        raw += rng.randbytes(rng.randint(1, 64))
    elif kind == 3:  # rewrite one header field (or a segment header's), keep the tag
        offset = rng.randrange(min(len(raw), HEADER.size))
        raw[offset] = rng.randrange(256)
    elif kind == 4:  # splice two datagrams
        return bytes(raw[:rng.randrange(len(raw))]) + rng.choice([datagram, bytes(raw)])
    elif kind == 5:  # random header with plausible fields, random body and tag
        body = rng.randbytes(rng.randint(0, 1200))
        head = HEADER.pack(MAGIC, VERSION, rng.randrange(256), rng.getrandbits(32),
                           rng.getrandbits(64), rng.getrandbits(64), rng.getrandbits(32),
                           rng.randrange(4), rng.randrange(1, 4), rng.getrandbits(16),
                           len(body))
        return head + body + rng.randbytes(16)
    elif kind == 8:  # DATA header with plausible segments (a packed datagram), random tag
        body = b''
        for _ in range(rng.randint(1, 4)):
            total = offset = length = rng.randint(0, 5000)
            if total:
                offset = rng.randrange(total)
                length = rng.randint(1, min(total - offset, 400))
            body += encode_segment_header(rng.randrange(8), rng.getrandbits(32),
                                          rng.getrandbits(16), total, offset, length)
            body += rng.randbytes(length)
        head = pack_short_header(rng.choice([0, 4]), rng.getrandbits(32), rng.getrandbits(64),
                                 rng.getrandbits(64))
        return head + body + rng.randbytes(16)
    elif kind == 9:  # short-header ACK or PROBE with a plausible body, random tag
        if rng.random() < 0.5:
            body = encode_ack(rng.getrandbits(64), rng.getrandbits(rng.choice([8, 64])),
                              rng.getrandbits(rng.randrange(200)), rng.random())
            flags = 1
        else:
            body = encode_probe(rng.getrandbits(64), rng.getrandbits(rng.choice([8, 64])))
            flags = 2
        body = _damage(rng, body)
        head = pack_short_header(flags | rng.choice([0, 4]), rng.getrandbits(32),
                                 rng.getrandbits(64), rng.getrandbits(64))
        return head + body + rng.randbytes(16)
    elif kind == 10:  # DATA with a plausible piggybacked ACK and segment, random tag
        body = _damage(rng, encode_ack(rng.getrandbits(64), rng.getrandbits(16),
                                       rng.getrandbits(64), rng.random()))
        body += encode_segment_header(0, rng.getrandbits(32), 1, 10, 0, 10) + bytes(10)
        head = pack_short_header(FLAG_ACK | rng.choice([0, 4]), rng.getrandbits(32),
                                 rng.getrandbits(64), rng.getrandbits(64))
        return head + body + rng.randbytes(16)
    elif kind == 6:  # replay as is
        return bytes(datagram)
    else:  # pure noise
        return rng.randbytes(rng.randint(0, 1500))
    return bytes(raw)


def _damage(rng, body: bytes) -> bytes:
    """Leave a body as it is, or flip a byte, cut it or extend it."""
    raw = bytearray(body)
    how = rng.randrange(4)
    if how == 1:
        raw[rng.randrange(len(raw))] = rng.randrange(256)
    elif how == 2:
        del raw[rng.randrange(len(raw)):]
    elif how == 3:
        raw += rng.randbytes(rng.randint(1, 8))
    return bytes(raw)


def test_fuzzed_datagrams_are_all_rejected_and_counted():
    seed = 20261213
    print('seed', seed)
    rng = random.Random(seed)
    a, b, net, msgs, valid = _established(seed)
    before = sum(v for k, v in b.counters.items() if k.startswith('drop_'))
    delivered_before = len(b.delivered)
    start = time.perf_counter()
    for _ in range(FUZZ_DATAGRAMS):
        b.receive(_mutate(rng, rng.choice(valid)), net.now)
    elapsed = time.perf_counter() - start
    drops = sum(v for k, v in b.counters.items() if k.startswith('drop_')) - before
    print(f'{FUZZ_DATAGRAMS} fuzz datagrams in {elapsed:.2f} s;',
          {k: v for k, v in b.counters.items() if k.startswith('drop_')})
    assert len(b.delivered) == delivered_before
    assert drops == FUZZ_DATAGRAMS
    assert b.counters['drop_bad_tag'] > 0
    assert b.counters['drop_too_old'] + b.counters['drop_replayed_control'] > 0
    # The link still works afterwards.
    a.submit('b', 'map', b'after the storm')
    assert net.run_until(lambda: len(b.delivered) == len(msgs) + 1, limit_s=10)
    assert b.delivered[-1].data == b'after the storm'


def test_tampered_payload_with_valid_header_is_rejected():
    _, b, net, _, valid = _established(5)
    data = next(d for d in valid if d[3] & 3 == 0 and len(d) > 100)
    tampered = bytearray(data)
    tampered[DATA_HEADER.size + 20] ^= 0x40
    b.receive(bytes(tampered), net.now)
    b.receive(data, net.now)
    assert b.counters['drop_bad_tag'] == 1
    assert b.counters['drop_too_old'] == 1


def test_old_epoch_datagrams_are_rejected_after_the_sender_restarts():
    _, b, net, _, valid = _established(6)
    a2, _ = make_pair(epoch_a=2)
    net.engines['a'] = a2
    a2.submit('b', 'map', b'new life')
    count = len(b.delivered)
    assert net.run_until(lambda: len(b.delivered) == count + 1, limit_s=10)
    for d in valid[:50]:
        b.receive(d, net.now)
    # A PROBE carries its epoch whole: older, so stale; DATA and ACK frames carry its low 32
    # bits, not the current epoch's: unknown (stale, or a restart still to be probed).
    probes = sum(1 for d in valid[:50] if d[3] & 3 == FrameType.PROBE)
    assert 0 < probes < 50
    assert b.counters['drop_stale_epoch'] == probes
    assert b.counters['drop_unknown_epoch'] == 50 - probes
    assert len(b.delivered) == count + 1


def test_an_old_epoch_with_the_same_low_32_bits_fails_the_tag():
    # Epoch 1 and epoch 1 + 2^32 have the same tag: the tag over the full epoch tells them
    # apart, so nothing of the old epoch is taken for the new one.
    _, b, net, _, valid = _established(8)
    a2, _ = make_pair(epoch_a=1 + 2**32)
    net.engines['a'] = a2
    a2.submit('b', 'map', b'new life')
    count = len(b.delivered)
    assert net.run_until(lambda: len(b.delivered) == count + 1, limit_s=10)
    assert b.links['a'].peer_epoch == 1 + 2**32 and b.counters['peer_restarts'] == 1
    old = [d for d in valid if d[3] & 3 != FrameType.PROBE][:50]
    for d in old:
        b.receive(d, net.now)
    assert b.counters['drop_bad_tag'] == len(old) == 50
    assert len(b.delivered) == count + 1


def test_a_replayed_datagram_is_refused():
    a, b, net, _, valid = _established(9)
    count = len(b.delivered)
    drops = sum(v for k, v in b.counters.items() if k.startswith('drop_'))
    for d in valid:
        b.receive(d, net.now)
    replayed = {k: v for k, v in b.counters.items() if k.startswith('drop_')}
    assert sum(replayed.values()) - drops == len(valid)
    assert replayed['drop_too_old'] > 0 and replayed['drop_replayed_control'] > 0
    assert len(b.delivered) == count


def _wire_seq(datagram):
    """Return the 32-bit seq of a short header (after a PROBE's 8-byte epoch)."""
    return struct.unpack_from('!I', datagram, 16 if datagram[3] & 3 == FrameType.PROBE else 12)[0]


def _sealed_data(sender, seq, body):
    """Return a DATA datagram of `sender` with seq `seq` (full), sealed with its key."""
    flags = make_flags(FrameType.DATA, authenticated=True)
    return sender.auth.seal(pack_short_header(flags, sender.wire_id, sender.epoch, seq) + body,
                            implicit(sender.epoch, seq))


def test_a_replay_from_2_32_seqs_ago_fails_the_tag():
    # Its low 32 bits put it inside the window again (a seq 2^32 later): the tag over the
    # full seq refuses it, as it refuses a control frame replayed 2^32 frames later.
    a, b, net, _, valid = _established(10)
    link = b.links['a']
    window = link.receiver.window
    data = [d for d in valid if d[3] & 3 == FrameType.DATA]
    control = [d for d in valid if d[3] & 3 != FrameType.DATA]
    seq = _wire_seq(data[0])
    window.advance_to(seq + 2**32 - 10)
    ctrl = _wire_seq(control[-1])
    link.control_window.add(ctrl + 2**32 - 10)
    before = dict(b.counters)
    b.receive(data[0], net.now)
    b.receive(control[-1], net.now)
    changed = {k: v - before.get(k, 0) for k, v in b.counters.items() if v != before.get(k, 0)}
    assert changed == {'drop_bad_tag': 2}
    # The same bytes sealed with that later seq would have been taken.
    segments = bytes(data[0][DATA_HEADER_BYTES:-16])
    b.receive(_sealed_data(a, seq + 2**32, segments), net.now)
    assert b.counters['drop_bad_tag'] == 2
    assert window.check(seq + 2**32) is Verdict.DUPLICATE


def test_a_cut_or_padded_datagram_is_one_counted_drop():
    _, b, net, _, valid = _established(11)
    data = next(d for d in valid if d[3] & 3 == FrameType.DATA and len(d) > 100)
    state = (b.links['a'].receiver.window.cum, len(b.delivered))
    for wrong in (data[:-1], data[:-17], data + b'\0', data + bytes(16), data[:20],
                  data[:DATA_HEADER_BYTES + 15]):
        before = sum(v for k, v in b.counters.items() if k.startswith('drop_'))
        b.receive(wrong, net.now)
        assert sum(v for k, v in b.counters.items() if k.startswith('drop_')) == before + 1
    assert (b.links['a'].receiver.window.cum, len(b.delivered)) == state


def test_a_version_5_datagram_is_refused():
    _, b, net, _, valid = _established(12)
    data = next(d for d in valid if d[3] & 3 == FrameType.DATA)
    v5 = bytearray(data)
    v5[2] = 5
    b.receive(bytes(v5), net.now)
    # As version 5 laid it out: epoch Q, seq Q, payload length H after the sender id.
    body = data[DATA_HEADER_BYTES:]
    b.receive(struct.pack('!2sBBIQQH', MAGIC, 5, data[3], 0, 1, 1, len(body) - 16) + body,
              net.now)
    assert b.counters['drop_wrong_version'] == 2


def test_sequence_numbers_cross_2_32_on_the_wire():
    # A sender whose seqs run past 2^32: the receiver expands the 32-bit wire seq, every
    # message arrives once and the window's cumulative point passes 2^32.
    a, b = make_pair(rate=5e6)
    start = 2**32 - 40
    a.links['b'].sender.next_seq = a.links['b'].sender.base = start
    net = SimNet({'a': a, 'b': b}, seed=13, loss=0.05)
    rng = random.Random(13)
    msgs = [rng.randbytes(rng.randint(1, 3000)) for _ in range(60)]
    for m in msgs:
        a.submit('b', 'map', m)
    assert net.run_until(lambda: len(b.delivered) == len(msgs), limit_s=60)
    assert sorted(d.data for d in b.delivered) == sorted(msgs)
    assert b.links['a'].receiver.window.cum > 2**32 > start


def test_unknown_sender_is_counted():
    _, b, net, _, valid = _established(7)
    raw = bytearray(valid[0])
    struct.pack_into('!I', raw, 4, 0xDEADBEEF)
    b.receive(bytes(raw), net.now)
    assert b.counters['drop_unknown_sender'] == 1


def test_live_transport_survives_fuzz_on_its_socket():
    seed = 99
    print('seed', seed)
    rng = random.Random(seed)
    a, b = _linked()
    a.start()
    b.start()
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        msgs = [b'%04d' % i + rng.randbytes(rng.randint(0, 20000)) for i in range(50)]
        for m in msgs[:25]:
            a.send('b', 'map', m)
        got = _collect(b, 25)
        for i in range(5000):
            attacker.sendto(_mutate(rng, b'\xacH' + rng.randbytes(rng.randint(34, 1300))),
                            ('127.0.0.1', _port(b)))
            if i % 100 == 0:
                time.sleep(0.001)
        for m in msgs[25:]:
            a.send('b', 'map', m)
        got += _collect(b, 50 - len(got))
        assert sorted(d.data for d in got) == sorted(msgs)
        a.stop()
        b.stop()  # the counters are final
        sent_by_a = a.stats()[1]['datagrams_sent']
        counters = b.stats()[1]
        drops = sum(v for k, v in counters.items() if k.startswith('drop_'))
        from_attacker = counters['datagrams_received'] - sent_by_a
        print(f'{from_attacker} fuzz datagrams reached the socket, {drops} counted drops')
        assert from_attacker > 1000  # most of the 5000 (loopback may drop some)
        assert drops >= from_attacker  # every one rejected and counted, none ignored
        assert not b.engine.delivered and b.error is None  # nothing else came out of it
        assert not counters.get('socket_thread_died')
    finally:
        attacker.close()
        a.stop()
        b.stop()
