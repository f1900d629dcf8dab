"""The nodes' parameters become one validated config each; a bad value names its parameter."""

import math

from achord_behaviors.checkpoints import TargetMode
from achord_behaviors.config import (ARBITER_SPECS, build_arbiter_config, build_config,
                                     build_explorer_config, EXPLORER_SPECS, SPECS)
from achord_behaviors.goal_arbitration import DEFAULT_PRIORITY, GoalSource
from achord_common.param_spec import ParameterError
import pytest


def test_defaults_build_the_design_config():
    config = build_config({}, '/spot1')
    assert (config.machine.upper_bytes, config.machine.lower_bytes,
            config.machine.timeout_s, config.machine.arrival_radius_m) == (300_000, 200_000,
                                                                           60.0, 2.0)
    assert (config.stale_after_s, config.period_s) == (5.0, 1.0)
    assert config.machine.target_mode is TargetMode.CHECKPOINT
    assert config.backlog_destinations == frozenset() and config.robot_id == 'spot1'
    assert config.irm.thresholds.strong_snr_db == 20.0


@pytest.mark.parametrize('specs', [SPECS, ARBITER_SPECS, EXPLORER_SPECS])
def test_every_parameter_has_a_description_and_numbers_a_range(specs):
    for spec in specs:
        assert spec.description
        if isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool):
            assert spec.minimum is not None and spec.maximum is not None, spec.name


def test_robot_id_is_the_parameter_or_the_namespace():
    assert build_config({'robot_id': 'spot7'}, '/spot1').robot_id == 'spot7'
    assert build_config({}, '/team/spot2').robot_id == 'spot2'
    with pytest.raises(ParameterError, match="parameter 'robot_id' is empty"):
        build_config({}, '/')


def test_return_to_comms_options():
    config = build_config({'backlog_destinations': ['base', 'spot2'],
                           'target_mode': 'frontier_next_to_checkpoint',
                           'base_position': [1.0, 2.0], 'strong_snr_db': 25.0}, '/spot1')
    assert config.backlog_destinations == {'base', 'spot2'}
    assert config.machine.target_mode is TargetMode.FRONTIER_NEXT_TO_CHECKPOINT
    assert config.machine.base_position == (1.0, 2.0, 0.0)
    assert config.irm.thresholds.strong_snr_db == 25.0


@pytest.mark.parametrize('values, message', [
    ({'target_mode': 'nearest'}, "parameter 'target_mode' = 'nearest' is not one of"),
    ({'base_position': [1.0]}, "parameter 'base_position' = [1.0] has 1 coordinates"),
    ({'backlog_destinations': ['base', ' ']}, "parameter 'backlog_destinations'"),
    ({'strong_snr_db': 0.0}, "parameter 'strong_snr_db' = 0.0 is out of range"),
    ({'frame_id': ''}, "parameter 'frame_id' is empty"),
])
def test_bad_return_to_comms_values_name_the_parameter(values, message):
    with pytest.raises(ParameterError) as raised:
        build_config(values, '/spot1')
    assert message in str(raised.value)


def test_arbiter_defaults_and_priority():
    config = build_arbiter_config({}, '/spot1')
    assert config.arbitration.priority == DEFAULT_PRIORITY
    assert (config.arbitration.max_age_s, config.republish_period_s) == (5.0, 1.0)
    config = build_arbiter_config(
        {'priority': ['return_to_comms', 'drop_backtrack', 'exploration']}, '/spot1')
    assert config.arbitration.priority[0] is GoalSource.RETURN_TO_COMMS


@pytest.mark.parametrize('priority, message', [
    (['exploration'], "parameter 'priority' = ['exploration']: priority = [exploration] must "
                      'list each of'),
    (['dig'], "parameter 'priority' = 'dig' is not one of"),
])
def test_bad_priority_names_the_parameter(priority, message):
    with pytest.raises(ParameterError) as raised:
        build_arbiter_config({'priority': priority}, '/spot1')
    assert message in str(raised.value)


def test_explorer_defaults():
    config = build_explorer_config({}, '/spot3')
    assert config.core.robot_id == 'spot3' and config.period_s == 1.0
    assert (config.core.claim_timeout_s, config.core.spread_radius_m,
            config.core.spread_penalty_m) == (120.0, 10.0, 50.0)
    with pytest.raises(ParameterError, match="parameter 'claim_timeout_s' = 0.5"):
        build_explorer_config({'claim_timeout_s': 0.5}, '/spot3')


@pytest.mark.parametrize('values', [{'lower_bytes': 300_000},
                                    {'upper_bytes': 150_000, 'lower_bytes': 150_000}])
def test_lower_not_below_upper_names_both_parameters(values):
    with pytest.raises(ParameterError) as raised:
        build_config(values, '/spot1')
    text = str(raised.value)
    assert "parameter 'lower_bytes'" in text and "parameter 'upper_bytes'" in text
    assert 'must be less than' in text


@pytest.mark.parametrize('values, message', [
    ({'timeout_s': 0.5}, "parameter 'timeout_s' = 0.5 is out of range 1..3600"),
    ({'upper_bytes': 0}, "parameter 'upper_bytes' = 0 is out of range 1..1000000000000"),
    ({'timeout_s': 60}, None),  # an int for a float parameter is accepted by the spec
])
def test_ranges_are_checked(values, message):
    if message is None:
        assert build_config(values, '/spot1').machine.timeout_s == 60.0
        return
    with pytest.raises(ParameterError) as raised:
        build_config(values, '/spot1')
    assert message in str(raised.value)


@pytest.mark.parametrize('build', [build_config, build_explorer_config])
@pytest.mark.parametrize('base', [[math.nan, 0.0], [0.0, math.inf, 0.0], [-math.inf, 1.0]])
def test_a_non_finite_base_position_names_the_parameter(build, base):
    # It was an InvalidPositionError traceback from the core, not the start-up message.
    with pytest.raises(ParameterError, match="parameter 'base_position' = .* is not finite"):
        build({'base_position': base}, '/spot1')
