"""Parameters of the comms_model and irm_server nodes, and their frozen, validated configs."""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping

from achord_common.param_spec import ParameterError, ParamSpec

from achord_comms_model.comms_class import CommsThresholds
from achord_comms_model.connectivity_map import MapScaling
from achord_comms_model.errors import CommsModelError
from achord_comms_model.irm import IrmConfig
from achord_comms_model.irm_recorder import RecorderConfig
from achord_comms_model.mesh import MeshConfig
from achord_comms_model.propagation import PathLossModel

LINK_SOURCE_KINDS = ('none', 'simulated', 'radio_api')

_MODEL_SPECS = (
    ParamSpec('model.reference_loss_db', 34.0, 'Path loss PL(d0) at the reference distance, dB',
              minimum=0.0, maximum=200.0),
    ParamSpec('model.exponent', 3.83, 'Path-loss exponent eta', minimum=0.5, maximum=10.0),
    ParamSpec('model.reference_distance_m', 1.0, 'Reference distance d0, m', minimum=0.01,
              maximum=1000.0),
    ParamSpec('radio.tx_power_dbm', 20.0, 'Default transmit power of mesh radios, dBm',
              minimum=-30.0, maximum=50.0),
    ParamSpec('radio.noise_dbm', -90.0, 'Default receiver noise floor, dBm', minimum=-140.0,
              maximum=0.0),
    ParamSpec('comms.strong_snr_db', 20.0, 'SNR at or above which comms are strong (T_C), dB',
              minimum=-50.0, maximum=100.0),
    ParamSpec('comms.weak_snr_db', 0.0, 'SNR at or above which comms are weak (else none), dB',
              minimum=-50.0, maximum=100.0),
)

COMMS_MODEL_SPECS: tuple[ParamSpec, ...] = _MODEL_SPECS + (
    ParamSpec('robot_id', 'base', 'Mesh id of the robot (or base) this node runs on'),
    ParamSpec('base.id', 'base', 'Mesh id of the base station'),
    ParamSpec('base.position_m', [0.0, 0.0, 0.0],
              'Base antenna position [x, y, z] in the map frame, m (mesh/nodes may move it)'),
    ParamSpec('pose_robots', [],
              'Robot ids whose pose (geometry_msgs/PoseStamped) feeds the mesh too'),
    ParamSpec('pose_topic', '{id}/pose',
              "Pose topic of each pose_robots entry ({id} substituted; '/{id}/pose' reads "
              'absolute topics from any namespace)'),
    ParamSpec('mesh.fresh_for_s', 5.0, 'A measured link SNR older than this is not used, s',
              minimum=0.0, maximum=3600.0),
    ParamSpec('mesh.robots_relay', True, 'Whether routes may pass through other robots'),
    ParamSpec('publish_period_s', 1.0, 'Period of bottleneck_snr and diagnostics, s',
              minimum=0.01, maximum=60.0),
    ParamSpec('map.enabled', True, 'Publish the connectivity map (recomputed on radio changes)'),
    ParamSpec('map.frame_id', 'map', 'Frame of the connectivity map'),
    ParamSpec('map.resolution_m', 1.0, 'Cell size of the connectivity map, m', minimum=0.05,
              maximum=100.0),
    ParamSpec('map.margin_m', 100.0, 'Map extent beyond the outermost radio, m', minimum=0.0,
              maximum=10_000.0),
    ParamSpec('map.z_m', 0.0, 'Antenna height the map is evaluated at, m', minimum=-1e4,
              maximum=1e4),
    ParamSpec('map.max_cells', 4_000_000, 'Largest map, in cells', minimum=1,
              maximum=100_000_000),
    ParamSpec('map.full_scale_snr_db', 40.0, 'SNR shown as occupancy 100 (0 is <= 0 dB), dB',
              minimum=1.0, maximum=200.0),
    ParamSpec('map.png_path', '', 'Write the map as PNG here on each recompute (empty: no)'),
    ParamSpec('link_source.kind', 'none', 'Where measured link SNRs come from, besides '
              'link_status', choices=LINK_SOURCE_KINDS),
    ParamSpec('link_source.period_s', 1.0, 'Poll period of the link source, s', minimum=0.05,
              maximum=600.0),
    ParamSpec('link_source.node_id', '', 'Mesh id whose links the source measures '
              '(empty: robot_id)'),
    ParamSpec('link_source.shadowing_std_db', 4.0, 'Simulated shadowing standard deviation, dB',
              minimum=0.0, maximum=30.0),
    ParamSpec('link_source.seed', 0, 'Seed of the simulated shadowing', minimum=0,
              maximum=2**31 - 1),
    ParamSpec('link_source.url', '', 'Radio management URL returning the neighbour JSON'),
    ParamSpec('link_source.timeout_s', 1.0, 'HTTP timeout of one poll, s', minimum=0.05,
              maximum=60.0),
    ParamSpec('link_source.stale_after_s', 5.0,
              'Neighbours (and the source) not heard for this long are stale, s',
              minimum=0.1, maximum=3600.0),
    ParamSpec('link_source.neighbour_ids', [],
              "Radio neighbour id to mesh id, as 'radio_id=mesh_id' entries"),
)

