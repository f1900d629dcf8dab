"""Parameters of the behaviour nodes and the functions that turn them into validated config."""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping, Sequence

from achord_common.param_spec import check_all, ParameterError, ParamSpec
from achord_comms_model.comms_class import CommsThresholds
from achord_comms_model.irm import IrmConfig

from achord_behaviors.checkpoints import TargetMode
from achord_behaviors.exploration import ExplorationConfig
from achord_behaviors.goal_arbitration import ArbitrationConfig, GoalSource
from achord_behaviors.return_to_comms import ReturnToCommsConfig

_MAX_BYTES = 10**12
_MAX_M = 1e6

# A replica mirrors its IRM server, which already refused records from the future: the replica
# must take whatever the server sent, or the two would differ (10 years, i.e. never refuse).
REPLICA_MAX_FUTURE_SKEW_S = 3.2e8


def _robot_id_spec() -> ParamSpec:
    return ParamSpec('robot_id', '',
                     "Id of the robot this node runs on (empty: the node's namespace, e.g. "
                     "spot1 for /spot1)")


def _frame_spec(what: str) -> ParamSpec:
    return ParamSpec('frame_id', 'map', f'Frame of {what}')


def _base_spec() -> ParamSpec:
    return ParamSpec('base_position', [0.0, 0.0, 0.0],
                     'Position of the base station [x, y] or [x, y, z], map frame, metres')


SPECS: tuple[ParamSpec, ...] = (
    _robot_id_spec(),
    ParamSpec('upper_bytes', 300_000,
              'Reliable backlog at or above which the robot returns to comms, in bytes '
              '(T_B^u)', minimum=1, maximum=_MAX_BYTES, read_only=False),
    ParamSpec('lower_bytes', 200_000,
              'Reliable backlog below which exploration resumes, in bytes (T_B^l); '
              'must be less than upper_bytes', minimum=0, maximum=_MAX_BYTES, read_only=False),
    ParamSpec('backlog_destinations', [],
              'Robot ids whose queues make up the backlog (sum of queued_bytes of the '
              'buffer_status entries towards them); empty: all (total_bytes)'),
    ParamSpec('timeout_s', 60.0,
              'Time WAITING at the target without a backlog decrease before moving to a '
              'strong checkpoint closer to base, in seconds', minimum=1.0, maximum=3600.0,
              read_only=False),
    ParamSpec('strong_snr_db', 20.0,
              'SNR at or above which a checkpoint is strong comms, in dB (T_C; 0 dB is no '
              'comms, so it must be above 0)', minimum=0.1, maximum=100.0),
    ParamSpec('arrival_radius_m', 2.0,
              'Distance to the target within which the robot has arrived and WAITS, m',
              minimum=0.01, maximum=1000.0, read_only=False),
    ParamSpec('target_mode', 'checkpoint',
              'What a returning robot aims at: the checkpoint, or the live frontier nearest '
              'to it within frontier_radius_m', choices=[m.value for m in TargetMode]),
    ParamSpec('frontier_radius_m', 10.0,
              'Largest distance from the checkpoint of a frontier "next to" it, m',
              minimum=0.0, maximum=1000.0),
    ParamSpec('reresolve_margin_m', 5.0,
              'While returning, switch to a newly found nearest strong checkpoint only if its '
              'travel distance plus this is at most the straight-line distance to the current '
              'target, m', minimum=0.0, maximum=_MAX_M, read_only=False),
    _base_spec(),
    _frame_spec('the target pose and the goal proposals'),
    ParamSpec('stale_after_s', 5.0,
              'A buffer_status older than this turns the diagnostics to WARN, in seconds',
              minimum=0.1, maximum=3600.0),
    ParamSpec('period_s', 1.0,
              'Period of the timer checks and of the state, proposal and diagnostics '
              'publications, in seconds', minimum=0.05, maximum=60.0),
)

ARBITER_SPECS: tuple[ParamSpec, ...] = (
    _robot_id_spec(),
    ParamSpec('priority', [s.value for s in GoalSource],
              'Goal sources, highest priority first; each exactly once',
              choices=[s.value for s in GoalSource]),
    ParamSpec('max_age_s', 5.0,
              'A source whose newest proposal was received longer ago than this (local clock) '
              'is ignored, in seconds', minimum=0.1, maximum=3600.0),
    ParamSpec('republish_period_s', 1.0,
              'Period at which the chosen goal is published again, in seconds',
              minimum=0.05, maximum=60.0),
    _frame_spec('goals whose proposal has no frame_id'),
)

EXPLORER_SPECS: tuple[ParamSpec, ...] = (
    _robot_id_spec(),
    ParamSpec('claim_timeout_s', 120.0,
              "A teammate's frontier claim first seen longer ago than this (local clock) is "
              'ignored, in seconds', minimum=1.0, maximum=86400.0),
    ParamSpec('spread_radius_m', 10.0,
              "Frontiers within this distance of a teammate's claimed frontier are penalised, m",
              minimum=0.0, maximum=_MAX_M),
    ParamSpec('spread_penalty_m', 50.0,
              'Extra travel cost of such a frontier, m', minimum=0.0, maximum=_MAX_M),
    ParamSpec('explore_for_s', 0.0,
              'Exploration time from the start; after it the robot heads for the base with '
              'what it found, in seconds (0: no limit)', minimum=0.0, maximum=1e7),
    _base_spec(),
    _frame_spec('the goal proposals'),
    ParamSpec('period_s', 1.0,
              'Period of the decision, the proposal and the diagnostics, in seconds',
              minimum=0.05, maximum=60.0),
)


