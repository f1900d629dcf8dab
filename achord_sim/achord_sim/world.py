"""
The simulated site: robots moving along a tunnel from the base and back.

A scripted route's positions are a pure function of time, so tests and tools agree on where a
robot would be without sharing state; motion.py drives the same path when a behaviour turns
the robot round.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

Point = tuple[float, float]


@dataclass(frozen=True)
class Route:
    """A robot's route: waypoints driven at a constant speed, out and back if asked."""

    waypoints: tuple[Point, ...]
    speed_m_s: float
    start_s: float = 0.0
    dwell_s: float = 0.0
    return_to_start: bool = True

    def __post_init__(self) -> None:
        if len(self.waypoints) < 1:
            raise ValueError('a route needs at least one waypoint')
        if not (math.isfinite(self.speed_m_s) and self.speed_m_s > 0):
            raise ValueError(f'speed_m_s = {self.speed_m_s} must be finite and > 0')
        for x, y in self.waypoints:
            if not (math.isfinite(x) and math.isfinite(y)):
                raise ValueError(f'waypoint ({x}, {y}) is not finite')
        if self.dwell_s < 0 or self.start_s < 0:
            raise ValueError('start_s and dwell_s must be >= 0')

    @property
    def length_m(self) -> float:
        """Return the length of one pass over the waypoints, in m."""
        return sum(math.dist(a, b) for a, b in zip(self.waypoints, self.waypoints[1:]))

    @property
    def duration_s(self) -> float:
        """Return when the route ends, counted from time 0, in s."""
        legs = 2 if self.return_to_start else 1
        return self.start_s + legs * self.length_m / self.speed_m_s + self.dwell_s

    def position(self, t_s: float) -> Point:
        """Return the robot's position at time t_s."""
        travelled = max(0.0, t_s - self.start_s) * self.speed_m_s
        one_way = self.length_m
        dwell_m = self.dwell_s * self.speed_m_s
        if travelled <= one_way:
            return along(self.waypoints, travelled)
        if not self.return_to_start or travelled <= one_way + dwell_m:
            return self.waypoints[-1]
        back = min(one_way, travelled - one_way - dwell_m)
        return along(self.waypoints, one_way - back)


def along(points: Sequence[Point], distance_m: float) -> Point:
    """Return the point distance_m along the polyline, clamped to its ends."""
    if distance_m <= 0.0:
        return points[0]
    for a, b in zip(points, points[1:]):
        leg = math.dist(a, b)
        if distance_m <= leg:
            f = distance_m / leg if leg > 0 else 0.0
            return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))
        distance_m -= leg
    return points[-1]
