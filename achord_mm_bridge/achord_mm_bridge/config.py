"""
The bridge's parameters and the one frozen config built from them.

Peer and topic parameters depend on `peer_ids` and `topic_names`, so the node declares
`BASE_SPECS` first, then `peer_specs(id)` and `topic_specs(name)` for every listed entry,
and hands all values to `build_config`, which names the first wrong parameter.
"""

from __future__ import annotations

from dataclasses import dataclass
import ipaddress
import re
from typing import Any, Mapping

from achord_common.data_classes import DataClass, TIME_SENSITIVE_LIFESPAN_S
from achord_common.health import HEALTH_SPECS
from achord_common.param_spec import ParameterError, ParamSpec
from achord_common.payload_codec import DEFAULT_MAX_MESSAGE_BYTES, envelope_bytes_for
from achord_common.team_key import KEY_SPECS
from achord_common.topic_names import (check_name_template, check_read_and_republished,
                                       check_topic_name, ROBOT_ID, TOPIC_NAME, TYPE_NAME)

from achord_mm_bridge import codecs
from achord_mm_bridge.aead import CIPHERS, OVERHEAD_BYTES as AEAD_OVERHEAD_BYTES
from achord_mm_bridge.engine_config import EngineConfig, TimeSensitiveTopic
from achord_mm_bridge.framing import HEADER_BYTES, MAX_DATAGRAM_BYTES, TAG_BYTES
from achord_mm_bridge.path_rate import PathRateConfig
from achord_mm_bridge.peer_link import MAX_WINDOW, topic_id_of
from achord_mm_bridge.peers import Peer
from achord_mm_bridge.token_bucket import Allocation

_HOST = re.compile(r'^[A-Za-z0-9]([A-Za-z0-9.-]*[A-Za-z0-9])?$')
CODEC_CHOICES = tuple(codecs.NAMES)
SECURITY_CHOICES = ('hmac', 'aead')
RELIABLE_CLASSES = ('key', 'mission-critical')
BRIDGE_CLASSES = RELIABLE_CLASSES + ('time-sensitive',)
DEFAULT_REMOTE_TOPIC = '{source}/{topic}'
# Scheduling name of end-to-end Acks: small, and they unblock the peer's queues.
ACK_TOPIC = 'achord/acks'
ACK_PRIORITY = 0

