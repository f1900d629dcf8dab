"""Encrypted datagrams: nothing readable on the wire, tampering refused, nonces never repeat."""

import random

from achord_mm_bridge.aead import AeadSealer, CIPHERS, OVERHEAD_BYTES
from achord_mm_bridge.auth import Authenticator
from achord_mm_bridge.framing import DATA_HEADER_BYTES
import pytest
from simnet import KEY, make_pair, SimNet

OTHER = b'z' * 32


@pytest.mark.parametrize('cipher', sorted(CIPHERS))
def test_a_sealed_datagram_opens_and_any_flipped_bit_is_refused(cipher):
    sealer = AeadSealer(KEY, cipher=cipher)
    plain = b'header and payload: epoch 12345, seq 678'
    wire = sealer.seal(plain)
    assert len(wire) == len(plain) + OVERHEAD_BYTES
    assert plain not in wire and b'epoch' not in wire
    assert sealer.open(wire) == (plain, '')
    for i in range(len(wire)):
        tampered = bytearray(wire)
        tampered[i] ^= 0x10
        got, why = sealer.open(bytes(tampered))
        assert got is None and why in ('bad_tag', 'bad_magic', 'not_encrypted'), (i, why)
    assert AeadSealer(OTHER, cipher=cipher).open(wire) == (None, 'bad_tag')
    assert sealer.open(wire[:OVERHEAD_BYTES - 1]) == (None, 'truncated')
    assert sealer.open(plain + Authenticator(KEY).tag(plain)) == (None, 'bad_magic')


def test_nonces_never_repeat_and_a_wrapped_counter_draws_a_new_prefix():
    draws = iter([b'A' * 8, b'B' * 8])
    sealer = AeadSealer(KEY, random_bytes=lambda n: next(draws))
    first = {sealer.seal(b'x')[3:15] for _ in range(1000)}
    assert len(first) == 1000 and all(n[:8] == b'A' * 8 for n in first)
    sealer._counter = 0xFFFFFFFF  # the last nonce of this prefix, then a new one
    last, after = sealer.seal(b'x')[3:15], sealer.seal(b'x')[3:15]
    assert last == b'A' * 8 + b'\xff' * 4 and after == b'B' * 8 + bytes(4)
    assert sealer.salts_drawn == 2
    # Two sealers (two bridges, or one restarted) draw their own prefixes.
    assert AeadSealer(KEY).seal(b'x')[3:11] != AeadSealer(KEY).seal(b'x')[3:11]


def test_rotation_opens_with_the_previous_key():
    old = AeadSealer(OTHER)
    rotating = AeadSealer(KEY, previous=OTHER)
    assert rotating.open(old.seal(b'data')) == (b'data', '')
    assert rotating.verified_with_previous == 1
    assert old.open(rotating.seal(b'data')) == (None, 'bad_tag')


@pytest.mark.parametrize('cipher', sorted(CIPHERS))
def test_engines_carry_messages_exactly_once_encrypted_under_loss(cipher):
    a, b = make_pair(rate=2e6, aead=cipher)
    net = SimNet({'a': a, 'b': b}, loss=0.1, seed=5)
    rng = random.Random(5)
    msgs = [rng.randbytes(rng.randint(0, 6000)) for _ in range(80)]
    for m in msgs:
        a.submit('b', 't', m)
    assert net.run_until(lambda: len(b.delivered) >= len(msgs), limit_s=60)
    net.run_until(lambda: False, limit_s=1)
    assert sorted(d.data for d in b.delivered) == sorted(msgs)
    assert a.chunk_bytes == a.config.datagram_bytes - DATA_HEADER_BYTES - OVERHEAD_BYTES


def test_an_encrypted_and_a_plain_bridge_do_not_talk_and_count_why():
    a, _ = make_pair(aead='chacha20-poly1305')
    _, b = make_pair()
    net = SimNet({'a': a, 'b': b})
    a.submit('b', 't', b'hello')
    net.run_until(lambda: False, limit_s=2)
    assert not b.delivered and not a.delivered
    assert b.counters['drop_bad_magic'] > 0
    assert a.counters['drop_not_encrypted'] > 0


def test_random_and_mutated_datagrams_are_counted_drops_never_crashes():
    a, b = make_pair(aead='aes-256-gcm')
    net = SimNet({'a': a, 'b': b})
    a.submit('b', 't', bytes(5000))
    net.run_until(lambda: len(b.delivered) == 1, limit_s=5)
    real = [d for _, d in net.tap]
    rng = random.Random(12)
    before = sum(v for k, v in b.counters.items() if k.startswith('drop_'))
    sealer = AeadSealer(KEY, cipher='aes-256-gcm')
    junk = [rng.randbytes(rng.randint(0, 1500)) for _ in range(300)]
    junk += [sealer.seal(rng.randbytes(rng.randint(0, 200))) for _ in range(300)]
    for datagram in real[:50]:
        mutated = bytearray(datagram)
        mutated[rng.randrange(len(mutated))] ^= 1 << rng.randrange(8)
        junk.append(bytes(mutated))
    for datagram in junk:
        b.receive(datagram, net.now)
    after = sum(v for k, v in b.counters.items() if k.startswith('drop_'))
    assert after - before == len(junk)
    assert len(b.delivered) == 1
