"""
Frontier exploration that spreads a team out, decided on the robot's replica of the IRM.

The robot goes to the live FRONTIER node with the lowest travel cost: the shortest path along the
IRM graph from the IRM node nearest the robot, plus the straight gap to that node (the straight
line when the frontier is not connected to it). A frontier whose label is a teammate's robot id
is that teammate's goal and is skipped, unless the claim was first seen in this replica more than
`claim_timeout_s` ago by the LOCAL clock (robots' clocks are not synchronised, so a claim's own
stamp says nothing here): a teammate that has not reached its frontier by then has probably given
up or died. Frontiers within `spread_radius_m` of a teammate's claimed frontier cost
`spread_penalty_m` more, so robots fan out into different branches instead of following each
other.

The robot claims its choice (writes its id as the frontier's label through the IRM server) and
keeps it (hysteresis) until the frontier is gone (tombstoned: somebody came close) or a
teammate's claim takes precedence. A fresh teammate claim seen before ours would have made us
skip the frontier, so one that shows up on our goal was made concurrently (neither robot saw the
other's; the IRM keeps one of the two labels by its last-writer-wins order). That is a tie, and
the smaller robot id wins (string order; no clocks compared): the winner writes its claim once
more so the loser sees it, the loser yields and writes nothing, so claims never fight. Expired
claims are ignored (kept goal, no rewrite). When no live frontier is left the goal is the base
(label 'explored'); before any frontier was ever seen, or while every frontier is a teammate's,
there is no goal (the robot keeps its last one).
"""

from __future__ import annotations

from dataclasses import dataclass
import heapq
import math
from typing import Callable, Sequence

from achord_comms_model.errors import CommsModelError
from achord_comms_model.geometry import as_position, distance, Position
from achord_comms_model.irm import Irm, IrmNode, IrmNodeType

EXPLORED_LABEL = 'explored'
TIME_UP_LABEL = 'mission_over'
REACHED_M = 2.0
"""A robot this close to where its frontier was has seen what there is to see from there."""
"""Label of the base goal proposed when no frontier is left."""

BASE_GOAL_ID = 'base'


@dataclass(frozen=True)
class ExplorationConfig:
    """How the explorer picks and holds frontiers."""

    # This robot's id: the label it writes on the frontier it claims.
    robot_id: str
    # A teammate's claim first seen longer ago than this is ignored, in seconds (local clock).
    claim_timeout_s: float = 120.0
    # Frontiers this close to a teammate's claimed frontier are penalised, in metres.
    spread_radius_m: float = 10.0
    # Extra cost of such a frontier, in metres of travel.
    spread_penalty_m: float = 50.0
    # Where to go when everything is explored, map frame, metres.
    base_position: Position = (0.0, 0.0, 0.0)
    # Exploration time, counted from the explorer's start; after it the robot heads for the
    # base with what it found, in seconds (0: no limit).
    explore_for_s: float = 0.0

    def __post_init__(self) -> None:
        """Refuse values that would make the choice meaningless."""
        if not self.robot_id:
            raise ValueError('robot_id must not be empty: it is the label of our claims')
        if not (math.isfinite(self.claim_timeout_s) and self.claim_timeout_s > 0):
            raise ValueError(f'claim_timeout_s = {self.claim_timeout_s!r}, expected a finite '
                             'time > 0 s')
        if not (math.isfinite(self.explore_for_s) and self.explore_for_s >= 0):
            raise ValueError(f'explore_for_s = {self.explore_for_s!r}, expected a finite '
                             'time >= 0 s (0: no limit)')
        for name in ('spread_radius_m', 'spread_penalty_m'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f'{name} = {value!r}, expected a finite number >= 0')
        object.__setattr__(self, 'base_position',
                           as_position(self.base_position, what='base_position'))


@dataclass(frozen=True)
class ExplorationGoal:
    """Where the explorer wants the robot to go."""

    # Frontier IRM node id, or 'base' when everything is explored.
    id: str
    position: Position
    # For the proposal: the frontier id, or 'explored'.
    label: str
    # Travel cost (plus penalty) when chosen, in metres.
    cost_m: float
    frontier: bool = True


@dataclass(frozen=True)
class Claim:
    """A frontier to write with our robot id as its label."""

    frontier_id: str
    position: Position


