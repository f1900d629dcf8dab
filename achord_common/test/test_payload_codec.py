"""Payload codecs: round trips, and every kind of bad payload is a CodecError, not a crash."""

import bz2

from achord_common.payload_codec import (Codec, CodecError, compress, decompress,
                                         inflate_bounded)
from hypothesis import given, settings, strategies as st
import pytest


@settings(max_examples=60, deadline=None, derandomize=True)
@given(data=st.binary(max_size=5000), codec=st.sampled_from(list(Codec)))
def test_every_codec_round_trips(data, codec):
    assert decompress(int(codec), compress(codec, data), len(data)) == data


def test_unknown_codec_is_reported_as_bad_codec():
    with pytest.raises(CodecError) as info:
        decompress(9, b'abc', 3)
    assert info.value.reason == 'bad_codec'


@pytest.mark.parametrize('codec', [Codec.BZIP2, Codec.ZLIB, Codec.LZMA])
def test_garbage_payload_is_reported_as_decompress_failed(codec):
    with pytest.raises(CodecError) as info:
        decompress(int(codec), b'\x00not compressed at all\xff' * 3, 100)
    assert info.value.reason == 'decompress_failed'


@pytest.mark.parametrize('codec', [Codec.BZIP2, Codec.ZLIB, Codec.LZMA])
def test_truncated_payload_is_reported(codec):
    blob = compress(codec, bytes(range(256)) * 20)
    with pytest.raises(CodecError):
        decompress(int(codec), blob[:len(blob) // 2], 5120)


def test_wrong_raw_size_is_reported_and_expansion_is_bounded():
    bomb = bz2.compress(bytes(10_000_000))
    with pytest.raises(CodecError) as info:
        decompress(int(Codec.BZIP2), bomb, 1000)
    assert 'raw_size = 1000' in str(info.value)
    with pytest.raises(CodecError):
        decompress(int(Codec.NONE), b'abcd', 3)


def test_codec_names_parse():
    assert Codec.parse('bzip2') is Codec.BZIP2
    assert Codec.parse(' None ') is Codec.NONE
    with pytest.raises(ValueError, match='expected one of'):
        Codec.parse('gzip')


_BOMB_PROBE = r'''
import resource, sys, zlib
from achord_common.payload_codec import Codec, CodecError, decompress
limit = 64 * 1024 * 1024
# 1 GiB of zeros in 1 MiB segments, each fully flushed so all compress alike; the trailer
# is the Adler-32 of 1 GiB of zeros (a = 1, b = n mod 65521), so the stream is valid.
packer = zlib.compressobj(9)
block = bytes(1 << 20)
first = packer.compress(block) + packer.flush(zlib.Z_FULL_FLUSH)
segment = packer.compress(block) + packer.flush(zlib.Z_FULL_FLUSH)
last = packer.compress(block) + packer.flush()
n = 1 << 30
bomb = first + segment * 1022 + last[:-4] + (((n % 65521) << 16) | 1).to_bytes(4, 'big')
del block
claims = {'claims_4gib': 4 << 30, 'claims_limit': limit, 'claims_1mib': 1 << 20}
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
try:
    decompress(int(Codec.ZLIB), bomb, claims[sys.argv[1]], max_bytes=limit)
    print('accepted')
except CodecError as error:
    print(error.reason)
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(len(bomb), after - before)
'''


@pytest.mark.parametrize('claim, reason, most_mib', [
    ('claims_4gib', 'payload_too_large', 1),     # refused before decoding anything
    ('claims_limit', 'payload_too_large', 80),   # decoded up to the 64 MiB limit, no further
    ('claims_1mib', 'decompress_failed', 4),     # refused at the declared size
])
def test_decompression_bomb_is_refused_within_the_bound(claim, reason, most_mib):
    """A 1 MB zlib payload expanding to 1 GiB never costs more than the configured limit."""
    import subprocess
    import sys
    done = subprocess.run([sys.executable, '-c', _BOMB_PROBE, claim], capture_output=True,
                          text=True, timeout=120, check=True)
    verdict, sizes = done.stdout.split('\n')[:2]
    bomb_bytes, grown = (int(x) for x in sizes.split())
    assert verdict == reason
    assert bomb_bytes < 1_100_000
    assert grown <= most_mib * 1024 * 1024, f'peak RSS grew by {grown / 2**20:.1f} MiB'


def test_limit_refuses_a_large_declared_size_without_decoding():
    with pytest.raises(CodecError) as info:
        decompress(int(Codec.BZIP2), b'garbage', 10_000, max_bytes=1000)
    assert info.value.reason == 'payload_too_large'


@pytest.mark.parametrize('codec', [Codec.BZIP2, Codec.ZLIB, Codec.LZMA])
def test_payload_larger_than_one_step_round_trips(codec):
    data = bytes(range(256)) * 6_000  # 1.5 MB: two decode steps
    assert decompress(int(codec), compress(codec, data), len(data), max_bytes=len(data)) == data


@pytest.mark.parametrize('codec', [Codec.BZIP2, Codec.ZLIB, Codec.LZMA])
def test_inflate_bounded_refuses_past_the_limit(codec):
    blob = compress(codec, bytes(3_000_000))
    assert inflate_bounded(codec, blob, 3_000_000) == bytes(3_000_000)
    with pytest.raises(CodecError) as info:
        inflate_bounded(codec, blob, 2_999_999)
    assert info.value.reason == 'payload_too_large'
