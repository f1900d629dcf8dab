"""The mission starts the world, then one bring-up per robot in its namespace."""

import pathlib

from achord_sim.mission_plan import BRINGUP, monitor_name, plan, WORLD
import pytest


def _install(tmp_path: pathlib.Path) -> pathlib.Path:
    for package, name in (WORLD, BRINGUP):
        exe = tmp_path / 'install' / package / 'lib' / package / name
        exe.parent.mkdir(parents=True, exist_ok=True)
        exe.write_text('#!/bin/sh\n')
    return tmp_path / 'install'


def test_every_robot_is_one_bringup_in_its_namespace(tmp_path):
    params = tmp_path / 'deploy.yaml'
    params.write_text('{}\n')
    stores = tmp_path / 'stores.yaml'
    specs = plan(install=_install(tmp_path), params_file=params, base='base',
                 robots=['spot1', 'spot2'], extra_params=[stores])
    assert [s.name for s in specs] == ['world', 'base', 'spot1', 'spot2']
    assert monitor_name('base') == 'base'
    assert specs[0].argv[-1] == '__ns:=/'
    spot2 = specs[-1].argv
    assert spot2[0].endswith('install/achord_bringup/lib/achord_bringup/robot')
    assert spot2[1:3] == ['--nodes', 'mm_bridge,data_reporter,comms_model,irm_server,'
                          'ncds_driver,return_to_comms,goal_arbiter,explorer,'
                          'achord_sim.traffic_node:TrafficGenerator']
    assert spot2[3:5] == ['--executor', 'multi']
    assert spot2[5:] == ['--ros-args', '--params-file', str(params), '--params-file',
                         str(stores), '-r', '__ns:=/spot2']
    assert 'MissionMonitor' in specs[1].argv[2]


def test_missing_parameter_file_or_executable_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match='parameter file'):
        plan(install=_install(tmp_path), params_file=tmp_path / 'nope.yaml', base='base',
             robots=['spot1'])
    params = tmp_path / 'deploy.yaml'
    params.write_text('{}\n')
    with pytest.raises(FileNotFoundError, match='build the workspace'):
        plan(install=tmp_path / 'empty', params_file=params, base='base', robots=['spot1'])


def test_base_cannot_also_be_a_robot(tmp_path):
    params = tmp_path / 'deploy.yaml'
    params.write_text('{}\n')
    with pytest.raises(ValueError, match='also listed'):
        plan(install=_install(tmp_path), params_file=params, base='spot1', robots=['spot1'])
