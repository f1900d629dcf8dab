"""Routing fields read from CDR bytes match what rclpy serialized."""

from achord_mm_bridge.cdr_peek import CdrError, peek_ack, peek_envelope
from achord_msgs.msg import Ack, Envelope
from hypothesis import given, settings, strategies as st
import pytest
from rclpy.serialization import serialize_message

names = st.text(st.characters(codec='utf-8', exclude_characters='\x00'), max_size=40)


@settings(max_examples=200, deadline=None)
@given(names, names, names, names, st.integers(0, 255), st.integers(0, 2**64 - 1),
       st.integers(0, 255), st.binary(max_size=64))
def test_envelope_route_matches_rclpy(source, destination, topic, type_name, data_class, seq,
                                      codec, payload):
    msg = Envelope(source=source, destination=destination, topic=topic, type_name=type_name,
                   data_class=data_class, seq=seq, codec=codec, payload=payload)
    route = peek_envelope(serialize_message(msg))
    assert (route.source, route.destination, route.topic, route.data_class, route.codec) == (
        source, destination, topic, data_class, codec)


@settings(max_examples=100, deadline=None)
@given(names, names, names)
def test_ack_route_matches_rclpy(source, destination, topic):
    route = peek_ack(serialize_message(Ack(source=source, destination=destination,
                                           topic=topic)))
    assert (route.source, route.destination, route.topic) == (source, destination, topic)


@given(st.binary(max_size=200))
def test_garbage_raises_cdr_error_only(data):
    try:
        peek_envelope(data)
    except CdrError:
        pass


def test_truncated_envelope_is_refused():
    raw = serialize_message(Envelope(source='spot1', destination='base', topic='t'))
    with pytest.raises(CdrError):
        peek_envelope(raw[:20])
