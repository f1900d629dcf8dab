"""The bridge's config: the message limit and the peer addresses are checked together."""

from pathlib import Path

from achord_common.param_spec import ParameterError
from achord_common.payload_codec import DEFAULT_MAX_MESSAGE_BYTES, envelope_bytes_for
from achord_mm_bridge.config import BASE_SPECS, build_config
from achord_mm_bridge.framing import encode_probe, PROBE_HEADER_BYTES, TAG_BYTES
import pytest
import yaml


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


@pytest.mark.parametrize('extra', [
    {'bind_host': '10.0.0.9'}, {'announce_host': '10.0.0.9'}])
def test_bind_port_0_takes_any_free_port_when_the_bridge_announces_it(extra):
    # The only way peers learn a port the kernel picked is the announcement.
    cfg = build_config(_values(bind_port=0, announce_period_s=1.0, **extra), epoch=1)
    assert cfg.bind_port == 0 and cfg.announce_host == '10.0.0.9'


@pytest.mark.parametrize('extra', [
    {},  # bind_host 0.0.0.0, no announce_host: nothing is announced
    {'bind_host': '10.0.0.9', 'announce_period_s': 0.0},
    {'announce_host': '10.0.0.9', 'announce_period_s': 0.0}])
def test_bind_port_0_without_announcements_is_refused_naming_it(extra):
    with pytest.raises(ParameterError, match=r"'bind_port' = 0 \(any free port\) needs "
                                             'announcements'):
        build_config(_values(bind_port=0, **extra), epoch=1)


def test_a_peer_on_loopback_at_another_port_is_fine():
    build_config(_values(**{'peers.spot1.host': '127.0.0.1', 'peers.spot1.port': 47401}),
                 epoch=1)


def test_a_limit_above_the_queue_bound_is_refused():
    with pytest.raises(ParameterError, match="'max_message_bytes' = 134217728 needs "
                                             'max_queued_bytes >='):
        build_config(_values(max_message_bytes=128 * 1024 * 1024), epoch=1)


def test_hop_ack_parameters_reach_the_engine_and_a_hold_past_the_rto_is_refused():
    cfg = build_config(_values(ack_every=8, ack_delay_s=0.04), epoch=1)
    assert (cfg.engine.ack_every, cfg.engine.ack_delay_s) == (8, 0.04)
    assert build_config(_values(), epoch=1).engine.ack_delay_s == 0.025
    with pytest.raises(ParameterError, match="'ack_delay_s' = 0.2 must be below rto_min_s"):
        build_config(_values(ack_delay_s=0.2), epoch=1)
    with pytest.raises(ParameterError, match="'ack_every' = 0"):
        build_config(_values(ack_every=0), epoch=1)


def _ts(**extra):
    return _values(topic_names=['pose', 'map'], **{
        'topics.pose.data_class': 'time-sensitive',
        'topics.pose.type': 'geometry_msgs/msg/PoseStamped',
        'topics.pose.rate_bytes_per_s': 20000.0, 'topics.pose.destinations': ['spot1'],
        'topics.map.rate_bytes_per_s': 100000.0, **extra})


def test_a_time_sensitive_topic_gets_a_share_a_route_and_a_republish_name():
    cfg = build_config(_ts(), epoch=1)
    (topic,) = cfg.time_sensitive
    assert (topic.name, topic.destinations, topic.local_topic, topic.lifespan_s) == (
        'pose', ('spot1',), 'pose', 0.5)
    assert topic.republish_name('spot2') == 'spot2/pose'
    assert cfg.engine.time_sensitive['pose'].rate_bytes_per_s == 20000.0
    assert 'pose' not in cfg.engine.allocations  # never queued with the reliable topics


