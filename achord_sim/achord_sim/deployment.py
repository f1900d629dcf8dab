"""
The deployment of a simulated mission for N robots, generated from one template.

A team's parameter file repeats the same blocks for every robot with other ids, ports and
peers; written by hand for 8 robots it is 600 lines that drift apart. The template
(`config/mission.yaml`) says once what every robot and the base run with; this module expands
it into the full `node_name: ros__parameters:` file for the robots asked for, adding the wiring
that follows from the team: ids, ports, peers, shared topics and their destinations, stores,
the mesh key, the radio API URL and the world's endpoints. Pure: no rclpy, no processes.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import pathlib
from typing import Any, Mapping, Sequence

from achord_common.data_classes import DataClass
from achord_common.team_key import write_new_key
from achord_common.topic_names import TYPE_NAME
from achord_sim import run_log
import yaml

MAX_ROBOTS = 8
HOST = '127.0.0.1'
TEAM = 'team'
"""A shared topic whose `to` is `team` goes to the base and every other robot."""
TIME_SENSITIVE = 'time-sensitive'
"""The data class the MM bridge carries itself (latest value wins); the reporter never sees it."""


class DeploymentError(ValueError):
    """The template or the team asked for cannot make a deployment (says which entry)."""


# What `mission:` of a template may set, and the type of each value.
MISSION_KEYS: dict[str, type] = {
    'robots': int, 'robot_prefix': str, 'base_id': str, 'world': str, 'worlds_dir': str,
    'seed': int, 'port_base': int, 'timeout_s': float, 'executor': str,
    'start_stagger_s': float, 'speed_m_s': float, 'republish_depth': int,
    'budget_to_base_bytes_per_s': float, 'budget_to_teammate_bytes_per_s': float,
    'shared_topics': dict}
_KINDS = {int: 'an integer', float: 'a number', str: 'a string', dict: 'a mapping'}
DATA_CLASSES = tuple(c.label for c in DataClass)


@dataclass(frozen=True)
class SharedTopic:
    """One topic that crosses the radio: reporter and bridge, or (time-sensitive) the bridge."""

    name: str
    type_name: str
    data_class: str
    rate_bytes_per_s: float
    # 'base' (robots send to the base) or TEAM (everybody sends to everybody).
    to: str
    local_topic: str = ''
    remote_topic: str = ''
    # Mission-critical only: delivered in order (the receiver's Data Reporter is told).
    ordered: bool = False
    # Time-sensitive only: a sample older than this is dropped, in s.
    lifespan_s: float = 0.5

    @property
    def time_sensitive(self) -> bool:
        """Return whether the MM bridge carries it alone (the Data Reporter never sees it)."""
        return self.data_class == TIME_SENSITIVE


@dataclass(frozen=True)
class Layout:
    """Who is in the mission and on which ports everything listens."""

    base: str
    robots: tuple[str, ...]
    port_base: int

    def members(self) -> tuple[str, ...]:
        """Return the base, then the robots: the members with an MM bridge."""
        return (self.base,) + self.robots

    def bridge_port(self, member: str) -> int:
        """Return the UDP port a member's MM bridge binds."""
        return self.port_base + self.members().index(member)

    def mesh_port(self, member: str) -> int:
        """Return the member's address on the simulated mesh (what its peers send to)."""
        return self.port_base + 100 + self.members().index(member)

    @property
    def radio_api_port(self) -> int:
        """Return the port of the simulated radios' management API."""
        return self.port_base + 200


def robot_ids(count: int, prefix: str = 'spot') -> tuple[str, ...]:
    """Return `count` robot ids: spot1, spot2, ..."""
    if not 1 <= count <= MAX_ROBOTS:
        raise DeploymentError(f'robots = {count} is out of range 1..{MAX_ROBOTS}')
    return tuple(f'{prefix}{i}' for i in range(1, count + 1))


def load_template(path: pathlib.Path) -> dict[str, Any]:
    """Read a mission template; raise DeploymentError naming the file when it is unusable."""
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as error:
        raise DeploymentError(f'mission template {path}: {error.strerror}') from None
    except yaml.YAMLError as error:
        raise DeploymentError(f'mission template {path} is not valid YAML: {error}') from None
    if not isinstance(doc, dict):
        raise DeploymentError(f'mission template {path} must be a mapping')
    for section in ('mission', 'robot', 'base', 'world'):
        if not isinstance(doc.get(section), dict):
            raise DeploymentError(f"mission template {path} has no '{section}:' mapping")
    _check_template(doc, f'mission template {path}')
    return doc


