"""
The state of the simulated world at one instant: where robots are and how good each link is.

Links are the robot-to-base radio links (a star); each link's quality follows from the
distance through the channel model, so it fades as a robot drives away and heals as it
comes back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Mapping

from achord_comms_model.comms_class import CommsClass, CommsThresholds
from achord_sim.motion import MotionState
from achord_sim.radio_channel import ChannelModel
from achord_sim.world import Point


@dataclass(frozen=True)
class LinkState:
    """One robot-to-base link at one instant."""

    robot: str
    distance_m: float
    snr_db: float
    loss: float
    rate_bytes_per_s: float
    comms: CommsClass

    @property
    def up(self) -> bool:
        """Return whether the link carries anything at all."""
        return self.rate_bytes_per_s > 0.0 and self.loss < 1.0


@dataclass(frozen=True)
class WorldState:
    """Robot positions, link states and (when behaviours drive them) motions at time t_s."""

    t_s: float
    positions: Mapping[str, Point]
    links: Mapping[str, LinkState]
    motions: Mapping[str, MotionState] = field(default_factory=dict)


def world_with(t_s: float, motions: Mapping[str, MotionState], *, base: Point,
               channel: ChannelModel,
               thresholds: CommsThresholds = CommsThresholds()) -> WorldState:
    """Return the world at time t_s with the robots where their motions put them."""
    positions = {robot: motion.position for robot, motion in motions.items()}
    return WorldState(t_s, positions, _links(positions, base, channel, thresholds),
                      dict(motions))


def _links(positions: Mapping[str, Point], base: Point, channel: ChannelModel,
           thresholds: CommsThresholds) -> dict[str, LinkState]:
    links = {}
    for robot, position in positions.items():
        distance = math.dist(position, base)
        snr = channel.snr_db(distance)
        rate = channel.rate_bytes_per_s(snr)
        comms = thresholds.classify(snr) if rate > 0 else CommsClass.NONE
        links[robot] = LinkState(robot, distance, snr, channel.loss(snr), rate, comms)
    return links
