"""
Where a robot is while it drives to the goal its goal arbiter published.

The robot's navigation is the simplest that works in a tunnel network: the shortest path
along the tunnels from where the robot is to its current goal, driven at the robot's speed.
The newest goal replaces the old one (the path is re-planned from where the robot is then);
on reaching the goal the robot stops there. Without a goal it waits at the start. Time is
injected (`now_s`, counted from the mission start) so tests drive it without a clock.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from achord_sim.tunnel_world import Point, TunnelWorld

ARRIVED_M = 1e-6


@dataclass(frozen=True)
class MotionState:
    """One robot's motion at one instant, for markers, diagnostics and the report."""

    position: Point
    # The goal as projected onto the tunnels, None before the first goal.
    goal: Point | None
    moving: bool
    # Distance driven since the start, in m.
    travelled_m: float
    # Distance still to drive to the goal along the tunnels, in m.
    remaining_m: float
    goals_received: int


class GoalMotion:
    """One robot driving along the tunnels to its newest goal."""

    def __init__(self, world: TunnelWorld, *, speed_m_s: float, start_s: float = 0.0,
                 now_s: float = 0.0) -> None:
        if not (math.isfinite(speed_m_s) and speed_m_s > 0):
            raise ValueError(f'speed_m_s = {speed_m_s} must be finite and > 0')
        if not (math.isfinite(start_s) and start_s >= 0):
            raise ValueError(f'start_s = {start_s} must be >= 0')
        self._world = world
        self._speed = speed_m_s
        self._start_s = start_s
        self._t = now_s
        self._position: Point = world.start
        self._path: list[Point] = []  # points still to reach, the goal last
        self._goal: Point | None = None
        self._travelled = 0.0
        self._goals = 0

    @property
    def position(self) -> Point:
        """Return where the robot is as of the last step."""
        return self._position

    def state(self) -> MotionState:
        """Return the motion as of the last step."""
        remaining, here = 0.0, self._position
        for p in self._path:
            remaining += math.dist(here, p)
            here = p
        return MotionState(self._position, self._goal, bool(self._path), self._travelled,
                           remaining, self._goals)

    def set_goal(self, goal: Point, now_s: float) -> list[Point]:
        """Drive to goal from now on (moving up to now_s first); return the planned path."""
        self.step(now_s)
        path = self._world.path(self._position, goal)
        self._goal = path[-1]
        self._goals += 1
        # The path starts at the robot's projection, which is where it already is.
        self._path = [p for p in path if math.dist(p, self._position) > ARRIVED_M]
        return [self._position] + self._path

    def step(self, now_s: float) -> Point:
        """Move the robot up to now_s; return its position. Time going back changes nothing."""
        begin = max(self._t, self._start_s)
        if now_s > self._t:
            self._t = now_s
        if now_s > begin:
            self._drive(self._speed * (now_s - begin))
        return self._position

    def _drive(self, distance_m: float) -> None:
        while distance_m > 0.0 and self._path:
            target = self._path[0]
            leg = math.dist(self._position, target)
            if distance_m < leg:
                f = distance_m / leg
                x, y = self._position
                self._position = (x + f * (target[0] - x), y + f * (target[1] - y))
                self._travelled += distance_m
                return
            self._position = target
            self._travelled += leg
            distance_m -= leg
            self._path.pop(0)