def _check_template(doc: dict[str, Any], where: str) -> None:
    """
    Refuse an unknown or mistyped `mission:` entry, or a node block that is not a mapping.

    An empty node block (`explorer:`) becomes {}, the node with its defaults.

    The error names the entry: a value the generator cannot read must not become a traceback.
    """
    for key, value in doc['mission'].items():
        kind = MISSION_KEYS.get(key)
        if kind is None:
            raise DeploymentError(f"{where}: unknown key 'mission.{key}' (known: "
                                  f"{', '.join(sorted(MISSION_KEYS))})")
        if kind is float:
            ok = (isinstance(value, (int, float)) and not isinstance(value, bool)
                  and math.isfinite(value))
        else:
            ok = isinstance(value, kind) and not isinstance(value, bool)
        if not ok:
            raise DeploymentError(f"{where}: 'mission.{key}' = {value!r} must be "
                                  f'{_KINDS[kind]}')
    for role in ('robot', 'base'):
        for node, params in doc[role].items():
            if params is None:  # `node:` with nothing after it: the node with its defaults
                doc[role][node] = params = {}
            if not isinstance(params, dict):
                raise DeploymentError(f"{where}: '{role}.{node}' must be a mapping of "
                                      f'parameters, got {params!r}')


def shared_topics(mission: Mapping[str, Any]) -> tuple[SharedTopic, ...]:
    """Read `mission.shared_topics` of a template."""
    entries = mission.get('shared_topics')
    if not isinstance(entries, dict) or not entries:
        raise DeploymentError("template 'mission.shared_topics' must map topic names to entries")
    topics = []
    for name, entry in entries.items():
        where = f"template 'mission.shared_topics.{name}'"
        if not isinstance(entry, dict):
            raise DeploymentError(f'{where} must be a mapping')
        try:
            topic = SharedTopic(name=str(name), type_name=str(entry['type']),
                                data_class=str(entry['data_class']),
                                rate_bytes_per_s=float(entry.get('rate_bytes_per_s', 0.0)),
                                to=str(entry.get('to', 'base')),
                                local_topic=str(entry.get('local_topic', '')),
                                remote_topic=str(entry.get('remote_topic', '')),
                                ordered=bool(entry.get('ordered', False)),
                                lifespan_s=float(entry.get('lifespan_s', 0.5)))
        except KeyError as missing:
            raise DeploymentError(f'{where} needs {missing}') from None
        except (TypeError, ValueError) as error:
            raise DeploymentError(f'{where}: {error}') from None
        if not isinstance(entry['type'], str) or not TYPE_NAME.match(topic.type_name):
            raise DeploymentError(f'{where}.type = {entry["type"]!r} must be a full ROS type '
                                  'name such as std_msgs/msg/String')
        if topic.data_class not in DATA_CLASSES:
            raise DeploymentError(f'{where}.data_class = {entry["data_class"]!r} must be one '
                                  f"of {', '.join(DATA_CLASSES)}")
        if topic.ordered and topic.data_class != 'mission-critical':
            raise DeploymentError(f'{where}.ordered is for mission-critical topics (key data '
                                  'is always ordered)')
        if 'lifespan_s' in entry and not topic.time_sensitive:
            raise DeploymentError(f'{where}.lifespan_s is for time-sensitive topics')
        if topic.to not in ('base', TEAM):
            raise DeploymentError(f"{where}.to = {topic.to!r} must be 'base' or '{TEAM}'")
        if not (math.isfinite(topic.rate_bytes_per_s) and topic.rate_bytes_per_s >= 0):
            raise DeploymentError(f'{where}.rate_bytes_per_s must be a number >= 0')
        topics.append(topic)
    return tuple(topics)


def fresh_key(run_dir: pathlib.Path) -> pathlib.Path:
    """
    Write a new random team key for this run (`run_dir/team.key`, mode 0600); return it.

    Every bridge and reporter of the generated deployment reads it; a key left by an earlier
    run in the same directory is replaced, so no two runs share a key.
    """
    path = run_dir / 'team.key'
    path.unlink(missing_ok=True)
    return pathlib.Path(write_new_key(path))