IRM_SERVER_SPECS: tuple[ParamSpec, ...] = _MODEL_SPECS[5:] + (
    ParamSpec('robot_id', 'base', 'Robot id written as origin of this IRM\'s records'),
    ParamSpec('frame_id', 'map', 'Frame of IRM positions and markers'),
    ParamSpec('max_future_skew_s', 5.0, 'Records stamped further ahead than this are refused, s',
              minimum=0.0, maximum=86_400.0),
    ParamSpec('attach_neighbours', 1, 'IRM nodes a free query position joins', minimum=1,
              maximum=50),
    ParamSpec('attach_radius_m', 15.0, 'Radius for joining more than the nearest node, m',
              minimum=0.0, maximum=10_000.0),
    ParamSpec('base_is_strong', True, 'The base counts as a strong checkpoint in queries'),
    ParamSpec('delta_period_s', 1.0, 'Period at which local changes go out on irm/delta, s',
              minimum=0.01, maximum=600.0),
    ParamSpec('delta_max_records', 2000,
              'Most records per irm/delta message (a big graph goes out in several, so no '
              'receiver blocks long on one)', minimum=1, maximum=1_000_000),
    ParamSpec('relay_merged', True,
              'Also publish records merged from others (multi-hop; each echo stops after one '
              'round because merging known records changes nothing)'),
    ParamSpec('markers_period_s', 2.0, 'Period of irm/markers when the graph changed, s',
              minimum=0.05, maximum=600.0),
    ParamSpec('radios_as_nodes', True,
              "Write each radio seen on mesh/nodes as a dropped_radio IRM node 'radio:<id>'"),
    ParamSpec('refresh.enabled', True,
              'Ask comms/predict_snr for checkpoint SNRs when a radio appears on mesh/nodes'),
    ParamSpec('refresh.tolerance_db', 0.5, 'Smallest SNR change that rewrites a checkpoint, dB',
              minimum=0.0, maximum=100.0),
    ParamSpec('refresh.keep_better', True, 'Keep a recorded checkpoint SNR above the prediction'),
    ParamSpec('announce_teammate_radios', True,
              'Publish on mesh/nodes each dropped radio merged from another robot, so this '
              "robot's comms model counts teammates' relays"),
    ParamSpec('base.id', 'base', 'IRM node id of the base station'),
    ParamSpec('base.position_m', [0.0, 0.0, 0.0],
              "Where the base is, [x, y, z] in m: written as the IRM's BASE node at start, so "
              'paths to the base exist before any teammate is heard ([] = learn it by merge)'),
    ParamSpec('recorder.enabled', False,
              'Record breadcrumbs, checkpoints, frontiers and drop claims from pose, '
              'comms/bottleneck_snr, perception/topology and ncds/drop_claims (robots: true)'),
    ParamSpec('recorder.breadcrumb_spacing_m', 5.0, 'Travel between breadcrumbs, m',
              minimum=0.5, maximum=1000.0),
    ParamSpec('recorder.checkpoint_spacing_m', 15.0,
              'Travel between comms checkpoints while the bottleneck SNR is strong, m',
              minimum=0.5, maximum=10_000.0),
    ParamSpec('recorder.visit_radius_m', 3.0,
              'A frontier this close to the robot (or a breadcrumb) counts as visited, and a '
              'junction checkpoint this close as the same junction, m', minimum=0.1,
              maximum=100.0),
    ParamSpec('recorder.join_radius_m', 10.0,
              "The first breadcrumb of a run joins the nearest base, breadcrumb or checkpoint "
              'this close (0: never), m', minimum=0.0, maximum=1000.0),
    ParamSpec('recorder.base_heard_within_s', 1.0,
              'The bottleneck SNR counts (checkpoints, crumbs) only while the bridge heard the '
              'base this recently (link_status last_heard_age_s; the bridge probes a quiet '
              'peer every keepalive_s): the comms model predicts unmeasured hops from '
              'distance alone, and past a corner that says strong where nothing passes, s',
              minimum=0.05, maximum=60.0),
    ParamSpec('recorder.checkpoint_confirm_s', 1.0,
              'A strong checkpoint is written once the bridge heard the base this long after '
              'the robot stood there (a link that dies on the way out is seen seconds late), s',
              minimum=0.05, maximum=60.0),
    ParamSpec('recorder.fresh_for_s', 5.0,
              'A bottleneck SNR or topology older than this is unknown to the recorder, s',
              minimum=0.1, maximum=3600.0),
)


