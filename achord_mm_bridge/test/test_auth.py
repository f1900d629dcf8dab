"""Tags reject tampering; the replay window accepts each sequence number once."""

import random

from achord_mm_bridge.auth import (
    Authenticator, KeyFileError, load_key, ReplayWindow, SlidingWindow, Verdict)
from hypothesis import given, settings, strategies as st
import pytest


def test_tag_verifies_and_any_flipped_bit_fails():
    auth = Authenticator(b'k' * 32)
    body = b'header and payload'
    datagram = body + auth.tag(body)
    assert auth.verify(datagram)
    for i in range(len(datagram)):
        for bit in (1, 128):
            tampered = bytearray(datagram)
            tampered[i] ^= bit
            assert not auth.verify(bytes(tampered))


def test_other_key_fails_and_open_mode_passes():
    body = b'x' * 100
    datagram = body + Authenticator(b'a' * 32).tag(body)
    assert not Authenticator(b'b' * 32).verify(datagram)
    assert Authenticator(None).verify(b'anything')
    assert Authenticator(None).tag(body) == b''


def test_key_file_hex_raw_and_errors(tmp_path):
    hex_file = tmp_path / 'k.hex'
    hex_file.write_text('00' * 32 + '\n')
    assert load_key(hex_file) == bytes(32)
    raw_file = tmp_path / 'k.bin'
    raw_file.write_bytes(b'a long enough secret')
    assert load_key(raw_file) == b'a long enough secret'
    short = tmp_path / 'short'
    short.write_bytes(b'tiny')
    with pytest.raises(KeyFileError, match='at least 16'):
        load_key(short)
    with pytest.raises(KeyFileError, match='cannot be read'):
        load_key(tmp_path / 'missing')


def test_replay_window_accepts_each_seq_once():
    window = ReplayWindow(64)
    window.start(1)
    assert window.accept(3) is Verdict.ACCEPT
    assert window.accept(3) is Verdict.DUPLICATE
    assert window.accept(1) is Verdict.ACCEPT
    assert window.cum == 2
    assert window.accept(2) is Verdict.ACCEPT
    assert window.cum == 4 and window.mask == 0
    assert window.accept(1) is Verdict.TOO_OLD
    assert window.accept(4 + 64) is Verdict.AHEAD


@settings(max_examples=200)
@given(st.integers(0, 2**32))
def test_replay_window_matches_a_set_model(seed):
    rng = random.Random(seed)
    window = ReplayWindow(200)
    window.start(1)
    seen = set()
    for _ in range(300):
        seq = rng.randint(max(1, window.cum - 5), window.cum + 210)
        verdict = window.check(seq)
        cum_before = window.cum
        assert window.accept(seq) is verdict
        if seq < cum_before and seq not in seen:
            assert verdict in (Verdict.TOO_OLD, Verdict.DUPLICATE)
        elif verdict is Verdict.ACCEPT:
            assert seq not in seen
            seen.add(seq)
        elif verdict is Verdict.DUPLICATE:
            assert seq in seen
        assert all(s in seen for s in range(1, window.cum))
        assert window.cum not in seen


def test_advance_to_skips_abandoned_seqs_and_keeps_later_arrivals():
    window = ReplayWindow(64)
    window.start(1)
    window.accept(5)
    window.accept(6)
    window.advance_to(5)
    assert window.cum == 7
    assert window.accept(2) is Verdict.TOO_OLD


def test_sliding_window_holes_never_block():
    window = SlidingWindow(8)
    assert window.accept(1) is Verdict.ACCEPT
    assert window.accept(5) is Verdict.ACCEPT
    assert window.accept(1) is Verdict.DUPLICATE
    assert window.accept(3) is Verdict.ACCEPT
    assert window.accept(100) is Verdict.ACCEPT
    assert window.accept(50) is Verdict.TOO_OLD


def test_tags_are_truncated_standard_hmac_sha256():
    import hashlib
    import hmac
    key, body = b'k' * 32, b'some datagram bytes'
    expected = hmac.new(key, body, hashlib.sha256).digest()[:16]
    assert Authenticator(key).tag(body) == expected


def test_rotation_verifies_with_the_previous_key_and_signs_with_the_new():
    old, new = b'o' * 32, b'n' * 32
    rotating = Authenticator(new, previous=old)
    body = b'header and payload'
    assert rotating.verify(Authenticator(old).seal(body))
    assert rotating.verified_with_previous == 1
    assert rotating.seal(body) == Authenticator(new).seal(body)
    assert not Authenticator(old).verify(rotating.seal(body))
    assert not rotating.verify(Authenticator(b'x' * 32).seal(body))
    with pytest.raises(ValueError):
        Authenticator(None, previous=old)