def expand(template: Mapping[str, Any], layout: Layout, *, run_dir: pathlib.Path,
           key_file: pathlib.Path, world_file: pathlib.Path,
           base_position: Sequence[float], replay_events: pathlib.Path | None = None
           ) -> dict[str, dict[str, Any]]:
    """
    Return the whole deployment: `/<ns>/<node>` -> {'ros__parameters': {...}}.

    replay_events: an earlier run's world_events.jsonl for the world to replay (the same
    tracks and radio drops), or None for a team that drives itself.
    """
    mission = template['mission']
    topics = shared_topics(mission)
    budgets = {'base': float(mission.get('budget_to_base_bytes_per_s', 250_000.0)),
               TEAM: float(mission.get('budget_to_teammate_bytes_per_s', 50_000.0))}
    doc: dict[str, dict[str, Any]] = {}
    members = layout.members()
    for member in members:
        role = 'base' if member == layout.base else 'robot'
        subs = {'robot': member, 'base': layout.base, 'run_dir': str(run_dir)}
        for node, params in template[role].items():
            block = {key: _substitute(value, subs) for key, value in (params or {}).items()}
            if 'robot_id' in _ROBOT_ID_NODES.get(node, ()):
                block.setdefault('robot_id', member)
            doc[f'/{member}/{node}'] = {'ros__parameters': block}
        _add(doc, member, 'mm_bridge', _bridge(layout, member, topics, budgets, key_file))
        _add(doc, member, 'data_reporter', _reporter(
            layout, member, topics, run_dir, int(mission.get('republish_depth', 1000)),
            key_file))
    x, y = float(base_position[0]), float(base_position[1])
    for member in members:
        _add(doc, member, 'irm_server', {'base.id': layout.base,
                                         'base.position_m': [x, y, 0.0]})
    for index, robot in enumerate(layout.robots):
        _add(doc, robot, 'comms_model', {
            'base.id': layout.base, 'base.position_m': [x, y, 0.0],
            'pose_robots': [robot], 'pose_topic': 'pose',
            'link_source.kind': 'radio_api', 'link_source.node_id': robot,
            'link_source.url': f'http://{HOST}:{layout.radio_api_port}/{robot}'})
        _add(doc, robot, 'ncds_driver', {'sim.seed': int(mission.get('seed', 1)) + index,
                                         'base_x_m': x, 'base_y_m': y})
        _add(doc, robot, 'return_to_comms', {'backlog_destinations': [layout.base]})
        _add(doc, robot, 'explorer', {'base_position': [x, y]})
        _add(doc, robot, 'traffic_generator',
             {'log_path': str(run_dir / f'traffic_{robot}.json')})
    traffic = template['robot'].get('traffic_generator') or {}
    _add(doc, layout.base, 'mission_monitor', {
        'robots': list(layout.robots), 'report_path': str(run_dir / 'deliveries.json'),
        'log_path': str(run_dir / 'deliveries.jsonl'),
        **{k: traffic[k] for k in ('artifact_count', 'telemetry_count') if k in traffic}})
    _add(doc, layout.base, 'mission_recorder', {
        'robots': list(layout.robots), 'mcap_path': str(run_dir / 'mission.mcap'),
        'log_path': str(run_dir / 'robots.jsonl'),
        'received_topics': [t.name for t in topics
                            if t.to == 'base' and not t.time_sensitive]})
    doc['/world'] = {'ros__parameters': _world(template['world'], layout, mission,
                                               run_dir=run_dir, world_file=world_file)}
    if replay_events is not None:
        doc['/world']['ros__parameters']['replay_events'] = str(replay_events)
    return doc


# Nodes that take the member's id as `robot_id` (the others know it from their namespace).
_ROBOT_ID_NODES: dict[str, tuple[str, ...]] = {
    node: ('robot_id',) for node in (
        'mm_bridge', 'data_reporter', 'comms_model', 'irm_server', 'ncds_driver',
        'return_to_comms', 'goal_arbiter', 'explorer', 'traffic_generator')}


def _add(doc: dict[str, dict[str, Any]], member: str, node: str, params: dict[str, Any]) -> None:
    block = doc.setdefault(f'/{member}/{node}', {'ros__parameters': {}})['ros__parameters']
    block.update(params)


def _substitute(value: Any, subs: Mapping[str, str]) -> Any:
    if isinstance(value, str):
        for name, text in subs.items():
            value = value.replace('${' + name + '}', text)
        return value
    if isinstance(value, list):
        return [_substitute(v, subs) for v in value]
    return value