BASE_SPECS = (
    ParamSpec('robot_id', '', 'Robot id of this robot, as peers and Envelopes name it'),
    ParamSpec('bind_host', '0.0.0.0', 'Local address the UDP socket binds to'),
    ParamSpec('bind_port', 47400,
              'Local UDP port (0: any free port, picked at start-up, logged, announced and '
              'in /diagnostics; needs announcements, the only way peers learn it)',
              minimum=0, maximum=65535),
    ParamSpec('announce_host', '',
              "Address announced on /achord/peers ('' = bind_host; nothing is announced "
              'when that is 0.0.0.0)'),
    ParamSpec('announce_period_s', 2.0, 'Period of peer announcements, in s (0: never)',
              minimum=0.0, maximum=3600.0),
    ParamSpec('accept_announced_peers', True,
              'Add robots that announce themselves but are not in peer_ids'),
    *KEY_SPECS,
    ParamSpec('datagram_security', 'hmac',
              'hmac: datagrams are authenticated (HMAC-SHA256), readable on the radio; aead: '
              'authenticated and encrypted (nobody without the key reads payloads, epochs or '
              'sequence numbers). Every bridge of a team must use the same',
              choices=SECURITY_CHOICES),
    ParamSpec('aead_cipher', 'chacha20-poly1305',
              'Cipher of datagram_security aead (every bridge of a team the same)',
              choices=tuple(CIPHERS)),
    ParamSpec('datagram_bytes', 1200,
              'Largest UDP payload sent until a larger one is found to cross, in bytes: the '
              'base every path must carry (keep under the smallest path MTU minus 28)',
              minimum=HEADER_BYTES + TAG_BYTES + 64, maximum=MAX_DATAGRAM_BYTES),
    ParamSpec('max_datagram_bytes', 1472,
              'Largest UDP payload path MTU discovery may raise a link to, in bytes (probes '
              'with DF set, per peer; Linux); >= datagram_bytes, equal: no discovery '
              '(1472: a 1500-byte Ethernet MTU)',
              minimum=HEADER_BYTES + TAG_BYTES + 64, maximum=MAX_DATAGRAM_BYTES),
    ParamSpec('window', 2048, 'Selective-repeat send window per peer, in datagrams',
              minimum=1, maximum=MAX_WINDOW),
    ParamSpec('ack_every', 32, 'A hop ACK goes out at once after this many new datagrams',
              minimum=1, maximum=MAX_WINDOW),
    ParamSpec('ack_delay_s', 0.025, 'Longest a hop ACK waits (for a DATA datagram to ride in), '
              'in s; reported in it and taken off the peer\'s RTT samples',
              minimum=0.0, maximum=1.0),
    ParamSpec('rto_initial_s', 1.0, 'Retransmission timeout before an RTT is measured, s',
              minimum=0.001, maximum=60.0),
    ParamSpec('rto_min_s', 0.2, 'Lower bound of the retransmission timeout, s',
              minimum=0.001, maximum=60.0),
    ParamSpec('rto_max_s', 10.0, 'Upper bound of the timeout and its backoff, s',
              minimum=0.01, maximum=600.0),
    ParamSpec('dead_after_s', 2.0, 'A peer silent this long is unreachable, s',
              minimum=0.05, maximum=600.0),
    ParamSpec('keepalive_s', 0.5,
              'Probe period while a peer is quiet, s (< dead_after_s; unreachable_probe_s '
              'while it is unreachable)',
              minimum=0.01, maximum=60.0),
    ParamSpec('unreachable_probe_s', 0.1,
              'Probe period while a peer is unreachable, s: a peer that comes back is found '
              'within about this (each probe is about 78 bytes on the wire with IP/UDP)',
              minimum=0.01, maximum=60.0),
    ParamSpec('reassembly_timeout_s', 30.0,
              'A partial message with no new chunk this long, its peer reachable, is freed, s',
              minimum=0.1, maximum=3600.0),
    ParamSpec('max_message_bytes', DEFAULT_MAX_MESSAGE_BYTES,
              "Largest message carried, in bytes: the Data Reporter's limit of the same name "
              '(at least the reporter\'s); Envelopes up to this plus a compression and '
              'framing margin are carried', minimum=1024, maximum=2**31),
    ParamSpec('max_partial_bytes', 128 * 1024 * 1024,
              'Most bytes of partial messages held per peer (at least one largest Envelope)',
              minimum=1024, maximum=2**34),
    ParamSpec('max_queued_bytes', 128 * 1024 * 1024,
              'Most bytes handed to the bridge and not yet acknowledged, per peer',
              minimum=1024, maximum=2**34),
    ParamSpec('max_deliveries', 4096,
              'Received messages waiting to be published before the socket stops reading',
              minimum=1, maximum=10**6),
    ParamSpec('socket_buffer_bytes', 4 * 1024 * 1024, 'SO_RCVBUF / SO_SNDBUF requested',
              minimum=65536, maximum=2**30),
    ParamSpec('default_rate_bytes_per_s', 2.5e6,
              'Link budget of announced peers not in peer_ids, in bytes/s', minimum=1.0),
    ParamSpec('link_burst_s', 0.05, 'Link bucket depth, in seconds of its rate',
              minimum=0.001, maximum=10.0),
    ParamSpec('work_conserving', True,
              'Lend allocation a topic leaves unused to others, mission-critical first'),
    ParamSpec('default_codec', 'bzip2',
              'Codec for Envelopes of topics not in topic_names (only if not compressed)',
              choices=CODEC_CHOICES),
    ParamSpec('relay', True,
              'Forward data for another robot when it is a direct peer of this one'),
    ParamSpec('status_period_s', 1.0, 'Period of link_status and /diagnostics, in s',
              minimum=0.05, maximum=60.0),
    ParamSpec('status_min_interval_s', 0.05,
              'link_status also goes out, at most this often, when a peer comes up or goes '
              'down or its rate moves by 1.25 x up or 0.67 x down, in s; 0: only periodic',
              minimum=0.0, maximum=60.0),
    *HEALTH_SPECS,
    ParamSpec('path_rate_control', True,
              'Send at what the path to each peer carries (delivery rate and queueing '
              'delay, not loss), within its budget; false sends at the budget'),
    ParamSpec('path_target_delay_s', 0.02,
              'Queueing delay above the smallest round trip that counts as a queue, s',
              minimum=0.001, maximum=5.0),
    ParamSpec('path_ramp_s', 2.0,
              'A path that clears gives the whole budget back within about this, s',
              minimum=0.05, maximum=600.0),
    ParamSpec('warn_loss', 0.3,
              'Diagnostics WARN naming a peer whose measured loss is above this (0..1)',
              minimum=0.0, maximum=1.0),
    ParamSpec('warn_retx_per_new', 1.0,
              'Diagnostics WARN naming a peer with more retransmissions per new datagram',
              minimum=0.0, maximum=1000.0),
    ParamSpec('peer_ids', [], 'Robot ids of the static peers (peers.<id>.* give each one)'),
    ParamSpec('topic_names', [],
              'Shared topics with a bandwidth allocation (topics.<name>.* give each one)'),
)