@dataclass(frozen=True)
class LinkSourceConfig:
    """Which link source to run and how."""

    kind: str
    period_s: float
    node_id: str
    shadowing_std_db: float
    seed: int
    url: str
    timeout_s: float
    stale_after_s: float
    neighbour_ids: Mapping[str, str]


@dataclass(frozen=True)
class MapConfig:
    """Connectivity map output."""

    enabled: bool
    frame_id: str
    resolution_m: float
    margin_m: float
    z_m: float
    max_cells: int
    scaling: MapScaling
    png_path: str


@dataclass(frozen=True)
class CommsModelConfig:
    """Everything the comms_model node needs, validated."""

    robot_id: str
    base_id: str
    base_position: tuple[float, float, float]
    pose_robots: tuple[str, ...]
    pose_topic: str
    mesh: MeshConfig
    thresholds: CommsThresholds
    publish_period_s: float
    map: MapConfig
    link_source: LinkSourceConfig


@dataclass(frozen=True)
class IrmServerConfig:
    """Everything the irm_server node needs, validated."""

    robot_id: str
    frame_id: str
    irm: IrmConfig
    delta_period_s: float
    delta_max_records: int
    relay_merged: bool
    markers_period_s: float
    radios_as_nodes: bool
    refresh_enabled: bool
    refresh_tolerance_db: float
    refresh_keep_better: bool
    announce_teammate_radios: bool
    recorder_enabled: bool
    recorder: RecorderConfig
    base_id: str = 'base'
    # None: the base node is learnt from a merge.
    base_position: tuple[float, float, float] | None = None


def comms_model_config(values: Mapping[str, Any]) -> CommsModelConfig:
    """Build the comms_model config from declared values; raise ParameterError naming the cause."""
    v = dict(values)
    thresholds = _thresholds(v)
    _non_empty(v, 'robot_id')
    _non_empty(v, 'base.id')
    _non_empty(v, 'map.frame_id')
    base = v['base.position_m']
    if len(base) != 3 or not all(math.isfinite(c) for c in base):
        raise ParameterError(
            f"parameter 'base.position_m' = {base!r} must be three finite numbers [x, y, z]")
    try:
        model = PathLossModel(v['model.reference_loss_db'], v['model.exponent'],
                              v['model.reference_distance_m'])
        mesh = MeshConfig(model, v['mesh.fresh_for_s'], v['mesh.robots_relay'],
                          v['radio.tx_power_dbm'], v['radio.noise_dbm'])
        scaling = MapScaling(v['map.full_scale_snr_db'])
    except CommsModelError as error:
        raise ParameterError(f'model parameters: {error}') from None
    robots = [r.strip() for r in v['pose_robots']]
    if any(not r for r in robots) or len(set(robots)) != len(robots):
        raise ParameterError(
            f"parameter 'pose_robots' = {list(v['pose_robots'])!r} must list distinct, "
            'non-empty robot ids')
    if '{id}' not in v['pose_topic'] and len(v['pose_robots']) > 1:
        raise ParameterError(
            f"parameter 'pose_topic' = {v['pose_topic']!r} must contain '{{id}}' when "
            'pose_robots lists several robots')
    kind = v['link_source.kind']
    if kind == 'radio_api' and not v['link_source.url'].startswith(('http://', 'https://')):
        raise ParameterError(
            f"parameter 'link_source.url' = {v['link_source.url']!r} must be an http:// or "
            "https:// URL when link_source.kind is 'radio_api'")
    neighbour_ids = {}
    for entry in v['link_source.neighbour_ids']:
        radio_id, sep, mesh_id = entry.partition('=')
        if not sep or not radio_id or not mesh_id:
            raise ParameterError(
                f"parameter 'link_source.neighbour_ids' entry {entry!r} must look like "
                "'radio_id=mesh_id'")
        if radio_id in neighbour_ids:
            raise ParameterError(
                f"parameter 'link_source.neighbour_ids' maps radio id {radio_id!r} twice "
                f'({neighbour_ids[radio_id]!r} and {mesh_id!r})')
        neighbour_ids[radio_id] = mesh_id
    return CommsModelConfig(
        robot_id=v['robot_id'],
        base_id=v['base.id'],
        base_position=(float(base[0]), float(base[1]), float(base[2])),
        pose_robots=tuple(robots),
        pose_topic=v['pose_topic'],
        mesh=mesh,
        thresholds=thresholds,
        publish_period_s=v['publish_period_s'],
        map=MapConfig(v['map.enabled'], v['map.frame_id'], v['map.resolution_m'],
                      v['map.margin_m'], v['map.z_m'], v['map.max_cells'], scaling,
                      v['map.png_path']),
        link_source=LinkSourceConfig(
            kind, v['link_source.period_s'], v['link_source.node_id'] or v['robot_id'],
            v['link_source.shadowing_std_db'], v['link_source.seed'], v['link_source.url'],
            v['link_source.timeout_s'], v['link_source.stale_after_s'], neighbour_ids),
    )


