"""The traffic generator refuses a log_path it cannot write; it writes its account at once."""

import gc
import json
import os

from achord_common.param_spec import ParameterError
from achord_common.testing import fresh_context
from achord_sim.traffic_node import TrafficGenerator
import pytest


@pytest.fixture(autouse=True)
def _localhost(monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def _args(log_path):
    return ['--ros-args', '-r', f'__ns:=/traffic_test_{os.getpid()}',
            '-p', f'log_path:={log_path}']


def test_a_log_path_it_cannot_write_stops_it_at_start_up_naming_it(tmp_path):
    missing = tmp_path / 'no_such_dir' / 'traffic.json'
    with fresh_context(_args(missing)) as context:
        with pytest.raises(ParameterError, match=f"'log_path' = '{missing}': cannot write"):
            TrafficGenerator(context=context)
    # Free the half-built node now: a test that forks later (flake8) must not collect it.
    gc.collect()


def test_the_account_is_written_from_the_start(tmp_path):
    log = tmp_path / 'traffic.json'
    with fresh_context(_args(log)) as context:
        node = TrafficGenerator(context=context)
        try:
            assert json.loads(log.read_text())['topics']['artifacts']['generated'] == 0
        finally:
            node.destroy_node()
