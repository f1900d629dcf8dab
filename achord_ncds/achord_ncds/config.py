"""Parameters of the ncds_driver node and the one function that turns them into config."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from achord_common.param_spec import check_all, ParameterError, ParamSpec
from achord_comms_model.errors import CommsModelError
from achord_comms_model.propagation import PathLossModel

from achord_ncds.coverage import strong_radius_m
from achord_ncds.drop_scheduler import DropSchedulerConfig
from achord_ncds.serial_link import BAUD_RATES
from achord_ncds.simulated_dispenser import NCDS_CAPACITY

SIM_PORT = 'sim'
"""serial_port value that starts the simulated dispenser on a pty inside the node."""

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('robot_id', 'spot1',
              'Robot id of this robot: drop claims, own trail ids in the IRM'),
    ParamSpec('serial_port', SIM_PORT,
              "Serial device of the dispenser (e.g. /dev/ttyUSB0), or 'sim' for the simulated "
              'dispenser on a pty'),
    ParamSpec('baud', 115200, 'Serial line speed, in bit/s', minimum=9600, maximum=115200),
    ParamSpec('slots', NCDS_CAPACITY, 'Radio slots in the dispenser', minimum=1, maximum=255),
    ParamSpec('sim.jam_probability', 0.0,
              "Chance that a DROP jams, for serial_port 'sim'", minimum=0.0, maximum=1.0),
    ParamSpec('sim.seed', 0, "Seed of the simulated dispenser's jam RNG",
              minimum=0, maximum=2**31 - 1),
    ParamSpec('drop_below_snr_db', 23.0,
              'Drop when the bottleneck SNR falls below this, in dB; must be above '
              'comms.strong_snr_db (T_C): the radio joins the mesh over a hop of about this '
              'SNR, less what the robot loses while the intent is held, and a hop below T_C '
              'leaves everything beyond it without strong comms (no checkpoint there)',
              minimum=-50.0, maximum=100.0,
              read_only=False),
    ParamSpec('comms_floor_snr_db', 0.0,
              'Below this bottleneck SNR there are no comms: the robot only drops at a '
              'recorded site behind it, in dB; must be less than drop_below_snr_db',
              minimum=-50.0, maximum=100.0,
              read_only=False),
    ParamSpec('site_min_snr_db', 3.0,
              'A drop site qualifies when the bottleneck SNR recorded there (measured now for the '
              'current position) is at least this, so the radio joins the mesh, in dB; '
              'default comms_floor_snr_db + 3; must be >= comms_floor_snr_db',
              minimum=-50.0, maximum=100.0,
              read_only=False),
    ParamSpec('max_coverage_overlap', 0.5,
              "A site is skipped when its strong-coverage disc shares at least this fraction of "
              "its area with the disc of a radio (own, the base's, a teammate's) or of a "
              "teammate's intent; 0 < f <= 1", minimum=0.0, maximum=1.0),
    ParamSpec('comms.strong_snr_db', 20.0,
              'T_C: the coverage disc of a radio ends where its predicted SNR falls to this, '
              'in dB (same as the comms model)', minimum=-50.0, maximum=100.0),
    ParamSpec('radio.tx_power_dbm', 20.0, 'Transmit power of a dropped radio, in dBm',
              minimum=-30.0, maximum=60.0),
    ParamSpec('radio.noise_dbm', -90.0, 'Receiver noise floor, in dBm', minimum=-140.0,
              maximum=0.0),
    ParamSpec('model.reference_loss_db', 34.0,
              'Path loss PL(d0) at the reference distance, in dB (same as the comms model)',
              minimum=0.0, maximum=200.0),
    ParamSpec('model.exponent', 3.83, 'Path-loss exponent eta (same as the comms model)',
              minimum=0.5, maximum=10.0),
    ParamSpec('model.reference_distance_m', 1.0, 'Reference distance d0, in metres',
              minimum=0.01, maximum=100.0),
    ParamSpec('claim_window_s', 30.0,
              "A teammate's intent counts this long after this robot first received it (local "
              'clock; sender stamps are never compared), in seconds',
              minimum=0.0, maximum=3600.0),
    ParamSpec('backtrack_range_m', 30.0,
              "Sites on the robot's own trail up to this much travel behind it are drop "
              'candidates, in metres (0: only the current position)',
              minimum=0.0, maximum=1000.0),
    ParamSpec('arrival_radius_m', 2.0,
              'The robot has reached a backtrack site within this distance, in metres',
              minimum=0.1, maximum=50.0),
    ParamSpec('backtrack_timeout_s', 60.0,
              'A backtrack not arrived after this long is given up (WITHDRAWN), in seconds',
              minimum=1.0, maximum=3600.0),
    ParamSpec('goal_period_s', 1.0,
              'Period at which an active drop goal is republished on goals/proposals, in s',
              minimum=0.1, maximum=10.0),
    ParamSpec('intent_hold_s', 3.0,
              'Time between announcing an intent and dropping (the robot holds still), for a '
              "teammate's conflicting intent to arrive, in seconds; must exceed half the "
              'round trip of an intent through the IRM (irm_server delta period + mesh, '
              'each way)', minimum=0.0, maximum=60.0),
    ParamSpec('backoff_s', 5.0,
              'Pause after a drop was given up (teammate, backtrack timeout), in seconds',
              minimum=0.0, maximum=600.0),
    ParamSpec('reply_timeout_s', 2.0, "Wait for the dispenser's reply to DROP, in seconds",
              minimum=0.05, maximum=60.0),
    ParamSpec('base_x_m', 0.0, 'Base station position in the map frame, x, in metres'),
    ParamSpec('base_y_m', 0.0, 'Base station position in the map frame, y, in metres'),
    ParamSpec('frame_id', 'map',
              'Map frame of poses, drop claims and dropped radios; poses in another frame are '
              'rejected'),
    ParamSpec('pose_timeout_s', 2.0,
              'A pose older than this is not used for a drop decision, in seconds',
              minimum=0.05, maximum=60.0),
    ParamSpec('tick_period_s', 0.05,
              'Period of the scheduler timers and of reply handling, in seconds',
              minimum=0.01, maximum=1.0),
    ParamSpec('max_clock_step_s', 1.0,
              'A step of the clock between two readings (every tick_period_s) longer than '
              'this is a clock jump (NTP step, sim time fast-forwarded): the timers take it as '
              'this long, so no timeout expires without a real wait, in seconds; must be at '
              'least tick_period_s', minimum=0.01, maximum=60.0),
    ParamSpec('status_period_s', 1.0, 'Period of ncds/status and /diagnostics, in seconds',
              minimum=0.1, maximum=60.0),
)


@dataclass(frozen=True)
class NodeConfig:
    """Everything the ncds_driver node runs with."""

    robot_id: str
    serial_port: str
    baud: int
    sim_jam_probability: float
    sim_seed: int
    scheduler: DropSchedulerConfig
    base_xy: tuple[float, float]
    frame_id: str
    pose_timeout_s: float
    tick_period_s: float
    max_clock_step_s: float
    status_period_s: float
    goal_period_s: float


def build_config(values: Mapping[str, Any]) -> NodeConfig:
    """Validate declared values (ranges, then cross-checks) and build the config."""
    v = check_all(SPECS, values)
    if not v['robot_id'].strip():
        raise ParameterError("parameter 'robot_id' is empty, expected a robot id such as spot1")
    if not v['frame_id'].strip():
        raise ParameterError("parameter 'frame_id' is empty, expected the map frame such as map")
    # (inf and NaN are refused by check_all, as by the descriptors)
    if v['baud'] not in BAUD_RATES:
        raise ParameterError(f"parameter 'baud' = {v['baud']} is not one of: "
                             f"{', '.join(str(b) for b in BAUD_RATES)}")
    if v['comms_floor_snr_db'] >= v['drop_below_snr_db']:
        raise ParameterError(
            f"parameter 'comms_floor_snr_db' = {v['comms_floor_snr_db']} must be less than "
            f"parameter 'drop_below_snr_db' = {v['drop_below_snr_db']}: the robot drops "
            'between them')
    if v['drop_below_snr_db'] <= v['comms.strong_snr_db']:
        raise ParameterError(
            f"parameter 'drop_below_snr_db' = {v['drop_below_snr_db']} must be above "
            f"parameter 'comms.strong_snr_db' = {v['comms.strong_snr_db']}: a radio dropped "
            'below T_C joins the mesh over a weak hop, and nothing beyond it has strong comms '
            '(no comms checkpoint is recorded there, so returns to comms go all the way back)')
    if v['site_min_snr_db'] < v['comms_floor_snr_db']:
        raise ParameterError(
            f"parameter 'site_min_snr_db' = {v['site_min_snr_db']} must be at least "
            f"parameter 'comms_floor_snr_db' = {v['comms_floor_snr_db']}: a radio dropped "
            'there must join the mesh')
    if v['max_clock_step_s'] < v['tick_period_s']:
        raise ParameterError(
            f"parameter 'max_clock_step_s' = {v['max_clock_step_s']} must be at least "
            f"parameter 'tick_period_s' = {v['tick_period_s']}: the clock is read every tick, "
            'so every step would count as a jump')
    if v['max_coverage_overlap'] <= 0.0:
        raise ParameterError(
            f"parameter 'max_coverage_overlap' = {v['max_coverage_overlap']} must be > 0: "
            'every site overlaps by at least 0, so no radio would ever be dropped')
    try:
        model = PathLossModel(reference_loss_db=v['model.reference_loss_db'],
                              exponent=v['model.exponent'],
                              reference_distance_m=v['model.reference_distance_m'])
    except CommsModelError as error:
        raise ParameterError(f'path-loss parameters model.*: {error}') from error
    radius_m = strong_radius_m(model, strong_snr_db=v['comms.strong_snr_db'],
                               tx_power_dbm=v['radio.tx_power_dbm'],
                               noise_dbm=v['radio.noise_dbm'])
    scheduler = DropSchedulerConfig(
        drop_below_snr_db=v['drop_below_snr_db'], comms_floor_snr_db=v['comms_floor_snr_db'],
        site_min_snr_db=v['site_min_snr_db'], coverage_radius_m=radius_m,
        max_coverage_overlap=v['max_coverage_overlap'], claim_window_s=v['claim_window_s'],
        intent_hold_s=v['intent_hold_s'], backoff_s=v['backoff_s'],
        reply_timeout_s=v['reply_timeout_s'], backtrack_range_m=v['backtrack_range_m'],
        arrival_radius_m=v['arrival_radius_m'], backtrack_timeout_s=v['backtrack_timeout_s'],
        slots=v['slots'])
    return NodeConfig(
        robot_id=v['robot_id'], serial_port=v['serial_port'], baud=v['baud'],
        sim_jam_probability=v['sim.jam_probability'], sim_seed=v['sim.seed'],
        scheduler=scheduler, base_xy=(v['base_x_m'], v['base_y_m']), frame_id=v['frame_id'],
        pose_timeout_s=v['pose_timeout_s'], tick_period_s=v['tick_period_s'],
        max_clock_step_s=v['max_clock_step_s'],
        status_period_s=v['status_period_s'], goal_period_s=v['goal_period_s'])
