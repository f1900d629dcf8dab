"""The bridge's config: the message limit and the peer addresses are checked together."""

from achord_common.param_spec import ParameterError
from achord_common.payload_codec import DEFAULT_MAX_MESSAGE_BYTES, envelope_bytes_for
from achord_mm_bridge.config import build_config
import pytest


def _values(**extra):
    values = {'robot_id': 'base', 'bind_host': '0.0.0.0', 'bind_port': 47400,
              'peer_ids': ['spot1', 'spot2'],
              'peers.spot1.host': '10.0.0.1', 'peers.spot2.host': '10.0.0.2'}
    values.update(extra)
    return values


def test_default_limit_is_the_reporters_and_the_engine_carries_its_envelopes():
    cfg = build_config(_values(), epoch=1)
    assert cfg.max_message_bytes == DEFAULT_MAX_MESSAGE_BYTES >= 64 * 1024 * 1024
    assert cfg.engine.max_message_bytes == envelope_bytes_for(DEFAULT_MAX_MESSAGE_BYTES)


def test_two_peers_at_one_address_are_refused():
    with pytest.raises(ParameterError, match="'peers.spot2.host' = '10.0.0.1' with port 47400 "
                                             "is the address of peer 'spot1' too"):
        build_config(_values(**{'peers.spot2.host': '10.0.0.1'}), epoch=1)
    # The same host on another port is another bridge.
    build_config(_values(**{'peers.spot2.host': '10.0.0.1', 'peers.spot2.port': 47401}),
                 epoch=1)


@pytest.mark.parametrize('host', ['127.0.0.1', 'localhost', '127.0.0.2'])
def test_a_peer_at_the_bridges_own_address_is_refused(host):
    with pytest.raises(ParameterError, match="this bridge's own address"):
        build_config(_values(**{'peers.spot1.host': host}), epoch=1)


def test_a_peer_on_loopback_at_another_port_is_fine():
    build_config(_values(**{'peers.spot1.host': '127.0.0.1', 'peers.spot1.port': 47401}),
                 epoch=1)


def test_a_limit_above_the_queue_bound_is_refused():
    with pytest.raises(ParameterError, match="'max_message_bytes' = 134217728 needs "
                                             'max_queued_bytes >='):
        build_config(_values(max_message_bytes=128 * 1024 * 1024), epoch=1)
