"""The mission starts every node of every robot in its namespace with the deployment file."""

import pathlib

from achord_sim.mission_plan import BASE_NODES, monitor_name, plan, ROBOT_NODES, WORLD
import pytest


def _install(tmp_path: pathlib.Path) -> pathlib.Path:
    for package, name in set(ROBOT_NODES) | set(BASE_NODES) | {WORLD}:
        exe = tmp_path / 'install' / package / 'lib' / package / name
        exe.parent.mkdir(parents=True, exist_ok=True)
        exe.write_text('#!/bin/sh\n')
    return tmp_path / 'install'


def test_every_robot_gets_its_nodes_in_its_namespace(tmp_path):
    params = tmp_path / 'deploy.yaml'
    params.write_text('{}\n')
    specs = plan(install=_install(tmp_path), params_file=params, base='base',
                 robots=['spot1', 'spot2'])
    names = [s.name for s in specs]
    assert names == ['world', 'base/mm_bridge', 'base/data_reporter', 'base/mission_monitor',
                     'spot1/mm_bridge', 'spot1/data_reporter', 'spot1/traffic_generator',
                     'spot2/mm_bridge', 'spot2/data_reporter', 'spot2/traffic_generator']
    assert monitor_name('base') in names
    assert specs[0].argv[-1] == '__ns:=/'
    spot2 = specs[-1].argv
    assert spot2[1:] == ['--ros-args', '--params-file', str(params), '-r', '__ns:=/spot2']
    assert spot2[0].endswith('install/achord_sim/lib/achord_sim/traffic_generator')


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
