"""
The Data Reporter's parameters and the one frozen config built from them.

Topic parameters depend on `topic_names`, so the node declares `BASE_SPECS` first, then
`topic_specs(name)` for every listed topic, and hands all values to `build_config`.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
import re
from typing import Any, Mapping

from achord_common.data_classes import DataClass, qos_spec
from achord_common.health import HEALTH_SPECS
from achord_common.param_spec import ParameterError, ParamSpec
from achord_common.payload_codec import Codec, CODEC_NAMES, DEFAULT_MAX_MESSAGE_BYTES
from achord_common.team_key import KEY_SPECS
from achord_common.topic_names import (check_name_template, check_read_and_republished,
                                       check_topic_name, ROBOT_ID, TYPE_NAME)

#: A shared topic's name (`topic_names`, and the topic an Envelope or Ack names).
SHARED_TOPIC = re.compile(r'^[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*$')
RELIABLE_CLASSES = ('key', 'mission-critical')

BASE_SPECS = (
    ParamSpec('robot_id', '', 'Robot id of this robot, as peers and Envelopes name it'),
    ParamSpec('store_dir', '~/.ros/achord_data_reporter',
              "Directory of the crash-safe queue store ('' keeps queues in memory only)"),
    ParamSpec('max_unsaved_bytes', 16 * 1024 * 1024,
              'Most payload bytes held in memory while store commits fail (a full disk); '
              'local data beyond it is refused and counted, Envelopes are left unacknowledged',
              minimum=65536, maximum=1 << 40),
    *HEALTH_SPECS,
    ParamSpec('status_period_s', 1.0, 'Period of buffer_status and /diagnostics, in s',
              minimum=0.05, maximum=60.0),
    ParamSpec('commit_period_s', 0.01,
              'Store commit period, in s; data is sent and acked only once committed',
              minimum=0.001, maximum=1.0),
    ParamSpec('default_rate_bytes_per_s', 12.5e6,
              'Send rate assumed per peer until the transport reports one, in bytes/s',
              minimum=1.0),
    ParamSpec('pacing_window_s', 1.0,
              'Most the transport may hold for a peer, in seconds of its reported rate',
              minimum=0.01, maximum=10.0),
    ParamSpec('min_window_bytes', 65536, 'Smallest pacing window, in bytes', minimum=1024),
    ParamSpec('initial_rto_s', 1.0, 'Resend timeout before any ACK round trip is measured, s',
              minimum=0.01, maximum=60.0),
    ParamSpec('min_rto_s', 1.0, 'Lower bound of the adaptive resend timeout, s (RFC 6298: 1 s)',
              minimum=0.001, maximum=60.0),
    ParamSpec('max_rto_s', 30.0, 'Upper bound of the resend timeout and its backoff, s',
              minimum=0.01, maximum=3600.0),
    ParamSpec('max_in_flight', 4096, 'Most unacknowledged sent messages per queue',
              minimum=1, maximum=1_000_000),
    ParamSpec('reorder_window', 8192,
              'Sequence numbers accepted above the cumulative ACK point (others are rejected)',
              minimum=16, maximum=10_000_000),
    ParamSpec('ack_delay_s', 0.05, 'Longest an ACK waits to be batched, in s',
              minimum=0.0, maximum=5.0),
    ParamSpec('ack_every', 64, 'An ACK is sent at once after this many new messages',
              minimum=1, maximum=100_000),
    ParamSpec('max_ack_ranges', 64, 'Most selective ranges in one ACK', minimum=1,
              maximum=10_000),
    ParamSpec('replay_memory', 1024,
              'Local messages remembered per topic to drop transient-local replays',
              minimum=1, maximum=1_000_000),
    ParamSpec('rate_window_s', 5.0, 'Window of the measured delivery rate, in s',
              minimum=0.1, maximum=600.0),
    ParamSpec('max_message_bytes', DEFAULT_MAX_MESSAGE_BYTES,
              'Largest serialized message, in bytes: a local message above it is refused at '
              "intake (ERROR, counted), a received one above it is refused; the bridge's "
              'max_message_bytes must be at least this', minimum=1024, maximum=2**31),
    ParamSpec('republish_depth', 100,
              'History depth of every republisher (mission-critical ones too) and the most '
              'deliveries each has out unacknowledged by its local subscribers (local '
              'delivery runs at about this many per DDS acknowledgement round; a base '
              'receiving many messages/s wants more, e.g. 1000)',
              minimum=1, maximum=100_000),
    ParamSpec('max_local_waiting_bytes', 256 * 1024 * 1024,
              'Most received bytes held in RAM for the local subscribers (held for order, '
              'waiting to be published, out unacknowledged): beyond it new Envelopes are '
              'refused unacknowledged, so their sources keep them (backpressure, counted as '
              'refused_local_waiting); one message is always taken when none waits',
              minimum=65536, maximum=2**40),
    ParamSpec('accept_unconfigured', True,
              'Republish data of topics not listed here, under remote_topic_default'),
    ParamSpec('remote_topic_default', '{source}/{topic}',
              'Local republish name of received data ({source}, {topic} substituted)'),
    ParamSpec('topic_names', [], 'Shared topics this robot sends or receives'),
    *KEY_SPECS,
)


def topic_specs(name: str) -> tuple[ParamSpec, ...]:
    """Return the parameters of one shared topic."""
    p = f'topics.{name}.'
    return (
        ParamSpec(p + 'type', '', 'Full ROS type name, e.g. std_msgs/msg/String'),
        ParamSpec(p + 'data_class', 'key', 'Data class of the topic', choices=RELIABLE_CLASSES),
        ParamSpec(p + 'destinations', [], 'Robot ids this topic is sent to (empty: receive only)'),
        ParamSpec(p + 'local_topic', '', 'Local topic read for sending (default: the name)'),
        ParamSpec(p + 'remote_topic', '',
                  'Local topic received data is republished on ({source}, {topic} '
                  'substituted; default: remote_topic_default)'),
        ParamSpec(p + 'codec', 'bzip2', 'Payload codec', choices=CODEC_NAMES),
        ParamSpec(p + 'ordered', False,
                  'Mission-critical only, set on the receiver: deliver in sequence order and '
                  'acknowledge only what was delivered (the paper\'s first design; off: in any '
                  'order, as it arrives). Key data is always ordered'),
        ParamSpec(p + 'max_messages', 0, 'Most queued messages per destination (0: no bound)',
                  minimum=0),
        ParamSpec(p + 'max_bytes', 0, 'Most queued payload bytes per destination (0: no bound)',
                  minimum=0),
        ParamSpec(p + 'keep_newest', 0,
                  'Superseding: keep only the newest N queued messages (0: off; key only)',
                  minimum=0),
        ParamSpec(p + 'qos.reliability', '', "Local QoS override ('': the class's)",
                  choices=('', 'reliable', 'best_effort')),
        ParamSpec(p + 'qos.durability', '', "Local QoS override ('': the class's)",
                  choices=('', 'transient_local', 'volatile')),
        ParamSpec(p + 'qos.history', '', "Local QoS override ('': the class's)",
                  choices=('', 'keep_last', 'keep_all')),
        ParamSpec(p + 'qos.depth', 0, "Local QoS history depth override (0: the class's)",
                  minimum=0, maximum=1_000_000),
    )


@dataclass(frozen=True)
class TopicConfig:
    """One shared topic."""

    name: str
    type_name: str
    data_class: DataClass
    destinations: tuple[str, ...]
    local_topic: str
    remote_topic: str
    codec: Codec
    max_messages: int = 0
    max_bytes: int = 0
    keep_newest: int = 0
    #: Delivered in sequence order (always for key; the `ordered` option for mission-critical).
    ordered: bool = False
    #: Local QoS fields that replace the data class's (`QosSpec.with_overrides` keys).
    qos_overrides: tuple[tuple[str, Any], ...] = ()

    def republish_name(self, source: str) -> str:
        """Return the local topic data of this topic from `source` is republished on."""
        return self.remote_topic.format(source=source, topic=self.name)


@dataclass(frozen=True)
class ReporterConfig:
    """Everything the reporter core needs, validated."""

    robot_id: str
    store_path: str
    status_period_s: float
    commit_period_s: float
    default_rate_bytes_per_s: float
    pacing_window_s: float
    min_window_bytes: int
    initial_rto_s: float
    min_rto_s: float
    max_rto_s: float
    max_in_flight: int
    reorder_window: int
    ack_delay_s: float
    ack_every: int
    max_ack_ranges: int
    replay_memory: int
    rate_window_s: float
    accept_unconfigured: bool
    max_message_bytes: int
    republish_depth: int
    remote_topic_default: str
    topics: tuple[TopicConfig, ...] = ()
    key_file: str = ''
    previous_key_file: str = ''
    allow_unauthenticated: bool = False
    max_unsaved_bytes: int = 16 * 1024 * 1024
    max_local_waiting_bytes: int = 256 * 1024 * 1024
    diagnostics_quiet_s: float = 30.0
    diagnostics_stranded_after_s: float = 60.0

    def topic(self, name: str) -> TopicConfig | None:
        """Return the config of a shared topic, or None."""
        for topic in self.topics:
            if topic.name == name:
                return topic
        return None

    def republish_name(self, source: str, topic: str) -> str:
        """Return where data of `topic` from `source` is republished locally."""
        known = self.topic(topic)
        if known is not None:
            return known.republish_name(source)
        return self.remote_topic_default.format(source=source, topic=topic)


def _fail(name: str, value: Any, why: str) -> ParameterError:
    return ParameterError(f"parameter '{name}' = {value!r} {why}")


def store_path(store_dir: str, robot_id: str, node_name: str) -> str:
    """Return the store file of one node ('' when the store is in memory)."""
    if not store_dir:
        return ''
    base = os.path.expanduser(store_dir)
    return os.path.join(base, f'{robot_id}.{node_name}.sqlite3')


def build_config(values: Mapping[str, Any], *, node_name: str = 'data_reporter'
                 ) -> ReporterConfig:
    """Validate every declared value and build the config; raise ParameterError naming one."""
    base = {spec.name: spec.check(values.get(spec.name, spec.default)) for spec in BASE_SPECS}
    robot_id = base['robot_id']
    if not ROBOT_ID.match(robot_id):
        raise _fail('robot_id', robot_id, 'must be set to a robot id such as "spot1" '
                                          '(a letter, then letters, digits or _)')
    if not base['min_rto_s'] <= base['initial_rto_s'] <= base['max_rto_s']:
        raise ParameterError(
            f"parameters 'min_rto_s' <= 'initial_rto_s' <= 'max_rto_s' must hold, found "
            f"{base['min_rto_s']}, {base['initial_rto_s']}, {base['max_rto_s']}")
    if base['max_in_flight'] > base['reorder_window']:
        raise _fail('max_in_flight', base['max_in_flight'],
                    f"must not exceed reorder_window = {base['reorder_window']} (the peer "
                    'would reject what is in flight)')
    check_name_template('remote_topic_default', base['remote_topic_default'])
    topics = []
    names = base['topic_names']
    if len(set(names)) != len(names):
        raise _fail('topic_names', names, 'lists a topic twice')
    for name in names:
        topics.append(_topic_config(name, values, base))
    check_read_and_republished(topics, who='reporter')
    return ReporterConfig(
        robot_id=robot_id,
        store_path=store_path(base['store_dir'], robot_id, node_name),
        status_period_s=base['status_period_s'],
        commit_period_s=base['commit_period_s'],
        default_rate_bytes_per_s=base['default_rate_bytes_per_s'],
        pacing_window_s=base['pacing_window_s'],
        min_window_bytes=base['min_window_bytes'],
        initial_rto_s=base['initial_rto_s'],
        min_rto_s=base['min_rto_s'],
        max_rto_s=base['max_rto_s'],
        max_in_flight=base['max_in_flight'],
        reorder_window=base['reorder_window'],
        ack_delay_s=base['ack_delay_s'],
        ack_every=base['ack_every'],
        max_ack_ranges=base['max_ack_ranges'],
        replay_memory=base['replay_memory'],
        rate_window_s=base['rate_window_s'],
        accept_unconfigured=base['accept_unconfigured'],
        max_message_bytes=base['max_message_bytes'],
        republish_depth=base['republish_depth'],
        remote_topic_default=base['remote_topic_default'],
        topics=tuple(topics),
        key_file=base['key_file'],
        previous_key_file=base['previous_key_file'],
        allow_unauthenticated=base['allow_unauthenticated'],
        max_unsaved_bytes=base['max_unsaved_bytes'],
        max_local_waiting_bytes=base['max_local_waiting_bytes'],
        diagnostics_quiet_s=base['diagnostics.quiet_s'],
        diagnostics_stranded_after_s=base['diagnostics.stranded_after_s'],
    )


def _topic_config(name: str, values: Mapping[str, Any], base: Mapping[str, Any]
                  ) -> TopicConfig:
    if not SHARED_TOPIC.match(name):
        raise _fail('topic_names', name, 'is not a valid topic name (letters, digits, _ and /)')
    p = f'topics.{name}.'
    v = {spec.name[len(p):]: spec.check(values.get(spec.name, spec.default))
         for spec in topic_specs(name)}
    if not TYPE_NAME.match(v['type']):
        raise _fail(p + 'type', v['type'], 'must be a full type name such as '
                                           'std_msgs/msg/String')
    data_class = DataClass.parse(v['data_class'])
    for dest in v['destinations']:
        if not ROBOT_ID.match(dest):
            raise _fail(p + 'destinations', v['destinations'], f'has an invalid robot id {dest!r}')
        if dest == base['robot_id']:
            raise _fail(p + 'destinations', v['destinations'],
                        'names this robot itself (robot_id)')
    if len(set(v['destinations'])) != len(v['destinations']):
        raise _fail(p + 'destinations', v['destinations'], 'lists a robot twice')
    if data_class is DataClass.MISSION_CRITICAL:
        for bound in ('max_messages', 'max_bytes', 'keep_newest'):
            if v[bound]:
                raise _fail(p + bound, v[bound], 'is not allowed: mission-critical data is '
                                                 'never shed (set it to 0)')
    local_topic = v['local_topic'] or name
    check_topic_name(p + 'local_topic', local_topic)
    remote_topic = v['remote_topic'] or base['remote_topic_default']
    check_name_template(p + 'remote_topic', remote_topic)
    overrides = tuple((f, v[f'qos.{f}']) for f in ('reliability', 'durability', 'history', 'depth')
                      if v[f'qos.{f}'])
    try:
        qos_spec(data_class, dict(overrides))
    except ValueError as error:
        raise _fail(p + 'qos.depth', v['qos.depth'], f'does not make a valid QoS: {error}'
                    ) from None
    return TopicConfig(
        name=name, type_name=v['type'], data_class=data_class,
        destinations=tuple(v['destinations']), local_topic=local_topic,
        remote_topic=remote_topic, codec=Codec.parse(v['codec']),
        max_messages=v['max_messages'], max_bytes=v['max_bytes'], keep_newest=v['keep_newest'],
        ordered=data_class is DataClass.KEY or v['ordered'], qos_overrides=overrides)