def peer_specs(robot_id: str) -> tuple[ParamSpec, ...]:
    """Return the parameters of one static peer."""
    p = f'peers.{robot_id}.'
    return (
        ParamSpec(p + 'host', '', 'Host name or IP address of the peer\'s bridge'),
        ParamSpec(p + 'port', 47400, 'UDP port of the peer\'s bridge', minimum=1,
                  maximum=65535),
        ParamSpec(p + 'rate_bytes_per_s', 2.5e6,
                  'Link budget towards the peer, in bytes/s (live: a change applies at once, '
                  'checked against the topic allocations)', minimum=1.0, read_only=False),
        ParamSpec(p + 'via', '',
                  "Reach this robot through another peer that relays ('' = directly; then "
                  'host is not needed)'),
    )


def topic_specs(name: str) -> tuple[ParamSpec, ...]:
    """Return the parameters of one shared topic's allocation (and, time-sensitive, route)."""
    p = f'topics.{name}.'
    return (
        ParamSpec(p + 'rate_bytes_per_s', 0.0,
                  'Allocation on every link, in bytes/s (0: only the link limits it; '
                  'time-sensitive: its bounded share, > 0; live: a change applies at once, '
                  'checked against every link budget)', minimum=0.0, read_only=False),
        ParamSpec(p + 'burst_bytes', 65536.0, 'Allocation bucket depth, in bytes (live)',
                  minimum=1.0, read_only=False),
        ParamSpec(p + 'data_class', 'key',
                  'Data class: key and mission-critical set the priority of what the Data '
                  'Reporter sends; time-sensitive topics the bridge carries itself (latest '
                  'value wins, lifespan, never retransmitted)', choices=BRIDGE_CLASSES),
        ParamSpec(p + 'codec', 'bzip2', 'Codec for Envelopes that arrive uncompressed',
                  choices=CODEC_CHOICES),
        ParamSpec(p + 'type', '',
                  'Time-sensitive only: full ROS type name, e.g. geometry_msgs/msg/PoseStamped '
                  '(both ends the same)'),
        ParamSpec(p + 'destinations', [],
                  'Time-sensitive only: robot ids the local topic is sent to (empty: receive '
                  'only)'),
        ParamSpec(p + 'local_topic', '',
                  'Time-sensitive only: local topic read for sending (default: the name)'),
        ParamSpec(p + 'remote_topic', DEFAULT_REMOTE_TOPIC,
                  'Time-sensitive only: local topic received samples are republished on '
                  '({source}, {topic} substituted)'),
        ParamSpec(p + 'lifespan_s', TIME_SENSITIVE_LIFESPAN_S,
                  'Time-sensitive only: a sample older than this is dropped on the way and '
                  'by the republisher (DDS lifespan), in s', minimum=0.01, maximum=60.0),
    )


