"""Payload codecs: round trips, and every kind of bad payload is a CodecError, not a crash."""

import bz2

from achord_data_reporter.payload_codec import Codec, CodecError, compress, decompress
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