@dataclass(frozen=True)
class NodeConfig:
    """Everything the return_to_comms node runs with."""

    robot_id: str
    machine: ReturnToCommsConfig
    # Config of the IRM replica (its strong threshold is T_C).
    irm: IrmConfig
    backlog_destinations: frozenset[str]
    frame_id: str
    stale_after_s: float
    period_s: float


@dataclass(frozen=True)
class ArbiterConfig:
    """Everything the goal_arbiter node runs with."""

    robot_id: str
    arbitration: ArbitrationConfig
    republish_period_s: float
    frame_id: str


@dataclass(frozen=True)
class ExplorerNodeConfig:
    """Everything the explorer node runs with."""

    robot_id: str
    core: ExplorationConfig
    irm: IrmConfig
    frame_id: str
    period_s: float


def robot_id_of(value: str, namespace: str) -> str:
    """Return the robot id: the parameter, or the last part of the node's namespace."""
    robot_id = value.strip() or namespace.strip('/').split('/')[-1]
    if not robot_id:
        raise ParameterError(
            "parameter 'robot_id' is empty and the node has no namespace to take it from; "
            'set robot_id (e.g. spot1) or run the node in the robot\'s namespace')
    return robot_id


def _base(value: Sequence[float]) -> tuple[float, float, float]:
    if len(value) not in (2, 3):
        raise ParameterError(f"parameter 'base_position' = {list(value)!r} has {len(value)} "
                             'coordinates, expected [x, y] or [x, y, z]')
    x, y, *z = value
    position = (float(x), float(y), float(z[0]) if z else 0.0)
    if not all(math.isfinite(c) for c in position):
        raise ParameterError(f"parameter 'base_position' = {list(value)!r} is not finite "
                             '(NaN or inf)')
    return position


def _non_empty(checked: Mapping[str, Any], name: str) -> str:
    value = str(checked[name]).strip()
    if not value:
        raise ParameterError(f"parameter '{name}' is empty")
    return value


def _replica_config(strong_snr_db: float = 20.0) -> IrmConfig:
    return IrmConfig(thresholds=CommsThresholds(strong_snr_db=strong_snr_db),
                     max_future_skew_s=REPLICA_MAX_FUTURE_SKEW_S)


def build_config(values: Mapping[str, Any], namespace: str = '/') -> NodeConfig:
    """Validate the return_to_comms values (ranges, then cross-checks) and build the config."""
    checked = check_all(SPECS, values)
    upper, lower = checked['upper_bytes'], checked['lower_bytes']
    if lower >= upper:
        raise ParameterError(
            f"parameter 'lower_bytes' = {lower} must be less than parameter 'upper_bytes' = "
            f'{upper}: the gap between them is the hysteresis band; lower one or raise the '
            'other')
    destinations = [d.strip() for d in checked['backlog_destinations']]
    if any(not d for d in destinations):
        raise ParameterError(
            f"parameter 'backlog_destinations' = {checked['backlog_destinations']!r} has an "
            'empty robot id')
    machine = ReturnToCommsConfig(
        upper_bytes=upper, lower_bytes=lower, timeout_s=checked['timeout_s'],
        strong_snr_db=checked['strong_snr_db'], arrival_radius_m=checked['arrival_radius_m'],
        reresolve_margin_m=checked['reresolve_margin_m'],
        target_mode=TargetMode.parse(checked['target_mode']),
        frontier_radius_m=checked['frontier_radius_m'],
        base_position=_base(checked['base_position']))
    return NodeConfig(robot_id=robot_id_of(checked['robot_id'], namespace), machine=machine,
                      irm=_replica_config(checked['strong_snr_db']),
                      backlog_destinations=frozenset(destinations),
                      frame_id=_non_empty(checked, 'frame_id'),
                      stale_after_s=checked['stale_after_s'], period_s=checked['period_s'])


def build_arbiter_config(values: Mapping[str, Any], namespace: str = '/') -> ArbiterConfig:
    """Validate the goal_arbiter values and build the config."""
    checked = check_all(ARBITER_SPECS, values)
    priority = tuple(GoalSource.parse(text) for text in checked['priority'])
    try:
        arbitration = ArbitrationConfig(priority=priority, max_age_s=checked['max_age_s'])
    except ValueError as error:
        raise ParameterError(f"parameter 'priority' = {list(checked['priority'])!r}: "
                             f'{error}') from None
    return ArbiterConfig(robot_id=robot_id_of(checked['robot_id'], namespace),
                         arbitration=arbitration,
                         republish_period_s=checked['republish_period_s'],
                         frame_id=_non_empty(checked, 'frame_id'))


def build_explorer_config(values: Mapping[str, Any], namespace: str = '/') -> ExplorerNodeConfig:
    """Validate the explorer values and build the config."""
    checked = check_all(EXPLORER_SPECS, values)
    base = _base(checked['base_position'])
    robot_id = robot_id_of(checked['robot_id'], namespace)
    core = ExplorationConfig(robot_id=robot_id, claim_timeout_s=checked['claim_timeout_s'],
                             spread_radius_m=checked['spread_radius_m'],
                             spread_penalty_m=checked['spread_penalty_m'], base_position=base,
                             explore_for_s=checked['explore_for_s'])
    return ExplorerNodeConfig(robot_id=robot_id, core=core, irm=_replica_config(),
                              frame_id=_non_empty(checked, 'frame_id'),
                              period_s=checked['period_s'])