@dataclass(frozen=True)
class TimeSensitiveConfig:
    """One time-sensitive topic: what the bridge reads, where it sends it, how it republishes."""

    name: str
    type_name: str
    destinations: tuple[str, ...]
    local_topic: str
    remote_topic: str
    lifespan_s: float

    def republish_name(self, source: str) -> str:
        """Return the local topic samples of this topic from `source` are republished on."""
        return self.remote_topic.format(source=source, topic=self.name)


@dataclass(frozen=True)
class BridgeConfig:
    """Everything the bridge needs, validated."""

    robot_id: str
    bind_host: str
    bind_port: int
    announce_host: str
    announce_period_s: float
    accept_announced_peers: bool
    key_file: str
    max_message_bytes: int
    previous_key_file: str
    allow_unauthenticated: bool
    datagram_security: str
    aead_cipher: str
    max_deliveries: int
    socket_buffer_bytes: int
    default_rate_bytes_per_s: float
    default_codec: int
    relay: bool
    status_period_s: float
    status_min_interval_s: float
    warn_loss: float
    warn_retx_per_new: float
    peers: tuple[Peer, ...]
    routes: Mapping[str, str]
    topic_codecs: Mapping[str, int]
    engine: EngineConfig
    time_sensitive: tuple[TimeSensitiveConfig, ...] = ()
    diagnostics_quiet_s: float = 30.0
    diagnostics_stranded_after_s: float = 60.0

    def next_hop(self, destination: str) -> str:
        """Return the peer a message for `destination` is handed to."""
        return self.routes.get(destination, destination)

    def codec_for(self, topic: str) -> int:
        """Return the codec the bridge applies to an uncompressed Envelope of `topic`."""
        return self.topic_codecs.get(topic, self.default_codec)


def _fail(name: str, value: Any, why: str) -> ParameterError:
    return ParameterError(f"parameter '{name}' = {value!r} {why}")


def _check_host(name: str, value: str, *, allow_empty: bool = False) -> None:
    if not value and allow_empty:
        return
    try:
        ipaddress.ip_address(value)
        return
    except ValueError:
        pass
    if not _HOST.match(value) or len(value) > 253:
        raise _fail(name, value, 'is not an IP address or host name')


def _address_key(host: str) -> str:
    """Return a host as compared for clashes ('localhost' is 127.0.0.1)."""
    name = host.strip().lower().rstrip('.')
    if name == 'localhost':
        return '127.0.0.1'
    try:
        return str(ipaddress.ip_address(name))
    except ValueError:
        return name


def _is_loopback(key: str) -> bool:
    try:
        return ipaddress.ip_address(key).is_loopback
    except ValueError:
        return False


def _check_addresses(peers: list[Peer], base: Mapping[str, Any]) -> None:
    """Refuse two peers at one address, and a peer at this bridge's own address."""
    own_port = base['bind_port']
    own_hosts = {_address_key(base['bind_host'])}
    if base['announce_host']:
        own_hosts.add(_address_key(base['announce_host']))
    wildcard = base['bind_host'] in ('0.0.0.0', '::')  # it listens on loopback too
    seen: dict[tuple[str, int], str] = {}
    for peer in peers:
        key = (_address_key(peer.host), peer.port)
        name = f'peers.{peer.robot_id}.host'
        if peer.port == own_port and (key[0] in own_hosts or wildcard and _is_loopback(key[0])):
            raise _fail(name, peer.host,
                        f"with port {peer.port} is this bridge's own address (bind_host "
                        f"{base['bind_host']}, bind_port {own_port}); datagrams would loop "
                        'back to it')
        if key in seen:
            raise _fail(name, peer.host,
                        f"with port {peer.port} is the address of peer '{seen[key]}' too; "
                        'each peer needs its own address')
        seen[key] = peer.robot_id


