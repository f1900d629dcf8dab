"""
Where a robot is on its route once a behaviour can turn it round.

A scripted route alone is a pure function of time (world.Route). A behaviour that sends the
robot back towards the base makes the position depend on what the robot was told, so here it
is state: a distance along the route's path that moves forward or backward at the route speed,
clamped at both ends, stepped with an injected `now`. Without any behaviour command the robot
drives its route exactly as scripted (out, dwell, back), so a world without behaviours works
as before.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum

from achord_sim.world import along, Point, Route


class Mode(enum.Enum):
    """Who decides where the robot goes."""

    SCRIPTED = 'SCRIPTED'    # no behaviour state received yet: the route alone
    EXPLORING = 'EXPLORING'  # the behaviour lets it follow its route from where it is
    RETURNING = 'RETURNING'  # the behaviour sends it back along its path towards the start
    WAITING = 'WAITING'      # the behaviour holds it where it is


BEHAVIOR_STATES = {mode.value: mode for mode in Mode if mode is not Mode.SCRIPTED}
"""The `behavior/state` strings a robot obeys (what achord_behaviors publishes)."""


class Leg(enum.Enum):
    """Which part of its scripted route the robot is on."""

    OUT = 'out'
    DWELL = 'dwell'
    BACK = 'back'
    DONE = 'done'


class Heading(enum.Enum):
    """Which way the robot moves along its path right now."""

    OUTWARD = 'outward'
    INWARD = 'inward'
    STOPPED = 'stopped'


@dataclass(frozen=True)
class MotionState:
    """One robot's motion at one instant, for markers, diagnostics and logs."""

    mode: Mode
    leg: Leg
    heading: Heading
    # Distance along the route's path from its first waypoint, in m.
    progress_m: float
    position: Point
    # behavior/state messages received, and how many of them named no known state.
    states_received: int
    unknown_states: int


@dataclass(frozen=True)
class ModeChange:
    """A change of mode, as the behaviour asked for it."""

    previous: Mode
    previous_heading: Heading
    mode: Mode
    state: MotionState

    @property
    def summary(self) -> str:
        """Return what the robot does about it, in words, for the log."""
        before, now = self.previous_heading, self.state.heading
        if self.previous is Mode.SCRIPTED and self.mode is Mode.EXPLORING:
            return 'follows its route'
        if now is Heading.INWARD:
            return ('keeps heading back towards the base' if before is Heading.INWARD
                    else 'turns back towards the base')
        if now is Heading.OUTWARD:
            return 'keeps heading out' if before is Heading.OUTWARD else 'heads out again'
        return 'holds its position'


class RouteMotion:
    """One robot driving its route, turned round by behaviour states."""

    def __init__(self, route: Route, *, now_s: float = 0.0) -> None:
        self._route = route
        self._length = route.length_m
        self._progress = 0.0
        self._leg = Leg.OUT
        self._dwell_left = route.dwell_s
        self._mode = Mode.SCRIPTED
        self._t = now_s
        self._received = 0
        self._unknown = 0

    @property
    def mode(self) -> Mode:
        """Return who decides where the robot goes."""
        return self._mode

    @property
    def position(self) -> Point:
        """Return where the robot is as of the last step."""
        return along(self._route.waypoints, self._progress)

    @property
    def unknown_states(self) -> int:
        """Return how many behaviour states named no known state (they change nothing)."""
        return self._unknown

    def state(self) -> MotionState:
        """Return the motion as of the last step."""
        return MotionState(self._mode, self._leg, self._heading(), self._progress,
                           self.position, self._received, self._unknown)

    def step(self, now_s: float) -> Point:
        """Move the robot up to now_s (time counted like Route.start_s); return its position."""
        begin = max(self._t, self._route.start_s)
        if now_s > self._t:
            self._t = now_s
        if now_s > begin:
            self._advance(now_s - begin)
        return self.position

    def behavior_state(self, text: str) -> ModeChange | None:
        """
        Obey one behavior/state message; return the change it caused, if any.

        Call step(now) first so the time before the message is driven in the old mode.
        Unknown strings are counted and change nothing: a newer behaviour must not crash the
        world, and the robot keeps doing what it did.
        """
        self._received += 1
        mode = BEHAVIOR_STATES.get(text.strip())
        if mode is None:
            self._unknown += 1
            return None
        if mode is self._mode:
            return None
        previous, heading = self._mode, self._heading()
        self._mode = mode
        return ModeChange(previous, heading, mode, self.state())

    def _heading(self) -> Heading:
        if self._mode is Mode.WAITING:
            return Heading.STOPPED
        if self._mode is Mode.RETURNING:
            return Heading.INWARD if self._progress > 0.0 else Heading.STOPPED
        legs = {Leg.OUT: Heading.OUTWARD, Leg.BACK: Heading.INWARD}
        return legs.get(self._leg, Heading.STOPPED)

    def _advance(self, dt_s: float) -> None:
        speed = self._route.speed_m_s
        if self._mode is Mode.WAITING:
            return
        if self._mode is Mode.RETURNING:
            self._progress = max(0.0, self._progress - speed * dt_s)
            if self._leg is Leg.DWELL and self._progress < self._length:
                self._leg = Leg.OUT  # left the far end early: the rest of the dwell is owed
            return
        # Scripted or exploring: follow the legs, carrying leftover time across each turn.
        while dt_s > 0.0 and self._leg is not Leg.DONE:
            if self._leg is Leg.OUT:
                need = (self._length - self._progress) / speed
                if dt_s < need:
                    self._progress += speed * dt_s
                    return
                self._progress, dt_s, self._leg = self._length, dt_s - need, Leg.DWELL
            elif self._leg is Leg.DWELL:
                if dt_s < self._dwell_left:
                    self._dwell_left -= dt_s
                    return
                dt_s -= self._dwell_left
                self._dwell_left = 0.0
                self._leg = Leg.BACK if self._route.return_to_start else Leg.DONE
            else:
                need = self._progress / speed
                if dt_s < need:
                    self._progress -= speed * dt_s
                    return
                self._progress, dt_s, self._leg = 0.0, dt_s - need, Leg.DONE
