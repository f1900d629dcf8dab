"""The one varint codec of the wire formats: round trip, size, strictness."""

from achord_mm_bridge import varint
from hypothesis import given, strategies as st
import pytest


@given(st.integers(0, 2**70))
def test_round_trip_and_size(value):
    out = bytearray()
    varint.put(value, out)
    assert len(out) == varint.size(value)
    assert varint.get(memoryview(bytes(out)), 0, len(out), max_bytes=11,
                      minimal=True) == (value, len(out))


def test_refuses_truncated_long_and_overlong():
    view = memoryview(b'\x80\x80\x01\x8a\x00')
    with pytest.raises(varint.VarintError, match='truncated'):
        varint.get(view, 0, 2, max_bytes=5)
    with pytest.raises(varint.VarintError, match='longer than 2'):
        varint.get(view, 0, 3, max_bytes=2)
    with pytest.raises(varint.VarintError, match='overlong'):
        varint.get(view, 3, 5, max_bytes=5, minimal=True)
    assert varint.get(view, 3, 5, max_bytes=5) == (10, 5)
    with pytest.raises(ValueError):
        varint.put(-1, bytearray())
