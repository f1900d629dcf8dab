"""Live parameter changes through `accept_tunable`, on a real rclpy node."""

from typing import Any

from achord_common.param_spec import check_all, ParameterError, ParamSpec
from achord_common.params import accept_tunable, declare_all
from achord_common.testing import fresh_context
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

SPECS = [
    ParamSpec('robot_id', 'spot1', 'Robot id of this robot'),
    ParamSpec('rate_bytes_per_s', 1e6, 'Link budget', minimum=1.0, read_only=False),
]

TOO_FAST = 2e6
CROSS_CHECK = "parameter 'rate_bytes_per_s' = 2000000.0 is above what robot 'spot1' can send"


@pytest.fixture
def tuned():
    """Return (node, rebuilt, applied): the values each rebuild got, the configs applied."""
    with fresh_context(args=[]) as context:
        node = Node('tuned', context=context)
        declare_all(node, SPECS)
        rebuilt: list[dict[str, Any]] = []
        applied: list[dict[str, Any]] = []

        def rebuild(values):
            rebuilt.append(dict(values))
            if values['rate_bytes_per_s'] == TOO_FAST:
                raise ParameterError(CROSS_CHECK)
            return check_all(SPECS, values)

        accept_tunable(node, SPECS, rebuild, applied.append)
        yield node, rebuilt, applied
        node.destroy_node()


def test_a_changed_tunable_is_rebuilt_and_applied(tuned):
    node, rebuilt, applied = tuned
    [result] = node.set_parameters([Parameter('rate_bytes_per_s', value=5e5)])
    assert result.successful
    assert applied == [{'robot_id': 'spot1', 'rate_bytes_per_s': 5e5}]
    assert node.get_parameter('rate_bytes_per_s').value == 5e5


def test_a_tunable_out_of_its_range_is_refused_naming_it(tuned):
    node, _, applied = tuned
    [result] = node.set_parameters([Parameter('rate_bytes_per_s', value=0.5)])
    assert not result.successful
    assert 'rate_bytes_per_s' in result.reason
    assert applied == []
    assert node.get_parameter('rate_bytes_per_s').value == 1e6


def test_a_tunable_that_fails_the_cross_check_is_refused_with_its_message(tuned):
    node, _, applied = tuned
    [result] = node.set_parameters([Parameter('rate_bytes_per_s', value=TOO_FAST)])
    assert not result.successful
    assert result.reason == CROSS_CHECK
    assert applied == []
    assert node.get_parameter('rate_bytes_per_s').value == 1e6


def test_a_change_of_no_tunable_parameter_rebuilds_nothing(tuned):
    node, rebuilt, applied = tuned
    [result] = node.set_parameters([Parameter('use_sim_time', value=True)])
    assert result.successful
    assert node.get_parameter('use_sim_time').value is True
    assert (rebuilt, applied) == ([], [])


def test_a_later_declared_parameter_rebuilds_nothing(tuned):
    node, rebuilt, applied = tuned
    node.declare_parameter('qos_overrides.chatter.depth', 10)
    assert (rebuilt, applied) == ([], [])


def test_setting_a_tunable_to_its_current_value_rebuilds_nothing(tuned):
    node, rebuilt, applied = tuned
    [result] = node.set_parameters([Parameter('rate_bytes_per_s', value=1e6)])
    assert result.successful
    assert (rebuilt, applied) == ([], [])
