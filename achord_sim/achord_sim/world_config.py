"""The world node's parameters and the validated config built from them."""

from __future__ import annotations

from dataclasses import dataclass
import os
import pathlib
from typing import Any, Callable, Mapping

from achord_common.param_spec import ParameterError, ParamSpec
from achord_common.topic_names import ROBOT_ID
from achord_sim import world_events
from achord_sim.perception import DEFAULT_SENSING_RANGE_M
from achord_sim.radio_api import DEFAULT_REQUEST_TIMEOUT_S
from achord_sim.radio_channel import ChannelModel
from achord_sim.tunnel_world import (DEFAULT_FRONTIER_STEP_M, DEFAULT_NLOS_PENALTY_DB,
                                     load_world, TunnelWorld, WorldFileError)
from ament_index_python.packages import get_package_share_directory, PackageNotFoundError

DEFAULT_WORLD = 'compact'
WORLDS_DIR = pathlib.Path('config') / 'worlds'
# Ports when the deployment does not set them: bridges from 7400, mesh addresses from 7500,
# the base first, then the robots in list order (what the mission generator uses too).
BRIDGE_PORT_BASE, MESH_PORT_BASE = 7400, 7500

STATIC_PARAMS = [
    ParamSpec('world_file', DEFAULT_WORLD,
              'Tunnel world YAML: a path, or a name looked up in config/worlds of the '
              'workspace (compact, multi_branch)'),
    ParamSpec('robots', ['spot1'], 'Robot ids driving in the world'),
    ParamSpec('base_id', 'base', 'Mesh member id of the base station'),
    ParamSpec('update_period_s', 0.2, 'Seconds between world updates', minimum=0.01,
              maximum=10.0),
    ParamSpec('seed', 1, 'Seed of the channel loss draws', minimum=0),
    ParamSpec('channel.tx_power_dbm', 20.0, 'Transmit power of every radio, dBm',
              minimum=-30.0, maximum=40.0),
    ParamSpec('channel.noise_dbm', -90.0, 'Noise floor at every receiver, dBm',
              minimum=-130.0, maximum=-30.0),
    ParamSpec('channel.bandwidth_hz', 1e6, 'Channel bandwidth for Shannon capacity, Hz',
              minimum=1e3, maximum=1e9),
    ParamSpec('channel.mac_efficiency', 0.5, 'Fraction of capacity the MAC delivers',
              minimum=0.01, maximum=1.0),
    ParamSpec('channel.max_rate_bytes_per_s', 250_000.0, 'Rate cap of a link, bytes/s',
              minimum=1.0),
    ParamSpec('channel.loss_midpoint_db', 3.0, 'SNR at which half the frames are lost, dB',
              minimum=0.0, maximum=40.0),
    ParamSpec('channel.loss_width_db', 1.5, 'Width of the loss curve around its midpoint, dB',
              minimum=0.01, maximum=20.0),
    ParamSpec('nlos_penalty_db', DEFAULT_NLOS_PENALTY_DB,
              'Extra loss of a link whose straight line leaves the tunnels (rock), dB',
              minimum=0.0, maximum=300.0),
    ParamSpec('sensing_range_m', DEFAULT_SENSING_RANGE_M,
              'How far perception sees tunnel openings, m', minimum=0.1, maximum=1000.0),
    ParamSpec('frontier_step_m', DEFAULT_FRONTIER_STEP_M,
              'Largest spacing of the perception waypoints along a tunnel, m', minimum=0.5,
              maximum=1000.0),
    ParamSpec('saturation_snr_db', 20.0,
              'SNR above which links count as equally good for routing, dB', minimum=0.1,
              maximum=100.0),
    ParamSpec('robots_relay', True,
              'Whether robots forward datagrams for others (false: robots are mesh clients and '
              'only the base and dropped radios relay, as the comms model assumes with '
              'mesh.robots_relay false)'),
    ParamSpec('radio_api_port', 7600,
              'TCP port of the radio management API on 127.0.0.1 (0: no API)', minimum=0,
              maximum=65535),
    ParamSpec('radio_api_request_timeout_s', DEFAULT_REQUEST_TIMEOUT_S,
              'Seconds a radio API client may send nothing before it is disconnected',
              minimum=0.01, maximum=3600.0),
    ParamSpec('stats_path', '', "JSON file the mission's account is written to ('': none)"),
    ParamSpec('track_path', '',
              "JSON-lines file a row of positions, routes, links and base traffic is appended "
              "to every second ('': none)"),
    ParamSpec('events_path', '',
              "JSON-lines file every goal taken and radio placed or removed is appended to, "
              "with its world time, so a later run can replay them ('': none)"),
    ParamSpec('replay_events', '',
              "An earlier run's events_path file to replay: robots drive its goals at its "
              "times and radios fall where and when they fell, whatever the robots now "
              "decide; their own goals and radio announcements are counted, not followed "
              "('': the robots drive their own goals)"),
]


