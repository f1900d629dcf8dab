"""Parameters of the return_to_comms node and the one function that turns them into config."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from achord_data_reporter.param_spec import check_all, ParameterError, ParamSpec

from achord_behaviors.return_to_comms import ReturnToCommsConfig

_MAX_BYTES = 10**12

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('upper_bytes', 300_000,
              'Total reliable backlog at or above which the robot returns to comms, in bytes '
              '(T_B^u)', minimum=1, maximum=_MAX_BYTES),
    ParamSpec('lower_bytes', 200_000,
              'Total reliable backlog below which exploration resumes, in bytes (T_B^l); '
              'must be less than upper_bytes', minimum=0, maximum=_MAX_BYTES),
    ParamSpec('timeout_s', 60.0,
              'Time without a backlog decrease while returning or waiting before moving to a '
              'strong checkpoint closer to base, in seconds', minimum=1.0, maximum=3600.0),
    ParamSpec('strong_snr_db', 20.0,
              'SNR at or above which a checkpoint is strong comms, in dB (T_C)',
              minimum=-50.0, maximum=100.0),
    ParamSpec('stale_after_s', 5.0,
              'A buffer_status older than this turns the diagnostics to WARN, in seconds',
              minimum=0.1, maximum=3600.0),
    ParamSpec('period_s', 1.0,
              'Period of the timeout check and of the state and diagnostics publications, '
              'in seconds', minimum=0.05, maximum=60.0),
)


@dataclass(frozen=True)
class NodeConfig:
    """Everything the return_to_comms node runs with."""

    machine: ReturnToCommsConfig
    stale_after_s: float
    period_s: float


def build_config(values: Mapping[str, Any]) -> NodeConfig:
    """Validate declared values (ranges, then the cross-check) and build the config."""
    checked = check_all(SPECS, values)
    upper, lower = checked['upper_bytes'], checked['lower_bytes']
    if lower >= upper:
        raise ParameterError(
            f"parameter 'lower_bytes' = {lower} must be less than parameter 'upper_bytes' = "
            f'{upper}: the gap between them is the hysteresis band; lower one or raise the '
            'other')
    machine = ReturnToCommsConfig(upper_bytes=upper, lower_bytes=lower,
                                  timeout_s=checked['timeout_s'],
                                  strong_snr_db=checked['strong_snr_db'])
    return NodeConfig(machine=machine, stale_after_s=checked['stale_after_s'],
                      period_s=checked['period_s'])
