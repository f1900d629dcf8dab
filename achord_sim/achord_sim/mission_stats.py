"""
The world's account of the mission, for the mission report: what each robot did.

The world node feeds it what it sees (behaviour states, dispenser status, radios placed, IRM
deltas reaching the base, positions and routes each update) and writes `snapshot()` as JSON.
Everything is counted from messages and the world's own truth, never from settings. Pure: no
rclpy, time passed in.

Return-to-comms episodes: one starts at a RETURNING state carrying an episode number not seen
before; it `reached_waiting` once a WAITING is seen in it; it ends at the next EXPLORING, whose
`reason` is its `ended_by` (`mission_end` while still open at the snapshot).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Iterable, Mapping

# BehaviorState.state by name, as achord_msgs.names.behavior_state_name gives it.
STATE_EXPLORING, STATE_RETURNING, STATE_WAITING = 'EXPLORING', 'RETURNING', 'WAITING'
TYPE_COMMS_CHECKPOINT = 3  # achord_msgs/IrmNode
MISSION_END = 'mission_end'
SUPERSEDED = 'new_episode'  # a RETURNING with a newer episode came before any EXPLORING


@dataclass
class Episode:
    """One return-to-comms episode of one robot."""

    number: int
    reached_waiting: bool = False
    ended_by: str | None = None


@dataclass(frozen=True)
class RadioPlaced:
    """A dropped radio as the world placed it: where the robot truly was."""

    id: str
    by: str
    x: float
    y: float
    t_s: float
    removed_t_s: float | None = None


@dataclass
class RobotAccount:
    """What one robot did, as far as the world saw."""

    episodes: list[Episode] = field(default_factory=list)
    seen_episodes: set[int] = field(default_factory=set)
    jams: int = 0
    skipped_for_teammate: int = 0
    backtracks: int = 0
    max_distance_from_base_m: float = 0.0
    travelled_m: float = 0.0
    time_with_route_to_base_s: float = 0.0


class MissionStats:
    """Collects the per-robot account and renders it as the stats document."""

    def __init__(self, robots: Iterable[str], *, base: tuple[float, float]) -> None:
        self._robots = {r: RobotAccount() for r in robots}
        self._base = base
        self._radios: dict[str, RadioPlaced] = {}
        # Checkpoint id -> (stamp, origin, deleted) of the newest record seen (last writer wins).
        self._checkpoints: dict[str, tuple[tuple[int, str], bool]] = {}
        self._last_tick_s: float | None = None

    # --- inputs -----------------------------------------------------------------------------
    def on_behavior(self, robot: str, state: str, reason: str, episode: int) -> None:
        """Record one BehaviorState of a robot (`state` by name: STATE_*)."""
        account = self._robots.get(robot)
        if account is None:
            return
        current = account.episodes[-1] if account.episodes else None
        is_open = current is not None and current.ended_by is None
        if state == STATE_RETURNING and episode not in account.seen_episodes:
            if is_open:
                current.ended_by = SUPERSEDED
            account.seen_episodes.add(episode)
            account.episodes.append(Episode(episode))
        elif state == STATE_WAITING and is_open:
            current.reached_waiting = True
        elif state == STATE_EXPLORING and is_open:
            current.ended_by = reason

    def on_ncds(self, robot: str, *, jams: int, skipped_for_teammate: int,
                backtracks: int) -> None:
        """Record one NcdsStatus (its counters run since the dispenser node started)."""
        account = self._robots.get(robot)
        if account is not None:
            account.jams = max(account.jams, jams)
            account.skipped_for_teammate = max(
                account.skipped_for_teammate, skipped_for_teammate)
            account.backtracks = max(account.backtracks, backtracks)

    def on_radio_placed(self, radio: str, by: str, position: tuple[float, float],
                        t_s: float) -> bool:
        """Record a radio placed at position; False (ignored) when it is already live."""
        known = self._radios.get(radio)
        if known is not None and known.removed_t_s is None:
            return False
        self._radios[radio] = RadioPlaced(radio, by, float(position[0]), float(position[1]),
                                          t_s)
        return True

    def on_radio_removed(self, radio: str, t_s: float) -> bool:
        """Record a radio leaving the mesh; False when it was not live."""
        known = self._radios.get(radio)
        if known is None or known.removed_t_s is not None:
            return False
        self._radios[radio] = RadioPlaced(known.id, known.by, known.x, known.y, known.t_s, t_s)
        return True

    def live_radios(self) -> dict[str, tuple[float, float]]:
        """Return the radios relaying now, by id."""
        return {r.id: (r.x, r.y) for r in self._radios.values() if r.removed_t_s is None}

    def on_irm_nodes(self, nodes: Iterable[tuple[str, int, tuple[int, str], bool]]) -> None:
        """Record IRM records (id, type, (stamp_ns, origin), deleted) that reached the base."""
        for node_id, node_type, key, deleted in nodes:
            if node_type != TYPE_COMMS_CHECKPOINT:
                continue
            known = self._checkpoints.get(node_id)
            if known is None or key >= known[0]:
                self._checkpoints[node_id] = (key, deleted)

    def on_tick(self, t_s: float, positions: Mapping[str, tuple[float, float]],
                travelled_m: Mapping[str, float], route_to_base: Mapping[str, bool]) -> None:
        """Record one world update: where robots are, how far they drove, who reaches base."""
        dt = 0.0 if self._last_tick_s is None else max(0.0, t_s - self._last_tick_s)
        self._last_tick_s = t_s
        for robot, account in self._robots.items():
            if robot in positions:
                account.max_distance_from_base_m = max(
                    account.max_distance_from_base_m, math.dist(positions[robot], self._base))
            if robot in travelled_m:
                account.travelled_m = travelled_m[robot]
            if route_to_base.get(robot):
                account.time_with_route_to_base_s += dt

    # --- output -----------------------------------------------------------------------------
    def checkpoints_at_base(self, robot: str) -> int:
        """Return how many distinct live checkpoints `<robot>/cp/<n>` the base's IRM holds."""
        prefix = f'{robot}/cp/'
        return sum(1 for node_id, (_, deleted) in self._checkpoints.items()
                   if node_id.startswith(prefix) and not deleted)

    def snapshot(self, t_s: float, relay_stats: Mapping[str, Any],
                 max_hops: Mapping[str, int]) -> dict[str, Any]:
        """Return the stats document (see world_node's docstring for the schema)."""
        robots = {}
        for robot, account in self._robots.items():
            mine = [r for r in self._radios.values() if r.by == robot]
            robots[robot] = {
                'radios_dropped': len(mine),
                'radios': [r.id for r in mine],
                'jams': account.jams,
                'skipped_for_teammate': account.skipped_for_teammate,
                'backtracks': account.backtracks,
                'rtc_episodes': [
                    {'episode': e.number, 'reached_waiting': e.reached_waiting,
                     'ended_by': e.ended_by if e.ended_by is not None else MISSION_END}
                    for e in account.episodes],
                'checkpoints_at_base': self.checkpoints_at_base(robot),
                'max_hops_to_base': int(max_hops.get(robot, 0)),
                'max_distance_from_base_m': round(account.max_distance_from_base_m, 2),
                'travelled_m': round(account.travelled_m, 2),
                'time_with_route_to_base_s': round(account.time_with_route_to_base_s, 2),
            }
        radios = [{'id': r.id, 'by': r.by, 'x': round(r.x, 3), 'y': round(r.y, 3),
                   't_s': round(r.t_s, 3),
                   'removed_t_s': None if r.removed_t_s is None else round(r.removed_t_s, 3)}
                  for r in self._radios.values()]
        return {'t_s': round(t_s, 3), 'robots': robots, 'radios': radios,
                'relay': dict(relay_stats)}


def announcer_places(radio: str, announcer: str, robots: Iterable[str], *, base: str) -> bool:
    """
    Return whether a robot's mesh/nodes announcement of a radio places (or removes) it.

    Robots also republish teammates' radios learnt from the IRM on their mesh/nodes; only the
    dropping robot (radio id `<robot>/radio<slot>`) says where its radio fell. A radio id that
    names no robot of the team: whoever announces it first. A radio named like the base or a
    robot never: it would move that member of the mesh to where the radio fell.
    """
    team = set(robots)
    if radio == base or radio in team:
        return False
    owner = radio.split('/', 1)[0] if '/' in radio else None
    return owner not in team or owner == announcer


def max_hops_to_base(relay_stats: Mapping[str, Any], robots: Iterable[str],
                     base_id: str) -> dict[str, int]:
    """Return, per robot, the most hops a datagram from it took to reach the base (0: none)."""
    pairs = relay_stats.get('pairs', {}) if isinstance(relay_stats, Mapping) else {}
    out = {}
    for robot in robots:
        pair = pairs.get(f'{robot}->{base_id}', {})
        out[robot] = int(pair.get('max_hops', 0)) if isinstance(pair, Mapping) else 0
    return out