@pytest.mark.parametrize('extra, message', [
    ({'topics.pose.rate_bytes_per_s': 0.0}, "'topics.pose.rate_bytes_per_s' = 0.0 must be > 0"),
    ({'topics.pose.type': 'PoseStamped'}, "'topics.pose.type' = 'PoseStamped' must be a full"),
    ({'topics.pose.destinations': ['base']}, "'topics.pose.destinations' = \\['base'\\] has"),
    ({'topics.pose.lifespan_s': 0.0}, "'topics.pose.lifespan_s' = 0.0 is out of range 0.01..60"),
    ({'topics.pose.remote_topic': '{topic}'}, "'topics.pose.remote_topic' = '{topic}' "
                                              'republishes on a topic this bridge reads'),
    ({'topics.map.type': 'std_msgs/msg/String'}, "'topics.map.type' = 'std_msgs/msg/String' "
                                                 'is only for time-sensitive topics'),
    ({'peers.spot1.rate_bytes_per_s': 110000.0}, "'peers.spot1.rate_bytes_per_s' = 110000.0 "
                                                 'is below the sum of topic allocations'),
])
def test_time_sensitive_entries_are_checked_naming_the_parameter(extra, message):
    with pytest.raises(ParameterError, match=message):
        build_config(_ts(**extra), epoch=1)


def test_max_datagram_bytes_defaults_to_an_ethernet_path_and_not_below_the_base():
    cfg = build_config(_values(), epoch=1)
    assert (cfg.engine.datagram_bytes, cfg.engine.max_datagram_bytes) == (1200, 1472)
    assert build_config(_values(datagram_bytes=1400, max_datagram_bytes=1400),
                        epoch=1).engine.max_datagram_bytes == 1400
    with pytest.raises(ParameterError, match="'max_datagram_bytes' = 1300 must be >= "
                                             'datagram_bytes = 1400'):
        build_config(_values(datagram_bytes=1400, max_datagram_bytes=1300), epoch=1)
    with pytest.raises(ParameterError, match='max_datagram_bytes'):
        build_config(_values(max_datagram_bytes=65508), epoch=1)


def test_the_probe_descriptions_say_what_the_engine_does():
    # They said 96 bytes (a version 3 header) and that keepalive_s paced unreachable peers.
    spec = {s.name: s for s in BASE_SPECS}
    probe = PROBE_HEADER_BYTES + len(encode_probe(2**63, 1000)) + TAG_BYTES + 28  # IP/UDP
    assert probe == 78
    assert f'about {probe} bytes on the wire' in spec['unreachable_probe_s'].description
    assert 'unreachable_probe_s while it is unreachable' in spec['keepalive_s'].description
    cfg = build_config(_values(keepalive_s=0.4, unreachable_probe_s=0.05), epoch=1)
    assert (cfg.engine.keepalive_s, cfg.engine.unreachable_probe_s) == (0.4, 0.05)


def test_the_readme_example_configuration_is_accepted():
    # Its topic allocations (2.005 MB/s) once exceeded spot2's 250 kB/s link: exit 2.
    readme = (Path(__file__).parent.parent / 'README.md').read_text()
    block = readme.split('```yaml\n', 1)[1].split('```', 1)[0]
    values = yaml.safe_load(block)['/spot1/mm_bridge']['ros__parameters']
    cfg = build_config(values, epoch=1)
    assert [p.robot_id for p in cfg.peers] == ['base', 'spot2']
    assert [t.name for t in cfg.time_sensitive] == ['pose']


@pytest.mark.parametrize('host', ['0.0.0.0', '::'])
def test_the_wildcard_address_is_refused_as_the_announced_one(host):
    # It was announced: every robot that took it sent this bridge's datagrams to itself.
    with pytest.raises(ParameterError, match=f"'announce_host' = '{host}' is no address"):
        build_config(_values(announce_host=host), epoch=1)
    assert build_config(_values(), epoch=1).announce_host == ''  # bind_host 0.0.0.0: none
    assert build_config(_values(announce_host='10.0.0.9'), epoch=1).announce_host == '10.0.0.9'


@pytest.mark.parametrize('name, value', [('host', '10.0.0.3'), ('port', 47401),
                                         ('rate_bytes_per_s', 1e5)])
def test_a_link_setting_of_a_peer_reached_via_another_is_refused_naming_it(name, value):
    # It was ignored: the link to the relay carries the peer's data, at the relay link's rate.
    via = {'peers.spot2.via': 'spot1', 'peers.spot2.host': ''}
    cfg = build_config(_values(**via), epoch=1)
    assert [p.robot_id for p in cfg.peers] == ['spot1'] and cfg.routes == {'spot2': 'spot1'}
    with pytest.raises(ParameterError, match=rf"'peers\.spot2\.{name}' = .* does not apply "
                                             r"with peers\.spot2\.via = 'spot1'"):
        build_config(_values(**{**via, f'peers.spot2.{name}': value}), epoch=1)