def _time_sensitive(name: str, tv: Mapping[str, Any], robot_id: str) -> TimeSensitiveConfig:
    """Validate one time-sensitive topic's entries."""
    p = f'topics.{name}.'
    if not TYPE_NAME.match(tv[p + 'type']):
        raise _fail(p + 'type', tv[p + 'type'], 'must be a full type name such as '
                                                'geometry_msgs/msg/PoseStamped')
    if not tv[p + 'rate_bytes_per_s'] > 0:
        raise _fail(p + 'rate_bytes_per_s', tv[p + 'rate_bytes_per_s'],
                    'must be > 0: a time-sensitive topic has a bounded share of every link')
    destinations = tv[p + 'destinations']
    for dest in destinations:
        if not ROBOT_ID.match(dest) or dest == robot_id:
            raise _fail(p + 'destinations', destinations,
                        f"has {dest!r}, which is not another robot's id")
    if len(set(destinations)) != len(destinations):
        raise _fail(p + 'destinations', destinations, 'lists a robot twice')
    local_topic = tv[p + 'local_topic'] or name
    check_topic_name(p + 'local_topic' if tv[p + 'local_topic'] else 'topic_names', local_topic)
    check_name_template(p + 'remote_topic', tv[p + 'remote_topic'])
    return TimeSensitiveConfig(name=name, type_name=tv[p + 'type'],
                               destinations=tuple(destinations), local_topic=local_topic,
                               remote_topic=tv[p + 'remote_topic'],
                               lifespan_s=tv[p + 'lifespan_s'])


