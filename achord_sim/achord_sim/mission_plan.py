"""
Which processes a simulated mission runs: the world, then one bring-up per robot.

The simulated world (tunnels, robot motion, the mesh radio channel) runs first, in the root
namespace. Each robot then runs as on real hardware: one `achord_bringup robot` process (one
DDS participant) with the whole ACHORD node set and a traffic generator standing in for its
sensors; the base runs its bridge, its reporter, its IRM and the mission monitor. Every
process gets the same deployment parameter file, whose blocks are addressed by full node name
(/spot1/data_reporter).
"""

from __future__ import annotations

import pathlib
from typing import Mapping, Sequence

from achord_sim.process_group import ProcessSpec

WORLD = ('achord_sim', 'world')
BRINGUP = ('achord_bringup', 'robot')
ROBOT_NODES = ('mm_bridge', 'data_reporter', 'comms_model', 'irm_server', 'ncds_driver',
               'return_to_comms', 'goal_arbiter', 'explorer',
               'achord_sim.traffic_node:TrafficGenerator')
BASE_NODES = ('mm_bridge', 'data_reporter', 'irm_server',
              'achord_sim.recorder_node:MissionRecorder',
              'achord_sim.monitor_node:MissionMonitor')


def executable(install: pathlib.Path, package: str, name: str) -> pathlib.Path:
    """Return the path colcon installs a package executable at (what ros2 run starts)."""
    return install / package / 'lib' / package / name


def monitor_name(base: str) -> str:
    """Return the name of the process whose exit ends the mission (the base's)."""
    return base


def plan(*, install: pathlib.Path, params_file: pathlib.Path, base: str,
         robots: Sequence[str], env: Mapping[str, str] | None = None,
         extra_params: Sequence[pathlib.Path] = (), executor: str = 'multi'
         ) -> list[ProcessSpec]:
    """
    Return the process specs of a mission; raise FileNotFoundError for a missing part.

    extra_params are read after the deployment's file by every robot's process (the launcher
    gives each run's Data Reporters a fresh store this way).
    """
    if not params_file.is_file():
        raise FileNotFoundError(f'parameter file {params_file} does not exist')
    if base in robots:
        raise ValueError(f"base id '{base}' is also listed as a robot")
    world, bringup = executable(install, *WORLD), executable(install, *BRINGUP)
    for path in (world, bringup):
        if not path.is_file():
            raise FileNotFoundError(
                f'{path} is missing: build the workspace first (./achord setup)')
    params = ['--params-file', str(params_file)]
    specs = [ProcessSpec('world', [str(world), '--ros-args', *params, '-r', '__ns:=/'],
                         env=dict(env or {}))]
    for robot, nodes in [(base, BASE_NODES)] + [(r, ROBOT_NODES) for r in robots]:
        argv = [str(bringup), '--nodes', ','.join(nodes), '--executor', executor,
                '--ros-args', *params]
        for extra in extra_params:
            argv += ['--params-file', str(extra)]
        specs.append(ProcessSpec(robot, argv + ['-r', f'__ns:=/{robot}'], env=dict(env or {})))
    return specs
