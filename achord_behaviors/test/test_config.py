"""The node's parameters become one validated config; a bad combination names both values."""

from achord_behaviors.config import build_config, SPECS
from achord_data_reporter.param_spec import ParameterError
import pytest


def test_defaults_build_the_design_config():
    config = build_config({})
    assert (config.machine.upper_bytes, config.machine.lower_bytes,
            config.machine.timeout_s) == (300_000, 200_000, 60.0)
    assert (config.stale_after_s, config.period_s) == (5.0, 1.0)


def test_every_parameter_has_a_description_and_a_range():
    for spec in SPECS:
        assert spec.description and spec.minimum is not None and spec.maximum is not None


@pytest.mark.parametrize('values', [{'lower_bytes': 300_000},
                                    {'upper_bytes': 150_000, 'lower_bytes': 150_000}])
def test_lower_not_below_upper_names_both_parameters(values):
    with pytest.raises(ParameterError) as raised:
        build_config(values)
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
        assert build_config(values).machine.timeout_s == 60.0
        return
    with pytest.raises(ParameterError) as raised:
        build_config(values)
    assert message in str(raised.value)
