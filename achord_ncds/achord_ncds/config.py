"""Parameters of the ncds_driver node and the one function that turns them into config."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from achord_data_reporter.param_spec import check_all, ParameterError, ParamSpec

from achord_ncds.drop_scheduler import DropSchedulerConfig
from achord_ncds.serial_link import BAUD_RATES
from achord_ncds.simulated_dispenser import NCDS_CAPACITY

SIM_PORT = 'sim'
"""serial_port value that starts the simulated dispenser on a pty inside the node."""

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('robot_id', 'spot1', 'Robot id of this robot, used in drop claims'),
    ParamSpec('serial_port', SIM_PORT,
              "Serial device of the dispenser (e.g. /dev/ttyUSB0), or 'sim' for the simulated "
              'dispenser on a pty'),
    ParamSpec('baud', 115200, 'Serial line speed, in bit/s', minimum=9600, maximum=115200),
    ParamSpec('slots', NCDS_CAPACITY, 'Radio slots in the dispenser', minimum=1, maximum=255),
    ParamSpec('sim.jam_probability', 0.0,
              "Chance that a DROP jams, for serial_port 'sim'", minimum=0.0, maximum=1.0),
    ParamSpec('sim.seed', 0, "Seed of the simulated dispenser's jam RNG",
              minimum=0, maximum=2**31 - 1),
    ParamSpec('drop_below_snr_db', 20.0,
              'Drop when the bottleneck SNR falls below this, in dB',
              minimum=-50.0, maximum=100.0),
    ParamSpec('comms_floor_snr_db', 0.0,
              'Only drop while the bottleneck SNR is still at or above this (in comms), in dB; '
              'must be less than drop_below_snr_db', minimum=-50.0, maximum=100.0),
    ParamSpec('min_spacing_m', 10.0, 'No drop closer than this to a known radio, in metres',
              minimum=0.0, maximum=1000.0),
    ParamSpec('claim_radius_m', 10.0,
              "Another robot's recent claim this close makes this robot back off, in metres",
              minimum=0.0, maximum=1000.0),
    ParamSpec('claim_window_s', 30.0, "How long another robot's claim counts, in seconds",
              minimum=0.0, maximum=3600.0),
    ParamSpec('intent_hold_s', 1.0,
              'Time between announcing an intent and dropping, in seconds',
              minimum=0.0, maximum=60.0),
    ParamSpec('backoff_s', 5.0, 'Pause after giving way to another robot, in seconds',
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
    status_period_s: float


def build_config(values: Mapping[str, Any]) -> NodeConfig:
    """Validate declared values (ranges, then cross-checks) and build the config."""
    v = check_all(SPECS, values)
    if not v['robot_id'].strip():
        raise ParameterError("parameter 'robot_id' is empty, expected a robot id such as spot1")
    if v['baud'] not in BAUD_RATES:
        raise ParameterError(f"parameter 'baud' = {v['baud']} is not one of: "
                             f"{', '.join(str(b) for b in BAUD_RATES)}")
    if v['comms_floor_snr_db'] >= v['drop_below_snr_db']:
        raise ParameterError(
            f"parameter 'comms_floor_snr_db' = {v['comms_floor_snr_db']} must be less than "
            f"parameter 'drop_below_snr_db' = {v['drop_below_snr_db']}: the robot drops "
            'between them')
    scheduler = DropSchedulerConfig(
        drop_below_snr_db=v['drop_below_snr_db'], comms_floor_snr_db=v['comms_floor_snr_db'],
        min_spacing_m=v['min_spacing_m'], claim_radius_m=v['claim_radius_m'],
        claim_window_s=v['claim_window_s'], intent_hold_s=v['intent_hold_s'],
        backoff_s=v['backoff_s'], reply_timeout_s=v['reply_timeout_s'], slots=v['slots'])
    return NodeConfig(
        robot_id=v['robot_id'], serial_port=v['serial_port'], baud=v['baud'],
        sim_jam_probability=v['sim.jam_probability'], sim_seed=v['sim.seed'],
        scheduler=scheduler, base_xy=(v['base_x_m'], v['base_y_m']), frame_id=v['frame_id'],
        pose_timeout_s=v['pose_timeout_s'], tick_period_s=v['tick_period_s'],
        status_period_s=v['status_period_s'])