def member_params(member: str, index: int, *, robot: bool) -> list[ParamSpec]:
    """Return one mesh member's parameters (index: 0 for the base, k for the k-th robot)."""
    specs = [
        ParamSpec(f'mesh.{member}.mesh_port', MESH_PORT_BASE + index,
                  f"UDP port of {member}'s mesh address (its bridge's peers send there)",
                  minimum=1, maximum=65535),
        ParamSpec(f'mesh.{member}.bridge_port', BRIDGE_PORT_BASE + index,
                  f"UDP port {member}'s MM bridge listens on (the mesh delivers there)",
                  minimum=1, maximum=65535),
    ]
    if robot:
        specs += [
            ParamSpec(f'robots_cfg.{member}.speed_m_s', 2.0, 'Driving speed, m/s',
                      minimum=0.01, maximum=50.0),
            ParamSpec(f'robots_cfg.{member}.start_s', 0.0,
                      'Seconds after the world starts before the robot may set off',
                      minimum=0.0),
        ]
    return specs


@dataclass(frozen=True)
class MemberPorts:
    """Where one mesh member (base or robot) is reached."""

    mesh_port: int
    bridge_port: int


@dataclass(frozen=True)
class RobotConfig:
    """How one robot drives."""

    speed_m_s: float
    start_s: float


@dataclass(frozen=True)
class WorldConfig:
    """Everything the world node needs, validated."""

    world: TunnelWorld
    base_id: str
    robots: Mapping[str, RobotConfig]
    ports: Mapping[str, MemberPorts]
    channel: ChannelModel
    update_period_s: float
    seed: int
    sensing_range_m: float
    saturation_snr_db: float
    radio_api_port: int
    stats_path: str
    track_path: str = ''
    robots_relay: bool = True
    events_path: str = ''
    # What the world replays instead of following the robots (empty: it follows them).
    replay: tuple[world_events.WorldEvent, ...] = ()
    radio_api_request_timeout_s: float = DEFAULT_REQUEST_TIMEOUT_S


def installed_config_roots() -> list[pathlib.Path]:
    """Return share/achord_bringup, where the configs are installed, when it is found."""
    try:
        return [pathlib.Path(get_package_share_directory('achord_bringup'))]
    except (PackageNotFoundError, ValueError):
        return []


def resolve_world_file(value: str, *, search_from: list[pathlib.Path]) -> pathlib.Path:
    """
    Return the world file a `world_file` value names.

    A value with a path separator or a .yaml suffix is a path; a bare name (`compact`) is
    looked up in config/worlds of the first directory above any of search_from that has one,
    so the default works from the source tree and from the install tree alike (the make_config
    default adds share/achord_bringup, where the worlds are installed).
    """
    if os.sep in value or '/' in value or value.endswith(('.yaml', '.yml')):
        return pathlib.Path(value).expanduser()
    for start in search_from:
        for folder in [start, *start.parents]:
            candidate = folder / WORLDS_DIR / f'{value}.yaml'
            if candidate.is_file():
                return candidate
    raise ParameterError(
        f"parameter 'world_file' = {value!r}: no {WORLDS_DIR}/{value}.yaml above "
        f"{', '.join(str(p) for p in search_from)}; give a path")


