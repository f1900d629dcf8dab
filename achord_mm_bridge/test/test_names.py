"""
The per-session name dictionary (protocol v5, names.py) alone and between two engines.

The header's round trip and strict decoder; two engines over loss, reordering and
duplication (every message once, with its own names, by index after the first acknowledged
definition); a peer restart and a receiver that lost its dictionary mid-stream; a relay with
a dictionary per hop; what a message costs in each form.
"""

import random

from achord_mm_bridge import varint
from achord_mm_bridge.engine import SubmitResult
from achord_mm_bridge.framing import (
    Channel, decode, decode_data_payload, FrameType,
    TAG_BYTES)
from achord_mm_bridge.names import (
    full_header, MAX_ENTRIES, MAX_NAME_BYTES, MAX_NAMES, NameDecoder, NameEncoder, NamesError,
    short_header, UnknownNameError)
from hypothesis import given, strategies as st
import pytest
from simnet import make_mesh, make_pair, SimNet


def _varints(*values) -> bytes:
    out = bytearray()
    for value in values:
        varint.put(value, out)
    return bytes(out)


SPOT = ('spot1', 'base', 'telemetry', 'std_msgs/msg/UInt8MultiArray')
_NAMES = st.lists(st.text(max_size=30), min_size=1, max_size=MAX_NAMES).map(tuple)


@given(_NAMES, st.one_of(st.none(), st.integers(0, MAX_ENTRIES - 1)), st.binary(max_size=40))
def test_full_form_round_trips_and_records_its_definition(names, index, body):
    decoder = NameDecoder()
    data = full_header(names, index) + body
    got, at = decoder.read(data)
    assert (got, data[at:]) == (names, body)
    if index is None:
        assert not decoder.entries
    else:
        assert decoder.entries == {index: names}
        assert decoder.read(short_header(index) + body) == (names, len(short_header(index)))


def test_encoder_defines_until_confirmed_then_sends_the_index():
    encoder = NameEncoder()
    first, k = encoder.header(SPOT)
    again, k2 = encoder.header(SPOT)
    assert first == again == full_header(SPOT, 0) and k == k2 == 0
    assert encoder.header(SPOT[:3]) == (full_header(SPOT[:3], 1), 1)
    encoder.confirm(0)
    assert encoder.header(SPOT) == (short_header(0), None)
    assert encoder.header(()) == (full_header((), None), None)
    encoder.reset()
    assert encoder.header(SPOT[:3]) == (full_header(SPOT[:3], 0), 0)


def test_encoder_is_bounded_and_sends_full_form_past_it():
    encoder = NameEncoder(max_entries=2)
    assert [encoder.header((str(i),))[1] for i in range(3)] == [0, 1, None]
    assert encoder.header(('2',))[0] == full_header(('2',), None)
    assert encoder.unindexed == 2


def test_names_the_header_cannot_carry_are_refused_at_submit():
    a, _ = make_pair()
    too_long = ('spot1', 'base', 'x' * (MAX_NAME_BYTES + 1), 't')
    assert a.submit('b', 'x', b'', names=too_long) is SubmitResult.BAD_NAMES
    assert a.submit('b', 'x', b'', names=('n',) * (MAX_NAMES + 1)) is SubmitResult.BAD_NAMES
    assert a.counters['submit_bad_names'] == 2 and not a.links['b'].names_out.index
    assert a.submit('b', 'x', b'', names=SPOT) is SubmitResult.QUEUED


def test_redefining_with_the_same_names_is_taken_and_with_others_refused():
    decoder = NameDecoder()
    decoder.read(full_header(SPOT, 3))
    assert decoder.read(full_header(SPOT, 3))[0] == SPOT
    with pytest.raises(NamesError) as info:
        decoder.read(full_header(SPOT[:3], 3))
    assert info.value.counter == 'bad_names'
    assert decoder.entries == {3: SPOT}