def irm_server_config(values: Mapping[str, Any]) -> IrmServerConfig:
    """Build the irm_server config from declared values; raise ParameterError naming the cause."""
    v = dict(values)
    _non_empty(v, 'robot_id')
    _non_empty(v, 'frame_id')
    _non_empty(v, 'base.id')
    thresholds = _thresholds(v)
    irm = IrmConfig(thresholds, v['max_future_skew_s'], v['attach_neighbours'],
                    v['attach_radius_m'], v['base_is_strong'])
    if v['recorder.checkpoint_spacing_m'] < v['recorder.breadcrumb_spacing_m']:
        raise ParameterError(
            f"parameter 'recorder.checkpoint_spacing_m' = {v['recorder.checkpoint_spacing_m']} "
            f"must be >= 'recorder.breadcrumb_spacing_m' = "
            f"{v['recorder.breadcrumb_spacing_m']} (checkpoints hang off breadcrumbs)")
    try:
        recorder = RecorderConfig(
            breadcrumb_spacing_m=v['recorder.breadcrumb_spacing_m'],
            checkpoint_spacing_m=v['recorder.checkpoint_spacing_m'],
            visit_radius_m=v['recorder.visit_radius_m'],
            join_radius_m=v['recorder.join_radius_m'],
            fresh_for_s=v['recorder.fresh_for_s'],
            base_heard_within_s=v['recorder.base_heard_within_s'],
            checkpoint_confirm_s=v['recorder.checkpoint_confirm_s'],
            strong_snr_db=thresholds.strong_snr_db,
            radios_as_nodes=v['radios_as_nodes'])
    except CommsModelError as error:
        raise ParameterError(f'recorder parameters: {error}') from None
    return IrmServerConfig(
        robot_id=v['robot_id'], frame_id=v['frame_id'], irm=irm,
        delta_period_s=v['delta_period_s'], delta_max_records=v['delta_max_records'],
        relay_merged=v['relay_merged'],
        markers_period_s=v['markers_period_s'], radios_as_nodes=v['radios_as_nodes'],
        refresh_enabled=v['refresh.enabled'],
        refresh_tolerance_db=v['refresh.tolerance_db'],
        refresh_keep_better=v['refresh.keep_better'],
        announce_teammate_radios=v['announce_teammate_radios'],
        recorder_enabled=v['recorder.enabled'], recorder=recorder,
        base_id=v['base.id'], base_position=_optional_position(v, 'base.position_m'))


def _optional_position(v: Mapping[str, Any], name: str) -> tuple[float, float, float] | None:
    values = v[name]
    if len(values) == 0:
        return None
    if len(values) not in (2, 3) or not all(math.isfinite(float(x)) for x in values):
        raise ParameterError(f"parameter '{name}' = {list(values)} must be [x, y] or [x, y, z] "
                             'in m (finite), or [] to learn it by merge')
    x, y, *z = (float(c) for c in values)
    return (x, y, z[0] if z else 0.0)


def _thresholds(v: Mapping[str, Any]) -> CommsThresholds:
    if v['comms.weak_snr_db'] > v['comms.strong_snr_db']:
        raise ParameterError(
            f"parameter 'comms.weak_snr_db' = {v['comms.weak_snr_db']} must be <= "
            f"'comms.strong_snr_db' = {v['comms.strong_snr_db']}")
    return CommsThresholds(v['comms.strong_snr_db'], v['comms.weak_snr_db'])


def _non_empty(v: Mapping[str, Any], name: str) -> None:
    if not str(v[name]).strip():
        raise ParameterError(f"parameter '{name}' must not be empty")
