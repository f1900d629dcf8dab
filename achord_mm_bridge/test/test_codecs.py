"""Codecs round-trip, skip when they do not shrink, and refuse bombs and garbage."""

import os

from achord_mm_bridge import codecs
import pytest


@pytest.mark.parametrize('codec', [codecs.CODEC_BZIP2, codecs.CODEC_ZLIB, codecs.CODEC_LZMA])
def test_compressible_data_round_trips(codec):
    data = b'tunnel ' * 1000
    used, packed = codecs.compress(codec, data)
    assert used == codec and len(packed) < len(data)
    assert codecs.decompress(used, packed, max_bytes=len(data)) == data


@pytest.mark.parametrize('codec', [codecs.CODEC_BZIP2, codecs.CODEC_ZLIB, codecs.CODEC_LZMA])
def test_incompressible_data_goes_uncompressed(codec):
    data = os.urandom(2000)
    assert codecs.compress(codec, data) == (codecs.CODEC_NONE, data)


def test_decompression_bomb_and_garbage_are_refused():
    _, packed = codecs.compress(codecs.CODEC_ZLIB, bytes(100000))
    with pytest.raises(codecs.CodecError, match='exceeds'):
        codecs.decompress(codecs.CODEC_ZLIB, packed, max_bytes=1000)
    for codec in (1, 2, 3):
        with pytest.raises(codecs.CodecError):
            codecs.decompress(codec, b'not compressed at all', max_bytes=1000)
    _, packed = codecs.compress(codecs.CODEC_BZIP2, b'abc' * 1000)
    with pytest.raises(codecs.CodecError, match='truncated'):
        codecs.decompress(codecs.CODEC_BZIP2, packed[:-5], max_bytes=10**6)


def test_parse_names():
    assert codecs.parse('BZIP2') == codecs.CODEC_BZIP2
    with pytest.raises(ValueError, match='expected one of'):
        codecs.parse('gzip')