def test_a_short_index_never_defined_is_an_unknown_name_until_defined():
    decoder = NameDecoder()
    with pytest.raises(UnknownNameError) as info:
        decoder.read(short_header(7) + b'body')
    assert info.value.counter == 'unknown_name' and isinstance(info.value, NamesError)
    assert decoder.missing == {7}
    decoder.read(full_header(SPOT, 7))
    assert decoder.missing == set()


@pytest.mark.parametrize('header, why', [
    (b'', 'empty'),
    (b'\x80', 'truncated ref'),
    (b'\x81\x00', 'overlong ref'),
    (short_header(MAX_ENTRIES), 'short index out of range'),
    (_varints(2 * MAX_ENTRIES + 2, 1, 1) + b'a', 'definition index out of range'),
    (bytes([2, 0]), 'a definition without names'),
    (bytes([0, MAX_NAMES + 1]), 'too many names'),
    (bytes([0, 1, 5]) + b'abc', 'a name overrunning the message'),
    (bytes([0, 1, 2]) + b'\xff\xfe', 'a name that is not UTF-8'),
    (_varints(0, 1, MAX_NAME_BYTES + 1) + bytes(MAX_NAME_BYTES + 1), 'a name too long'),
])
def test_malformed_name_headers_are_counted_bad_names(header, why):
    decoder = NameDecoder()
    with pytest.raises(NamesError) as info:
        decoder.read(header)
    assert info.value.counter == 'bad_names', why
    assert not decoder.entries, why


@given(st.binary(max_size=60))
def test_random_headers_raise_only_names_errors(raw):
    try:
        NameDecoder().read(raw)
    except NamesError:
        pass


# -- between engines -------------------------------------------------------------------------

def _streams(rng: random.Random, count: int):
    """Messages of six name tuples (Envelopes and Acks), each body naming its own tuple."""
    tuples = [(f'spot{r}', 'base', topic, 'std_msgs/msg/UInt8MultiArray')
              for r in (1, 2) for topic in ('telemetry', 'map')]
    tuples += [('base', 'spot1', 'telemetry'), ('base', 'spot2', 'map')]
    out = []
    for i in range(count):
        names = rng.choice(tuples)
        channel = Channel.ACK if len(names) == 3 else Channel.ENVELOPE
        body = b'%05d|' % i + '|'.join(names).encode() + b'|' + rng.randbytes(rng.randint(0, 3000))
        out.append((names, channel, body))
    return out


def _submit(engine, peer, messages):
    for names, channel, body in messages:
        engine.submit(peer, names[2], body, channel=channel, names=names)


def _check(delivered):
    """Every delivery carries the names its body says it was sent with."""
    for d in delivered:
        names = tuple(bytes(d.data).split(b'|')[1:-1])
        assert tuple(n.encode() for n in d.names) == names[:len(d.names)], d.data[:60]
        assert (d.channel is Channel.ACK) == (len(d.names) == 3)


@pytest.mark.parametrize('seed', [11, 12, 13, 14])
def test_every_message_arrives_once_with_its_names_under_loss_reordering_and_duplication(seed):
    print('seed', seed)
    rng = random.Random(seed)
    a, b = make_pair(rate=3e6)
    net = SimNet({'a': a, 'b': b}, loss=rng.uniform(0.05, 0.3), jitter_s=0.02, duplicate=0.1,
                 seed=seed)
    early = _streams(rng, 40)
    _submit(a, 'b', early)
    assert net.run_until(lambda: len(b.delivered) >= len(early), limit_s=60)
    encoder = a.links['b'].names_out
    assert encoder.confirmed == set(range(len(encoder.index))) and len(encoder.index) == 6
    # Every tuple's definition was acknowledged: what is queued now goes by index.
    short_before = encoder.short
    late = _streams(rng, 120)
    _submit(a, 'b', late)
    assert encoder.short - short_before == len(late)
    assert net.run_until(lambda: len(b.delivered) >= len(early) + len(late), limit_s=120)
    net.run_until(lambda: False, limit_s=1)
    assert sorted(bytes(d.data) for d in b.delivered) == \
        sorted(body for _, _, body in early + late)
    _check(b.delivered)
    assert b.counters['drop_unknown_name'] == b.counters['drop_bad_names'] == 0
    assert b.counters['drop_replayed'] + b.counters['drop_too_old'] > 0  # it was tested


