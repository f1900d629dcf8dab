"""The mission monitor refuses a team or a topic pattern it cannot watch, and unwritable files."""

import gc
import os

from achord_common.param_spec import check_all, ParameterError
from achord_common.testing import fresh_context
from achord_sim.monitor_node import make_config, MissionMonitor, PARAMS
import pytest


@pytest.fixture(autouse=True)
def _localhost(monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def _config(**values):
    return make_config(check_all(PARAMS, values))


def test_every_stream_of_every_robot_has_its_own_topic():
    config = _config(robots=['spot1', 'spot2'])
    assert config.topics == {('spot1', 'artifacts'): 'spot1/artifacts',
                             ('spot1', 'telemetry'): 'spot1/telemetry',
                             ('spot2', 'artifacts'): 'spot2/artifacts',
                             ('spot2', 'telemetry'): 'spot2/telemetry'}
    assert _config(topic_pattern='/base/{robot}/{topic}').topics[
        'spot1', 'telemetry'] == '/base/spot1/telemetry'


@pytest.mark.parametrize('values, message', [
    ({'robots': []}, "'robots' is empty"),
    ({'robots': ['spot1', 'spot1']}, "'robots' = ['spot1', 'spot1'] names a robot twice"),
    ({'robots': ['spot-1']}, "'robots': 'spot-1' must be a robot id"),
    ({'topic_pattern': '{foo}/{topic}'}, "'topic_pattern' = '{foo}/{topic}' is not a valid "
                                         "name template ('foo')"),
    ({'topic_pattern': '{robot}/{topic}/{0}'}, "'topic_pattern' = '{robot}/{topic}/{0}' is "
                                               'not a valid name template'),
    ({'topic_pattern': '{robot}-{topic}'}, "gives 'spot1-artifacts', not a valid ROS topic"),
    ({'topic_pattern': '{robot}/{'}, "'topic_pattern' = '{robot}/{' is not a valid name"),
    ({'topic_pattern': '{robot}'}, "'topic_pattern' = '{robot}' gives one topic to two "
                                   'streams'),
])
def test_bad_values_name_the_parameter(values, message):
    with pytest.raises(ParameterError) as caught:
        _config(**values)
    assert message in str(caught.value)


@pytest.mark.parametrize('name', ['report_path', 'log_path'])
def test_a_file_it_cannot_write_stops_it_at_start_up_naming_the_parameter(tmp_path, name):
    missing = tmp_path / 'no_such_dir' / 'deliveries.json'
    args = ['--ros-args', '-r', f'__ns:=/monitor_test_{os.getpid()}',
            '-p', f'{name}:={missing}']
    with fresh_context(args) as context:
        with pytest.raises(ParameterError, match=f"'{name}' = '{missing}'"):
            MissionMonitor(context=context)
    # Free the half-built node now: a test that forks later (flake8) must not collect it.
    gc.collect()


def test_the_report_is_written_from_the_start(tmp_path):
    report = tmp_path / 'deliveries.json'
    args = ['--ros-args', '-r', f'__ns:=/monitor_test_{os.getpid()}',
            '-p', f'report_path:={report}']
    with fresh_context(args) as context:
        node = MissionMonitor(context=context)
        try:
            assert '"complete": false' in report.read_text()
        finally:
            node.destroy_node()