def make_config(values: Mapping[str, Any],
                declare_more: Callable[[list[ParamSpec]], Mapping[str, Any]], *,
                search_from: list[pathlib.Path] | None = None) -> WorldConfig:
    """Build the config; declare_more declares the per-member parameters and returns them."""
    robots = list(values['robots'])
    base_id = values['base_id']
    if not robots:
        raise ParameterError("parameter 'robots' is empty: the world needs at least one robot")
    if len(set(robots)) != len(robots) or base_id in robots:
        raise ParameterError(f"parameter 'robots' = {robots} must be unique and not contain "
                             f"the base id '{base_id}'")
    for name in robots + [base_id]:
        # A member names its topics (`<r>/pose`), parameters (`mesh.<r>.mesh_port`) and its
        # bridge: the bridge's rule for ids makes all three valid.
        if not ROBOT_ID.match(name):
            raise ParameterError(f"parameter '{'base_id' if name == base_id else 'robots'}': "
                                 f'{name!r} must be a non-empty name (a letter, then letters, '
                                 'digits or _)')
    channel = ChannelModel(
        tx_power_dbm=values['channel.tx_power_dbm'], noise_dbm=values['channel.noise_dbm'],
        bandwidth_hz=values['channel.bandwidth_hz'],
        mac_efficiency=values['channel.mac_efficiency'],
        max_rate_bytes_per_s=values['channel.max_rate_bytes_per_s'],
        loss_midpoint_db=values['channel.loss_midpoint_db'],
        loss_width_db=values['channel.loss_width_db'])
    here = pathlib.Path(__file__).resolve().parent
    path = resolve_world_file(values['world_file'], search_from=search_from or [
        pathlib.Path.cwd(), here, *installed_config_roots()])
    try:
        world = load_world(path, frontier_step_m=values['frontier_step_m'],
                           nlos_penalty_db=values['nlos_penalty_db'], channel=channel)
    except WorldFileError as error:
        raise ParameterError(f"parameter 'world_file': {error}") from None
    ports: dict[str, MemberPorts] = {}
    robot_cfg: dict[str, RobotConfig] = {}
    used: dict[int, str] = {}
    if values['radio_api_port']:
        used[values['radio_api_port']] = 'radio_api_port'
    for index, member in enumerate([base_id] + robots):
        more = declare_more(member_params(member, index, robot=member != base_id))
        for kind in ('mesh_port', 'bridge_port'):
            name = f'mesh.{member}.{kind}'
            if more[name] in used:
                raise ParameterError(
                    f"parameter '{name}' = {more[name]} is already used by '{used[more[name]]}'")
            used[more[name]] = name
        ports[member] = MemberPorts(more[f'mesh.{member}.mesh_port'],
                                    more[f'mesh.{member}.bridge_port'])
        if member != base_id:
            robot_cfg[member] = RobotConfig(more[f'robots_cfg.{member}.speed_m_s'],
                                            more[f'robots_cfg.{member}.start_s'])
    return WorldConfig(world, base_id, robot_cfg, ports, channel, values['update_period_s'],
                       values['seed'], values['sensing_range_m'], values['saturation_snr_db'],
                       values['radio_api_port'], values['stats_path'], values['track_path'],
                       values['robots_relay'], values['events_path'],
                       _replay(values['replay_events'], robots),
                       values['radio_api_request_timeout_s'])


def _replay(path: str, robots: list[str]) -> tuple[world_events.WorldEvent, ...]:
    if not path:
        return ()
    try:
        events = world_events.load(path)
    except world_events.WorldEventsError as error:
        raise ParameterError(f"parameter 'replay_events': {error}") from None
    strangers = sorted(world_events.Replay(events).robots() - set(robots))
    if strangers:
        raise ParameterError(f"parameter 'replay_events' = {path!r}: it drives {strangers}, "
                             f"not in 'robots' {robots}")
    return tuple(events)