def test_a_peer_restart_mid_stream_resets_the_dictionary_and_later_messages_decode():
    rng = random.Random(21)
    print('seed', 21)
    a, b = make_pair(rate=2e6)
    net = SimNet({'a': a, 'b': b}, loss=0.1, seed=21)
    first = _streams(rng, 30)
    _submit(a, 'b', first)
    assert net.run_until(lambda: len(b.delivered) == len(first), limit_s=60)
    assert a.links['b'].names_out.confirmed
    # More is queued (by index) and partly sent when b restarts with no dictionary.
    queued = _streams(rng, 60)
    _submit(a, 'b', queued)
    for _ in range(5):
        net.step()
    _, b2 = make_pair(epoch_b=2)
    net.engines['b'] = b2
    assert net.run_until(lambda: a.counters['peer_restarts'] == 1, limit_s=10)
    # The sender forgot its indexes at the restart and rewrote what waits in full form.
    link = a.links['b']
    assert not link.names_out.confirmed
    assert all(msg.defines is not None for queue in link.queues.values() for msg in queue)
    later = _streams(rng, 30)
    assert net.run_until(lambda: not link.queued_bytes, limit_s=60)
    _submit(a, 'b', later)
    assert net.run_until(lambda: not link.queued_bytes, limit_s=60)
    got = {bytes(d.data) for d in list(b.delivered) + list(b2.delivered)}
    # What b had not acknowledged went again to b2 (the hop resends it): nothing lost.
    assert got == {body for _, _, body in first + queued + later}
    _check(b2.delivered)
    # b2 only took data once a's probe echoed its epoch, by when a had reset: no short form
    # it could not resolve arrived (the count is named in /diagnostics if one ever does).
    assert b2.counters['drop_unknown_name'] == 0
    assert link.names_out.short > 0 and link.names_out.confirmed  # and by index again


def test_a_receiver_that_lost_a_definition_counts_the_drop_and_the_sender_falls_back():
    a, b = make_pair()
    net = SimNet({'a': a, 'b': b})
    a.submit('b', 'telemetry', b'one', names=SPOT)
    assert net.run_until(lambda: a.links['b'].names_out.confirmed, limit_s=5)
    # b loses its dictionary without a new session (as when reassembly discarded a message
    # whose datagrams were all acknowledged): a's next short forms cannot be resolved.
    b.links['a'].names_in.entries.clear()
    a.submit('b', 'telemetry', b'two', names=SPOT)
    a.submit('b', 'telemetry', b'three', names=SPOT)
    assert net.run_until(lambda: b.counters['drop_unknown_name'] == 2, limit_s=5)
    assert [bytes(d.data) for d in b.delivered] == [b'one']
    # b flags its ACKs; a sends full forms again (same index) until one is acknowledged.
    assert net.run_until(lambda: a.counters['names_lost_received'] > 0, limit_s=5)
    assert not a.links['b'].names_out.confirmed
    # The Data Reporter's end-to-end resend (here: the same bodies again) now arrives.
    a.submit('b', 'telemetry', b'two', names=SPOT)
    a.submit('b', 'telemetry', b'three', names=SPOT)
    assert net.run_until(lambda: len(b.delivered) == 3 and a.links['b'].names_out.confirmed,
                         limit_s=5)
    a.submit('b', 'telemetry', b'four', names=SPOT)
    assert a.links['b'].queues['telemetry'][-1].short
    assert net.run_until(lambda: len(b.delivered) == 4, limit_s=5)
    assert [(d.names, bytes(d.data)) for d in b.delivered] == \
        [(SPOT, m) for m in (b'one', b'two', b'three', b'four')]
    assert b.counters['drop_unknown_name'] == 2 and b.counters['names_lost_sent'] > 0


