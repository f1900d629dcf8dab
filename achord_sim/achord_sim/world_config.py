"""The world node's parameters and the validated config built from them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

from achord_data_reporter.param_spec import ParameterError, ParamSpec
from achord_sim.radio_channel import ChannelModel
from achord_sim.world import Point, Route

STATIC_PARAMS = [
    ParamSpec('robots', ['spot1'], 'Robot ids driving in the world'),
    ParamSpec('base_id', 'base', 'Robot id of the base station'),
    ParamSpec('base_position', [0.0, 0.0], 'Base station position [x, y] in m'),
    ParamSpec('base_bridge_port', 7400, 'UDP port the base MM bridge listens on',
              minimum=1, maximum=65535),
    ParamSpec('update_period_s', 0.2, 'Seconds between world updates', minimum=0.01,
              maximum=10.0),
    ParamSpec('seed', 1, 'Seed of the channel loss draws', minimum=0),
    ParamSpec('channel.tx_power_dbm', 20.0, 'Transmit power of every radio, dBm',
              minimum=-30.0, maximum=40.0),
    ParamSpec('channel.noise_dbm', -90.0, 'Noise floor at every receiver, dBm',
              minimum=-130.0, maximum=-30.0),
    ParamSpec('channel.bandwidth_hz', 1e6, 'Channel bandwidth for Shannon capacity, Hz',
              minimum=1e3, maximum=1e9),
    ParamSpec('channel.mac_efficiency', 0.5, 'Fraction of capacity the MAC delivers',
              minimum=0.01, maximum=1.0),
    ParamSpec('channel.max_rate_bytes_per_s', 250_000.0, 'Rate cap of a link, bytes/s',
              minimum=1.0),
    ParamSpec('channel.loss_midpoint_db', 3.0, 'SNR at which half the frames are lost, dB',
              minimum=0.0, maximum=40.0),
    ParamSpec('channel.loss_width_db', 1.5, 'Width of the loss curve around its midpoint, dB',
              minimum=0.01, maximum=20.0),
]


def robot_params(robot: str) -> list[ParamSpec]:
    """Return the per-robot parameters, declared once the robot list is known."""
    return [
        ParamSpec(f'routes.{robot}.waypoints', [0.0, 0.0, 100.0, 0.0],
                  'Route waypoints as flat [x0, y0, x1, y1, ...] in m'),
        ParamSpec(f'routes.{robot}.speed_m_s', 1.0, 'Driving speed, m/s', minimum=0.01,
                  maximum=50.0),
        ParamSpec(f'routes.{robot}.start_s', 0.0, 'Seconds before the robot sets off',
                  minimum=0.0),
        ParamSpec(f'routes.{robot}.dwell_s', 0.0, 'Seconds spent at the far end', minimum=0.0),
        ParamSpec(f'links.{robot}.bridge_port', 7401, "UDP port of the robot's MM bridge",
                  minimum=1, maximum=65535),
        ParamSpec(f'links.{robot}.relay_port', 7501,
                  'UDP port of the simulated radio link; both bridges send to it',
                  minimum=1, maximum=65535),
    ]


@dataclass(frozen=True)
class LinkPorts:
    """Where one simulated link listens and whom it joins."""

    robot_port: int
    relay_port: int


@dataclass(frozen=True)
class WorldConfig:
    """Everything the world node needs, validated."""

    base_id: str
    base: Point
    base_bridge_port: int
    routes: Mapping[str, Route]
    links: Mapping[str, LinkPorts]
    channel: ChannelModel
    update_period_s: float
    seed: int


def make_config(values: Mapping[str, Any],
                declare_more: Callable[[list[ParamSpec]], Mapping[str, Any]]) -> WorldConfig:
    """Build the config; declare_more declares the per-robot parameters and returns them."""
    robots = values['robots']
    if len(set(robots)) != len(robots) or values['base_id'] in robots:
        raise ParameterError(f"parameter 'robots' = {robots} must be unique and not contain "
                             f"the base id '{values['base_id']}'")
    base = _point(values['base_position'], 'base_position')
    routes, links = {}, {}
    ports = {values['base_bridge_port']: 'base_bridge_port'}
    for robot in robots:
        more = declare_more(robot_params(robot))
        flat = more[f'routes.{robot}.waypoints']
        if len(flat) < 2 or len(flat) % 2:
            raise ParameterError(f"parameter 'routes.{robot}.waypoints' needs an even number "
                                 f'(>= 2) of coordinates, got {len(flat)}')
        try:
            routes[robot] = Route(
                waypoints=tuple(zip(flat[0::2], flat[1::2])),
                speed_m_s=more[f'routes.{robot}.speed_m_s'],
                start_s=more[f'routes.{robot}.start_s'], dwell_s=more[f'routes.{robot}.dwell_s'])
        except ValueError as error:
            raise ParameterError(f"parameters 'routes.{robot}.*': {error}") from None
        links[robot] = LinkPorts(more[f'links.{robot}.bridge_port'],
                                 more[f'links.{robot}.relay_port'])
        for name in (f'links.{robot}.bridge_port', f'links.{robot}.relay_port'):
            if more[name] in ports:
                raise ParameterError(
                    f"parameter '{name}' = {more[name]} is already used by '{ports[more[name]]}'")
            ports[more[name]] = name
    channel = ChannelModel(
        tx_power_dbm=values['channel.tx_power_dbm'], noise_dbm=values['channel.noise_dbm'],
        bandwidth_hz=values['channel.bandwidth_hz'],
        mac_efficiency=values['channel.mac_efficiency'],
        max_rate_bytes_per_s=values['channel.max_rate_bytes_per_s'],
        loss_midpoint_db=values['channel.loss_midpoint_db'],
        loss_width_db=values['channel.loss_width_db'])
    return WorldConfig(values['base_id'], base, values['base_bridge_port'], routes, links,
                       channel, values['update_period_s'], values['seed'])


def _point(values: list[float], name: str) -> Point:
    if len(values) != 2:
        raise ParameterError(f"parameter '{name}' = {values} must be [x, y]")
    return (float(values[0]), float(values[1]))