def _bridge(layout: Layout, member: str, topics: Sequence[SharedTopic],
            budgets: Mapping[str, float], key_file: pathlib.Path) -> dict[str, Any]:
    is_base = member == layout.base
    # The base talks to every robot; a robot to the base and, for team topics, its teammates.
    talks_to_team = any(t.to == TEAM for t in topics)
    peers = [m for m in layout.members() if m != member
             and (is_base or m == layout.base or talks_to_team)]
    params: dict[str, Any] = {
        'bind_host': HOST, 'bind_port': layout.bridge_port(member),
        'announce_period_s': 0.0, 'accept_announced_peers': False,
        'key_file': str(key_file), 'peer_ids': peers,
        'topic_names': [t.name for t in topics],
    }
    for peer in peers:
        budget = budgets['base'] if layout.base in (peer, member) else budgets[TEAM]
        params[f'peers.{peer}.host'] = HOST
        params[f'peers.{peer}.port'] = layout.mesh_port(peer)
        params[f'peers.{peer}.rate_bytes_per_s'] = budget
    for topic in topics:
        p = f'topics.{topic.name}.'
        params[p + 'data_class'] = topic.data_class
        params[p + 'rate_bytes_per_s'] = topic.rate_bytes_per_s
        if topic.time_sensitive:
            # The bridge reads it and sends it; the receiver republishes {source}/{topic}.
            params.update({p + 'type': topic.type_name, p + 'lifespan_s': topic.lifespan_s,
                           p + 'destinations': _destinations(layout, member, topic)})
            if topic.local_topic:
                params[p + 'local_topic'] = topic.local_topic
            if topic.remote_topic:
                params[p + 'remote_topic'] = topic.remote_topic
    return params


def _destinations(layout: Layout, member: str, topic: SharedTopic) -> list[str]:
    """Return where a member sends a shared topic: the base's topics only come from robots."""
    if topic.to == 'base':
        return [] if member == layout.base else [layout.base]
    return [m for m in layout.members() if m != member]


def _reporter(layout: Layout, member: str, topics: Sequence[SharedTopic],
              run_dir: pathlib.Path, republish_depth: int, key_file: pathlib.Path
              ) -> dict[str, Any]:
    is_base = member == layout.base
    params: dict[str, Any] = {'store_dir': str(run_dir / 'store' / member),
                              'key_file': str(key_file)}
    names = []
    for topic in topics:
        if topic.time_sensitive:
            continue  # the MM bridge's alone
        if topic.to == 'base' and is_base:
            # Received only. Key data held behind a gap is released in one burst: the
            # republisher's history must hold it all, or a local reader loses data that
            # was already acknowledged end to end.
            names.append(topic.name)
            p = f'topics.{topic.name}.'
            params.update({p + 'type': topic.type_name, p + 'data_class': topic.data_class,
                           p + 'destinations': [], p + 'remote_topic': '{source}/{topic}',
                           p + 'qos.depth': republish_depth})
            if topic.ordered:
                params[p + 'ordered'] = True
            continue
        names.append(topic.name)
        p = f'topics.{topic.name}.'
        params.update({p + 'type': topic.type_name, p + 'data_class': topic.data_class,
                       p + 'destinations': _destinations(layout, member, topic)})
        if topic.ordered:
            params[p + 'ordered'] = True
        if topic.local_topic:
            params[p + 'local_topic'] = topic.local_topic
        if topic.remote_topic:
            params[p + 'remote_topic'] = topic.remote_topic
    params['topic_names'] = names
    if is_base:
        params.update({'accept_unconfigured': True, 'remote_topic_default': '{source}/{topic}'})
    return params


def _world(block: Mapping[str, Any], layout: Layout, mission: Mapping[str, Any], *,
           run_dir: pathlib.Path, world_file: pathlib.Path) -> dict[str, Any]:
    params = dict(block)
    params.update({
        'world_file': str(world_file), 'robots': list(layout.robots), 'base_id': layout.base,
        'seed': int(mission.get('seed', 1)), 'radio_api_port': layout.radio_api_port,
        'stats_path': str(run_dir / 'world_stats.json'),
        'track_path': str(run_dir / 'world_track.jsonl'),
        'events_path': str(run_dir / run_log.WORLD_EVENTS)})
    stagger = float(mission.get('start_stagger_s', 2.0))
    speed = float(mission.get('speed_m_s', 2.0))
    for index, robot in enumerate(layout.robots):
        params[f'robots_cfg.{robot}.start_s'] = stagger * index
        params[f'robots_cfg.{robot}.speed_m_s'] = speed
    for member in layout.members():
        params[f'mesh.{member}.mesh_port'] = layout.mesh_port(member)
        params[f'mesh.{member}.bridge_port'] = layout.bridge_port(member)
    return params


def dump(doc: Mapping[str, Any]) -> str:
    """Return the deployment as YAML text, with a header saying where it came from."""
    header = ('# Generated by `achord_sim mission` from the mission template: every robot\'s\n'
              '# blocks, ports and peers follow from the team. Edit the template, not this.\n')
    return header + yaml.safe_dump(dict(doc), sort_keys=False, default_flow_style=None,
                                   width=100)