def test_queued_short_forms_are_rewritten_in_full_when_the_peer_lacks_names():
    a, b = make_pair(path_rate_control=False)
    net = SimNet({'a': a, 'b': b})
    a.submit('b', 'telemetry', b'one', names=SPOT)
    assert net.run_until(lambda: a.links['b'].names_out.confirmed, limit_s=5)
    link = a.links['b']
    net.cut = True
    for i in range(3):
        a.submit('b', 'telemetry', b'%d' % i, names=SPOT)
    queued = link.queued_bytes
    a._names_lost(link)
    grown = len(full_header(SPOT, 0)) - len(short_header(0))
    assert link.queued_bytes == queued + 3 * grown
    assert not any(msg.short for msg in link.queues['telemetry'])
    net.cut = False
    assert net.run_until(lambda: len(b.delivered) == 4, limit_s=30)
    assert {d.names for d in b.delivered} == {SPOT}


def test_each_hop_of_a_relay_has_its_own_dictionary():
    engines = make_mesh(['spot2', 'spot1', 'base'], rate=2e6)
    net = SimNet(engines, loss=0.05, seed=4)
    relay, base = engines['spot1'], engines['base']
    names = ('spot2', 'base', 'map', 'std_msgs/msg/UInt8MultiArray')
    # spot1 passes on what reaches it from spot2 with the names its inbound link resolved.
    first_hop = engines['spot2'].links['spot1'].names_out
    for i in range(40):
        engines['spot2'].submit('spot1', 'map', b'%03d' % i, names=names)
        if i == 20:
            net.run_until(lambda: first_hop.confirmed, limit_s=10)
    done = 0
    for _ in range(400):
        while relay.delivered:
            d = relay.delivered.popleft()
            relay.submit('base', 'map', d.data, names=d.names)
            done += 1
        if len(base.delivered) == 40:
            break
        net.step()
    assert sorted(bytes(d.data) for d in base.delivered) == [b'%03d' % i for i in range(40)]
    assert {d.names for d in base.delivered} == {names}
    # Indexes on each hop (spot1 also names other tuples towards base first).
    assert first_hop.short > 0
    relay.submit('base', 'other', b'x', names=('spot1', 'base', 'other', 't'))
    assert relay.links['base'].names_out.index[('spot1', 'base', 'other', 't')] == 1
    assert base.links['spot1'].names_in.entries[0] == names


def test_the_short_form_is_smaller_by_the_names():
    a, b = make_pair()
    net = SimNet({'a': a, 'b': b})
    body = bytes(2048)
    a.submit('b', 'telemetry', body, names=SPOT)
    assert net.run_until(lambda: a.links['b'].names_out.confirmed, limit_s=5)
    a.submit('b', 'telemetry', body, names=SPOT)
    assert net.run_until(lambda: len(b.delivered) == 2, limit_s=5)
    assert [d.names for d in b.delivered] == [SPOT, SPOT]
    # The size of each message as its segments on the wire say (what crossed, per msg_id).
    sizes = {}
    for addr, datagram in net.tap:
        header, payload, _ = decode(datagram, tag_bytes=TAG_BYTES, authenticated=True)
        if addr == 'b' and header.frame_type is FrameType.DATA:
            segments = decode_data_payload(header, payload)[1]
            sizes.update((seg.msg_id, seg.total) for seg in segments)
    full, short = (sizes[msg_id] for msg_id in sorted(sizes))
    assert (full, short) == (len(full_header(SPOT, 0)) + 2048, len(short_header(0)) + 2048)
    # By index a message is smaller by its names (46 bytes) and their ref, count and lengths
    # less the one-byte index.
    assert full - short == sum(len(name) for name in SPOT) + 1 + len(SPOT) == 51