def build_config(values: Mapping[str, Any], *, epoch: int) -> BridgeConfig:
    """Validate every declared value and build the config; raise ParameterError naming one."""
    base = {spec.name: spec.check(values.get(spec.name, spec.default)) for spec in BASE_SPECS}
    robot_id = base['robot_id']
    if not ROBOT_ID.match(robot_id):
        raise _fail('robot_id', robot_id, 'must be set to a robot id such as "spot1" '
                                          '(a letter, then letters, digits or _)')
    _check_host('bind_host', base['bind_host'])
    _check_host('announce_host', base['announce_host'], allow_empty=True)
    if base['announce_host'] in ('0.0.0.0', '::'):
        raise _fail('announce_host', base['announce_host'],
                    'is no address to send to (peers would send to themselves); give this '
                    "robot's address, or '' to announce nothing while bind_host is 0.0.0.0")
    announce_host = base['announce_host'] or (
        '' if base['bind_host'] == '0.0.0.0' else base['bind_host'])
    if base['bind_port'] == 0 and not (announce_host and base['announce_period_s'] > 0):
        raise _fail('bind_port', 0, '(any free port) needs announcements, or no peer could '
                                    'learn the port: set announce_period_s > 0 and '
                                    'announce_host (or a bind_host other than 0.0.0.0)')
    if not base['rto_min_s'] <= base['rto_initial_s'] <= base['rto_max_s']:
        raise ParameterError(
            "parameters 'rto_min_s' <= 'rto_initial_s' <= 'rto_max_s' must hold, found "
            f"{base['rto_min_s']}, {base['rto_initial_s']}, {base['rto_max_s']}")
    if base['ack_delay_s'] >= base['rto_min_s']:
        raise _fail('ack_delay_s', base['ack_delay_s'],
                    f"must be below rto_min_s = {base['rto_min_s']} (a peer that has not yet "
                    'learnt the delay from the ACKs would time out waiting for them)')
    if base['keepalive_s'] >= base['dead_after_s']:
        raise _fail('keepalive_s', base['keepalive_s'],
                    f"must be below dead_after_s = {base['dead_after_s']} (a quiet peer "
                    'would be declared dead before it was probed)')
    wire_limit = envelope_bytes_for(base['max_message_bytes'])
    for bound in ('max_queued_bytes', 'max_partial_bytes'):
        if wire_limit > base[bound]:
            raise _fail('max_message_bytes', base['max_message_bytes'],
                        f'needs {bound} >= {wire_limit} (its largest Envelope), found '
                        f'{base[bound]}')
    aead = base['datagram_security'] == 'aead'
    if aead and not base['key_file']:
        raise _fail('datagram_security', 'aead', "needs key_file (the team key it encrypts "
                                                 'with)')
    if base['max_datagram_bytes'] < base['datagram_bytes']:
        raise _fail('max_datagram_bytes', base['max_datagram_bytes'],
                    f"must be >= datagram_bytes = {base['datagram_bytes']} (the size every "
                    'link starts at and falls back to)')
    chunk = base['datagram_bytes'] - HEADER_BYTES - (AEAD_OVERHEAD_BYTES if aead else TAG_BYTES)
    if wire_limit > chunk * 0xFFFF:
        raise _fail('max_message_bytes', base['max_message_bytes'],
                    f'needs more than 65535 chunks of {chunk} bytes (its largest Envelope is '
                    f'{wire_limit} bytes); raise datagram_bytes')
    peers = []
    routes: dict[str, str] = {}
    ids = base['peer_ids']
    if len(set(ids)) != len(ids):
        raise _fail('peer_ids', ids, 'lists a peer twice')
    for peer_id in ids:
        if not ROBOT_ID.match(peer_id):
            raise _fail('peer_ids', ids, f"has '{peer_id}', which is not a robot id")
        if peer_id == robot_id:
            raise _fail('peer_ids', ids, f"lists this robot's own id '{robot_id}'")
        p = f'peers.{peer_id}.'
        spec_values = {s.name: s.check(values.get(s.name, s.default))
                       for s in peer_specs(peer_id)}
        host = spec_values[p + 'host']
        via = spec_values[p + 'via']
        if via:
            if via not in ids or via == peer_id:
                raise _fail(p + 'via', via, 'must be another robot listed in peer_ids')
            for spec in peer_specs(peer_id):  # the link to the relay carries it: say so
                if spec.name != p + 'via' and spec_values[spec.name] != spec.default:
                    raise _fail(spec.name, spec_values[spec.name],
                                f"does not apply with {p}via = '{via}' (the link to '{via}' "
                                'carries its data): leave it unset')
            routes[peer_id] = via
            continue
        if not host:
            raise _fail(p + 'host', host, 'must be set (the peer\'s address, or set via)')
        _check_host(p + 'host', host)
        peers.append(Peer(peer_id, host, spec_values[p + 'port'],
                          spec_values[p + 'rate_bytes_per_s']))
    _check_addresses(peers, base)
    for target, via in routes.items():
        if via in routes:
            raise _fail(f'peers.{target}.via', via,
                        f"is itself reached via '{routes[via]}'; relays must be direct peers")
    allocations: dict[str, Allocation] = {}
    priorities: dict[str, int] = {ACK_TOPIC: ACK_PRIORITY}
    topic_codecs: dict[str, int] = {}
    ts_topics: list[TimeSensitiveConfig] = []
    ts_shares: dict[str, TimeSensitiveTopic] = {}
    names = base['topic_names']
    if len(set(names)) != len(names):
        raise _fail('topic_names', names, 'lists a topic twice')
    for name in names:
        if not TOPIC_NAME.match(name) or name == ACK_TOPIC:
            raise _fail('topic_names', names, f"has '{name}', which is not a shared topic name")
        p = f'topics.{name}.'
        tv = {s.name: s.check(values.get(s.name, s.default)) for s in topic_specs(name)}
        data_class = DataClass.parse(tv[p + 'data_class'])
        if data_class is DataClass.TIME_SENSITIVE:
            ts_topics.append(_time_sensitive(name, tv, robot_id))
            ts_shares[name] = TimeSensitiveTopic(tv[p + 'rate_bytes_per_s'],
                                                 tv[p + 'burst_bytes'],
                                                 topic_id_of(tv[p + 'type']))
            continue
        for only in ('type', 'destinations', 'local_topic', 'remote_topic', 'lifespan_s'):
            spec = next(s for s in topic_specs(name) if s.name == p + only)
            if tv[p + only] != spec.default:
                raise _fail(p + only, tv[p + only],
                            f'is only for time-sensitive topics ({data_class.label} data is '
                            'routed by the Data Reporter); remove it')
        topic_codecs[name] = codecs.parse(tv[p + 'codec'])
        priorities[name] = data_class.release_priority
        if tv[p + 'rate_bytes_per_s'] > 0:
            allocations[name] = Allocation(tv[p + 'rate_bytes_per_s'], tv[p + 'burst_bytes'],
                                           data_class.release_priority)
    check_read_and_republished(ts_topics, who='bridge')
    for peer in peers:
        total = sum(a.rate_bytes_per_s for a in allocations.values()) + sum(
            t.rate_bytes_per_s for t in ts_shares.values())
        if total > peer.rate_bytes_per_s * 1.000001:
            raise _fail(f'peers.{peer.robot_id}.rate_bytes_per_s', peer.rate_bytes_per_s,
                        f'is below the sum of topic allocations ({total:g} bytes/s)')
    engine = EngineConfig(
        robot_id=robot_id, epoch=epoch, datagram_bytes=base['datagram_bytes'],
        max_datagram_bytes=base['max_datagram_bytes'],
        window=base['window'], ack_every=base['ack_every'], ack_delay_s=base['ack_delay_s'],
        rto_initial_s=base['rto_initial_s'], rto_min_s=base['rto_min_s'],
        rto_max_s=base['rto_max_s'], dead_after_s=base['dead_after_s'],
        keepalive_s=base['keepalive_s'], unreachable_probe_s=base['unreachable_probe_s'],
        reassembly_timeout_s=base['reassembly_timeout_s'],
        max_partial_bytes=base['max_partial_bytes'],
        max_message_bytes=wire_limit,
        max_queued_bytes=base['max_queued_bytes'], link_burst_s=base['link_burst_s'],
        work_conserving=base['work_conserving'], allocations=allocations,
        priorities=priorities, time_sensitive=ts_shares,
        path_rate_control=base['path_rate_control'],
        path_rate=PathRateConfig(target_delay_s=base['path_target_delay_s'],
                                 ramp_s=base['path_ramp_s']))
    return BridgeConfig(
        robot_id=robot_id, bind_host=base['bind_host'], bind_port=base['bind_port'],
        announce_host=announce_host,
        announce_period_s=base['announce_period_s'],
        accept_announced_peers=base['accept_announced_peers'], key_file=base['key_file'],
        max_message_bytes=base['max_message_bytes'],
        previous_key_file=base['previous_key_file'],
        allow_unauthenticated=base['allow_unauthenticated'],
        datagram_security=base['datagram_security'], aead_cipher=base['aead_cipher'],
        max_deliveries=base['max_deliveries'], socket_buffer_bytes=base['socket_buffer_bytes'],
        default_rate_bytes_per_s=base['default_rate_bytes_per_s'],
        default_codec=codecs.parse(base['default_codec']),
        relay=base['relay'], status_period_s=base['status_period_s'],
        status_min_interval_s=base['status_min_interval_s'],
        warn_loss=base['warn_loss'], warn_retx_per_new=base['warn_retx_per_new'],
        peers=tuple(peers),
        routes=routes,
        topic_codecs=topic_codecs, engine=engine,
        time_sensitive=tuple(ts_topics),
        diagnostics_quiet_s=base['diagnostics.quiet_s'],
        diagnostics_stranded_after_s=base['diagnostics.stranded_after_s'])
