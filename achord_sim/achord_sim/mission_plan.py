"""
Which processes a simulated mission runs: one per node, in each robot's namespace.

The simulated world (robot motion and the radio links between bridges) runs first, in the root
namespace; then a robot runs its MM bridge, its Data Reporter and a traffic generator, and the
base runs its bridge, its reporter and the mission monitor. Every process gets the same
deployment parameter file, whose blocks are addressed by full node name
(/spot1/data_reporter), and its namespace.
"""

from __future__ import annotations

import pathlib
from typing import Mapping, Sequence

from achord_sim.process_group import ProcessSpec

WORLD = ('achord_sim', 'world')
ROBOT_NODES = (('achord_mm_bridge', 'mm_bridge'), ('achord_data_reporter', 'data_reporter'),
               ('achord_sim', 'traffic_generator'))
BASE_NODES = (('achord_mm_bridge', 'mm_bridge'), ('achord_data_reporter', 'data_reporter'),
              ('achord_sim', 'mission_monitor'))


def store_params(run_dir: pathlib.Path, ids: Sequence[str]) -> str:
    """Return a parameter file giving each robot's Data Reporter its own store in run_dir."""
    return ''.join(f'/{robot}/data_reporter:\n  ros__parameters:\n'
                   f"    store_dir: '{run_dir / 'store' / robot}'\n" for robot in ids)


def monitor_name(base: str) -> str:
    """Return the process name of the base's mission monitor, whose exit ends the mission."""
    return f'{base}/mission_monitor'


def executable(install: pathlib.Path, package: str, name: str) -> pathlib.Path:
    """Return the path colcon installs a package executable at (what ros2 run starts)."""
    return install / package / 'lib' / package / name


def plan(*, install: pathlib.Path, params_file: pathlib.Path, base: str,
         robots: Sequence[str], env: Mapping[str, str] | None = None,
         node_params: Mapping[str, pathlib.Path] | None = None) -> list[ProcessSpec]:
    """
    Return the process specs of a mission; raise FileNotFoundError for a missing part.

    node_params adds a parameter file, read after the deployment's, to every process of the
    named node (the launcher gives each run's Data Reporters a fresh store this way).
    """
    if not params_file.is_file():
        raise FileNotFoundError(f'parameter file {params_file} does not exist')
    if base in robots:
        raise ValueError(f"base id '{base}' is also listed as a robot")
    processes = [('', WORLD)]
    for robot, nodes in [(base, BASE_NODES)] + [(r, ROBOT_NODES) for r in robots]:
        processes += [(robot, node) for node in nodes]
    specs = []
    for namespace, (package, name) in processes:
        path = executable(install, package, name)
        if not path.is_file():
            raise FileNotFoundError(
                f'{path} is missing: build the workspace first (./achord setup)')
        argv = [str(path), '--ros-args', '--params-file', str(params_file)]
        if node_params and name in node_params:
            argv += ['--params-file', str(node_params[name])]
        specs.append(ProcessSpec(name=f'{namespace}/{name}' if namespace else name,
                                 argv=argv + ['-r', f'__ns:=/{namespace}'],
                                 env=dict(env or {})))
    return specs
