"""The ncds_driver parameters become one validated config."""

import math

from achord_common.param_spec import ParameterError
from achord_ncds.config import build_config, SPECS
import pytest


def test_defaults_are_the_design_values():
    config = build_config({})
    assert config.scheduler.slots == 6 and config.scheduler.drop_below_snr_db == 23.0
    assert config.serial_port == 'sim' and config.baud == 115200
    assert config.base_xy == (0.0, 0.0)
    scheduler = config.scheduler
    assert scheduler.coverage_radius_m == pytest.approx(28.98, abs=0.005)
    assert (scheduler.max_coverage_overlap, scheduler.site_min_snr_db) == (0.5, 3.0)
    assert config.goal_period_s == 1.0


def test_coverage_radius_follows_the_radio_and_model_parameters():
    louder = build_config({'radio.tx_power_dbm': 30.0}).scheduler.coverage_radius_m
    steeper = build_config({'model.exponent': 4.5}).scheduler.coverage_radius_m
    assert louder > 28.99 > steeper


def test_every_numeric_parameter_has_a_range():
    for spec in SPECS:
        assert spec.description
        if isinstance(spec.default, (int, float)) and not spec.name.startswith('base_'):
            assert spec.minimum is not None and spec.maximum is not None, spec.name


@pytest.mark.parametrize('values, message', [
    ({'comms_floor_snr_db': 23.0},
     "parameter 'comms_floor_snr_db' = 23.0 must be less than parameter 'drop_below_snr_db' = "
     '23.0'),
    ({'drop_below_snr_db': 20.0},
     "parameter 'drop_below_snr_db' = 20.0 must be above parameter 'comms.strong_snr_db' = "
     '20.0: a radio dropped below T_C joins the mesh over a weak hop'),
    ({'baud': 10000}, "parameter 'baud' = 10000 is not one of: 9600, 19200"),
    ({'robot_id': ' '}, "parameter 'robot_id' is empty"),
    ({'frame_id': ''}, "parameter 'frame_id' is empty"),
    ({'base_x_m': math.inf}, "parameter 'base_x_m' = inf is not a finite number"),
    ({'base_y_m': -math.inf}, "parameter 'base_y_m' = -inf is not a finite number"),
    ({'slots': 0}, "parameter 'slots' = 0 is out of range 1..255"),
    ({'sim.jam_probability': 2.0}, "parameter 'sim.jam_probability' = 2.0 is out of range"),
    ({'site_min_snr_db': -1.0},
     "parameter 'site_min_snr_db' = -1.0 must be at least parameter 'comms_floor_snr_db' = 0.0"),
    ({'max_coverage_overlap': 0.0}, "parameter 'max_coverage_overlap' = 0.0 must be > 0"),
    ({'max_coverage_overlap': 1.1}, "parameter 'max_coverage_overlap' = 1.1 is out of range"),
    ({'arrival_radius_m': 0.0}, "parameter 'arrival_radius_m' = 0.0 is out of range"),
    ({'backtrack_timeout_s': 0.5}, "parameter 'backtrack_timeout_s' = 0.5 is out of range"),
    ({'max_clock_step_s': 0.0}, "parameter 'max_clock_step_s' = 0.0 is out of range"),
    ({'max_clock_step_s': 0.05, 'tick_period_s': 0.1},
     "parameter 'max_clock_step_s' = 0.05 must be at least parameter 'tick_period_s' = 0.1"),
])
def test_bad_values_are_rejected_naming_the_parameter(values, message):
    with pytest.raises(ParameterError) as raised:
        build_config(values)
    assert message in str(raised.value)