@dataclass(frozen=True)
class Step:
    """The outcome of one decision step."""

    goal: ExplorationGoal | None
    # A claim to send now (None: nothing to write).
    claim: Claim | None
    # Whether the goal differs from the previous step's.
    changed: bool
    # Why: kept, chosen, reaching, explored, time_up, no_frontiers_yet, no_pose, all_claimed.
    reason: str


class Explorer:
    """The explorer's decisions; one instance per robot, fed with poses and IRM changes."""

    def __init__(self, config: ExplorationConfig, *, now: Callable[[], float],
                 irm: Irm) -> None:
        self._config = config
        self._now = now
        self._irm = irm
        self._position: Position | None = None
        self._goal: ExplorationGoal | None = None
        self._claim_wanted = False
        # Per live frontier: the label seen and when it was first seen, local clock.
        self._seen: dict[str, tuple[str, float]] = {}
        # (frontier, label, first seen) of tie claims we already answered with a re-claim.
        self._answered: set[tuple[str, str, float]] = set()
        self._ever_seen_frontier = False
        self._started_s = now()
        self.counters: dict[str, int] = {
            'pose_samples': 0, 'choices': 0, 'goals_gone': 0, 'yielded_tie': 0, 'ties_won': 0,
            'claims_requested': 0, 'claims_failed': 0,
            'explored': 0, 'time_up': 0,
        }

    # ----------------------------------------------------------------- reading
    @property
    def goal(self) -> ExplorationGoal | None:
        """Return where the explorer wants to go now (None: nothing to propose)."""
        return self._goal

    def teammate_claims(self) -> dict[str, str]:
        """Return frontier id -> teammate for the claims in force (not expired)."""
        now = self._now()
        me = self._config.robot_id
        return {fid: label for fid, (label, seen) in self._seen.items()
                if label and label != me and now - seen <= self._config.claim_timeout_s}

    # ----------------------------------------------------------------- inputs
    def observe_pose(self, position: Sequence[float]) -> None:
        """Feed the robot's position (map frame)."""
        self._position = as_position(position, what='robot position')
        self.counters['pose_samples'] += 1

    def irm_changed(self) -> None:
        """Note the claims the IRM shows now (first-seen times are what claims are judged by)."""
        self._refresh_claims()

    def claim_failed(self, frontier_id: str) -> None:
        """Report that a claim could not be written; it is requested again while still wanted."""
        self.counters['claims_failed'] += 1
        if self._goal is not None and self._goal.id == frontier_id and self._goal.frontier:
            self._claim_wanted = True

    def step(self) -> Step:
        """Keep the current frontier if it is still ours, else choose again."""
        self._refresh_claims()
        previous = self._goal
        limit = self._config.explore_for_s
        if limit > 0 and self._now() - self._started_s >= limit:
            if previous is None or previous.label != TIME_UP_LABEL:
                self.counters['time_up'] += 1
            base = self._config.base_position
            self._goal = ExplorationGoal(BASE_GOAL_ID, base, TIME_UP_LABEL,
                                         self._travel_gap(base), frontier=False)
            self._claim_wanted = False
            return self._result(previous, 'time_up')
        reason = self._check_current()
        if reason == 'kept':
            return self._result(previous, reason)
        choice = self._choose()
        if isinstance(choice, str):
            if choice == EXPLORED_LABEL and previous is not None and previous.frontier and \
                    self._travel_gap(previous.position) > REACHED_M:
                # Our frontier was marked visited before we stood on it (a teammate, or our
                # own recorder a metre early): drive on to it; the view from there may hold
                # the next frontiers, such as the branches of a junction.
                self._claim_wanted = False
                return self._result(previous, 'reaching')
            # No frontier to choose: no goal, or the base when everything is explored.
            if choice == EXPLORED_LABEL:
                if previous is None or previous.frontier:
                    self.counters['explored'] += 1
                base = self._config.base_position
                self._goal = ExplorationGoal(BASE_GOAL_ID, base, EXPLORED_LABEL,
                                             self._travel_gap(base), frontier=False)
            else:
                self._goal = None
            self._claim_wanted = False
            return self._result(previous, choice)
        self._goal = choice
        if previous is None or previous.id != choice.id:
            self.counters['choices'] += 1
            self._claim_wanted = True
        return self._result(previous, 'chosen')

    # ----------------------------------------------------------------- internals
    def _result(self, previous: ExplorationGoal | None, reason: str) -> Step:
        claim = None
        goal = self._goal
        if self._claim_wanted and goal is not None and goal.frontier:
            self._claim_wanted = False
            self.counters['claims_requested'] += 1
            claim = Claim(goal.id, goal.position)
        changed = (previous is None) != (goal is None) or (
            previous is not None and goal is not None and previous.id != goal.id)
        return Step(goal, claim, changed, reason)

    def _check_current(self) -> str:
        """Return 'kept' if the current frontier is still ours, else why not ('none': no goal)."""
        goal = self._goal
        if goal is None:
            return 'none'
        if not goal.frontier:
            return 'none'  # the base: look for new frontiers every step
        node = self._frontier(goal.id)
        if node is None:
            self.counters['goals_gone'] += 1
            return 'gone'
        label = node.label
        me = self._config.robot_id
        if not label or label == me:
            return 'kept'
        seen = self._seen.get(goal.id, (label, self._now()))[1]
        if self._now() - seen > self._config.claim_timeout_s:
            return 'kept'  # an expired claim does not count
        if label < me:
            self.counters['yielded_tie'] += 1
            return 'yielded'
        key = (goal.id, label, seen)
        if key not in self._answered:
            # We win the tie: write our claim once more so the teammate sees it and yields.
            self._answered.add(key)
            self.counters['ties_won'] += 1
            self._claim_wanted = True
        return 'kept'

    def _choose(self) -> ExplorationGoal | str:
        frontiers = self._irm.nodes(IrmNodeType.FRONTIER)
        if frontiers:
            self._ever_seen_frontier = True
        elif self._ever_seen_frontier:
            return EXPLORED_LABEL
        else:
            return 'no_frontiers_yet'
        if self._position is None:
            return 'no_pose'
        taken = self.teammate_claims()
        free = [n for n in frontiers if n.id not in taken]
        if not free:
            return 'all_claimed'
        claimed_positions = [self._irm.node(fid).position for fid in taken]
        costs = self._travel_costs()
        best: tuple[float, str, IrmNode] | None = None
        for node in free:
            cost = costs.get(node.id)
            if cost is None:
                cost = distance(self._position, node.position)  # not connected: straight line
            if any(distance(node.position, p) <= self._config.spread_radius_m
                   for p in claimed_positions):
                cost += self._config.spread_penalty_m
            if best is None or (cost, node.id) < best[:2]:
                best = (cost, node.id, node)
        if best is None:  # unreachable: free is not empty
            return 'all_claimed'
        return ExplorationGoal(best[2].id, best[2].position, best[2].id, best[0])

    def _travel_costs(self) -> dict[str, float]:
        """Dijkstra along the IRM from the node nearest the robot, plus the gap to it."""
        position = self._position
        nodes = self._irm.nodes()
        if position is None or not nodes:
            return {}
        start = min(nodes, key=lambda n: (distance(position, n.position), n.id))
        dist = {start.id: distance(position, start.position)}
        heap = [(dist[start.id], start.id)]
        while heap:
            d, node_id = heapq.heappop(heap)
            if d > dist[node_id]:
                continue
            for other, cost in self._irm.neighbours(node_id).items():
                nd = d + cost
                if nd < dist.get(other, math.inf):
                    dist[other] = nd
                    heapq.heappush(heap, (nd, other))
        return dist

    def _travel_gap(self, position: Position) -> float:
        return math.inf if self._position is None else distance(self._position, position)

    def _frontier(self, node_id: str) -> IrmNode | None:
        try:
            node = self._irm.node(node_id)
        except CommsModelError:
            return None
        return node if node.type is IrmNodeType.FRONTIER else None

    def _refresh_claims(self) -> None:
        now = self._now()
        live: dict[str, tuple[str, float]] = {}
        for node in self._irm.nodes(IrmNodeType.FRONTIER):
            old = self._seen.get(node.id)
            live[node.id] = old if old is not None and old[0] == node.label else (node.label, now)
        self._seen = live
        self._answered = {key for key in self._answered if key[0] in live}
