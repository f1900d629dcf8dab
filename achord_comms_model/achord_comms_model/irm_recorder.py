"""
The IRM recorder: what a robot writes into its own IRM while it drives.

Robots need a map of where they have been (breadcrumbs), where comms were strong (checkpoints,
the targets of return-to-comms), where the tunnel goes on (frontiers) and who intends to drop a
radio where (intents, radios), shared with the team through IRM deltas. This core turns the
robot's inputs (pose, its bottleneck SNR, the local topology seen by perception, its NCDS drop
claims) into those records. It holds no rclpy: the irm_server node feeds it, and the clock is
injected so the rules are tested with plain pytest.

Rules (ids are unique across the team, see the README):
- breadcrumb `<robot>/bc/<n>` at the first pose and every `breadcrumb_spacing_m` of travel,
  snr_db = the robot's bottleneck SNR (NaN if unknown or stale), edge to the previous one
  (cost = metres travelled); label `junction` when recorded at a junction. The first one of a
  run joins the nearest base / breadcrumb / checkpoint within `join_radius_m`.
- the bottleneck SNR counts only while the robot's bridge says its link to base works
  (`on_base_link`: heard within `base_heard_within_s`): the comms model predicts links it
  cannot measure (radio to radio) from distance alone, and behind a corner that prediction
  says strong where no datagram passes.
  Once the bridge has reported, a base link it calls down is no route (-inf), and a report
  older than `fresh_for_s` makes the SNR unknown (NaN); a robot whose bridge never reported
  keeps the model's SNR. A strong checkpoint is then written only once the bridge heard the
  base `checkpoint_confirm_s` after the robot stood there (a link that dies on the way out
  is noticed seconds late, and the last checkpoint before it is the one a returning robot
  picks); if the bridge stops hearing the base first, the candidate is dropped.
- checkpoint `<robot>/cp/<n>` when strong (SNR >= T_C) and no checkpoint was recorded yet or
  `checkpoint_spacing_m` was travelled since the last strong one, and at every junction first
  reached (no junction checkpoint within `visit_radius_m` yet), label `junction` there; edge
  to the current breadcrumb.
- frontier `frontier/<round(x)>_<round(y)>` per opening seen, edge to the current breadcrumb,
  unless the id is held already (live: kept as it is, with its claim label; tombstoned: never
  again) or the opening lies within `visit_radius_m` of the robot or of any breadcrumb in the
  IRM (teammates' too). Tombstoned when this robot comes within `visit_radius_m`.
- drop claims: intent `<robot>/intent` (label robot, position); dropped: intent tombstoned and
  the radio written through `irm.write_radio` (when radios are nodes); withdrawn: tombstoned.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
import enum
import math
from typing import Callable, Iterable, Mapping, Sequence

from achord_comms_model.errors import CommsModelError, InvalidPositionError
from achord_comms_model.geometry import as_position, distance, Position
from achord_comms_model.irm import Irm, IrmNodeType, NodeId, write_radio

JUNCTION_LABEL = 'junction'
# IRM SNRs are NaN or finite: no route at all (-inf) is recorded as this, classed "none".
NO_ROUTE_SNR_DB = -100.0
# ... and an unbounded SNR (+inf) as this.
MAX_RECORDED_SNR_DB = 100.0
# Travel is counted in steps of at least this much, so pose jitter of a robot standing still
# adds no distance (and no breadcrumbs).
TRAVEL_STEP_M = 0.25
# DropIntent.SLOT_NONE: a claim without a dispenser slot.
SLOT_NONE = 255
# Node types a new breadcrumb chain may join (places a robot can drive to).
_JOINABLE = (IrmNodeType.BASE, IrmNodeType.BREADCRUMB, IrmNodeType.COMMS_CHECKPOINT)


class DropKind(enum.IntEnum):
    """Values equal achord_msgs/DropIntent.KIND_*."""

    INTENT = 1
    DROPPED = 2
    WITHDRAWN = 3


def frontier_id(x: float, y: float) -> NodeId:
    """Return the team-wide id of an opening: the same place seen by two robots is one node."""
    return f'frontier/{round(x)}_{round(y)}'


def intent_id(robot: str) -> NodeId:
    """Return the id of a robot's (single) radio-deployment intent."""
    return f'{robot}/intent'


def radio_id(robot: str, slot: int) -> str:
    """Return the mesh id of the radio a robot dropped from a dispenser slot."""
    return f'{robot}/radio{slot}'


def recordable_snr(snr_db: float) -> float:
    """Return an SNR as an IRM node can hold it (NaN stays unknown, infinities are clamped)."""
    if math.isnan(snr_db):
        return math.nan
    return min(max(snr_db, NO_ROUTE_SNR_DB), MAX_RECORDED_SNR_DB)


@dataclass(frozen=True)
class RecorderConfig:
    """How densely the recorder writes, and when inputs are too old to use."""

    breadcrumb_spacing_m: float = 5.0
    checkpoint_spacing_m: float = 15.0
    visit_radius_m: float = 3.0
    join_radius_m: float = 10.0
    # A bottleneck SNR or topology older than this is unknown, in s.
    fresh_for_s: float = 5.0
    # The SNR counts only while the bridge heard the base this recently, in s.
    base_heard_within_s: float = 1.0
    # A strong checkpoint waits until the base is heard this long after it, in s.
    checkpoint_confirm_s: float = 1.0
    strong_snr_db: float = 20.0
    radios_as_nodes: bool = True

    def __post_init__(self) -> None:
        for name in ('breadcrumb_spacing_m', 'checkpoint_spacing_m', 'visit_radius_m',
                     'fresh_for_s', 'base_heard_within_s', 'checkpoint_confirm_s'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise CommsModelError(f'{name} = {value} must be finite and > 0')
        if not (math.isfinite(self.join_radius_m) and self.join_radius_m >= 0):
            raise CommsModelError(f'join_radius_m = {self.join_radius_m} must be >= 0')
        if not math.isfinite(self.strong_snr_db):
            raise CommsModelError(f'strong_snr_db = {self.strong_snr_db} must be finite')


@dataclass(frozen=True)
class DropClaim:
    """One claim of the robot's NCDS (achord_msgs/DropIntent, checked)."""

    robot: str
    kind: DropKind
    position: Position
    slot: int


class IrmRecorder:
    """Writes one robot's breadcrumbs, checkpoints, frontiers and drop claims into its IRM."""

    def __init__(self, irm: Irm, *, robot_id: str, config: RecorderConfig,
                 now_s: Callable[[], float]) -> None:
        if not robot_id:
            raise CommsModelError('recorder robot id must not be empty')
        self.irm = irm
        self.robot_id = robot_id
        self.config = config
        self._now_s = now_s
        self.counters: Counter[str] = Counter()
        self._position: Position | None = None
        self._anchor: Position | None = None
        self._since_breadcrumb_m = 0.0
        self._since_checkpoint_m = 0.0
        self._breadcrumb: tuple[NodeId, Position] | None = None
        self._strong_checkpoints = 0
        self._next = {'bc': 0, 'cp': 0}
        self._snr_db = math.nan
        self._snr_at_s = -math.inf
        self._junction = False
        self._junction_at_s = -math.inf
        self._base_link: bool | None = None
        self._base_link_at_s = -math.inf
        # A strong checkpoint waiting for the base to be heard after it (module doc).
        self._candidate: tuple[float, Position, float, NodeId, Position] | None = None

    @property
    def position(self) -> Position | None:
        """Return the latest pose taken (None before the first)."""
        return self._position

    # ----------------------------------------------------------------- inputs
    def on_pose(self, position: Sequence[float]) -> None:
        """Take the robot's position: travel, breadcrumbs, checkpoints, visited frontiers."""
        pos = as_position(position, what='pose')
        if self._anchor is None:
            self._position = self._anchor = pos
            self._record_breadcrumb(pos, travelled_m=0.0)
        else:
            step = distance(self._anchor, pos)
            if step >= TRAVEL_STEP_M:
                self._since_breadcrumb_m += step
                self._since_checkpoint_m += step
                self._anchor = pos
            self._position = pos
            if self._since_breadcrumb_m >= self.config.breadcrumb_spacing_m:
                self._record_breadcrumb(pos, travelled_m=self._since_breadcrumb_m)
        self._maybe_checkpoint()
        self._visit_frontiers(pos)

    def on_bottleneck(self, snr_by_robot: Mapping[str, float]) -> None:
        """Take a comms model's bottleneck SNRs (by mesh id); this robot's entry is used."""
        snr = snr_by_robot.get(self.robot_id)
        if snr is None:
            self.counters['bottleneck_without_this_robot'] += 1
            return
        self._snr_db = float(snr)
        self._snr_at_s = self._now_s()
        if self._position is not None:
            self._maybe_checkpoint()

    def on_base_link(self, heard_age_s: float) -> None:
        """Take how long ago the robot's bridge last heard the base (inf: unreachable)."""
        was = self._base_link
        connected = heard_age_s <= self.config.base_heard_within_s
        now = self._now_s()
        self._base_link = connected
        self._base_link_at_s = now
        if not connected:
            self.counters['base_link_down_reports'] += 1
        if self._candidate is not None:
            if not connected:
                self._candidate = None
                self.counters['checkpoints_unconfirmed'] += 1
            elif now - heard_age_s >= self._candidate[0] + self.config.checkpoint_confirm_s:
                self._write_checkpoint(*self._candidate[1:], label='')
        if was is False and connected and self._position is not None:
            self._maybe_checkpoint()

    def on_topology(self, openings: Iterable[Sequence[float]], at_junction: bool) -> None:
        """Take what perception sees: openings become frontiers; a junction, a checkpoint."""
        self._junction = bool(at_junction)
        self._junction_at_s = self._now_s()
        if self._position is None or self._breadcrumb is None:
            self.counters['topology_before_first_pose'] += 1
            return
        for opening in openings:
            try:
                pos = as_position(opening, what='opening')
            except InvalidPositionError:
                self.counters['openings_rejected'] += 1
                continue
            self._add_frontier(pos)
        self._maybe_checkpoint()

    def on_drop_claim(self, claim: DropClaim) -> None:
        """Record the NCDS's intent, dropped radio or withdrawal (this robot's claims only)."""
        if claim.robot != self.robot_id:
            raise CommsModelError(
                f"drop claim of robot '{claim.robot}' reached the IRM server of "
                f"'{self.robot_id}' (ncds/drop_claims stays inside one robot)")
        intent = intent_id(claim.robot)
        if claim.kind is DropKind.INTENT:
            self.irm.upsert_node(intent, IrmNodeType.RADIO_DEPLOYMENT_INTENT, claim.position,
                                 label=claim.robot)
            self.counters['intents_recorded'] += 1
            return
        if claim.kind is DropKind.DROPPED and not 0 <= claim.slot < SLOT_NONE:
            raise CommsModelError(f'dropped-radio claim with slot {claim.slot} (needs 0..254)')
        self._withdraw(intent)
        if claim.kind is DropKind.DROPPED:
            if self.config.radios_as_nodes:
                write_radio(self.irm, radio_id(claim.robot, claim.slot), claim.position)
            self.counters['radios_recorded'] += 1
        else:
            self.counters['intents_withdrawn'] += 1

    # ----------------------------------------------------------------- rules
    def _fresh(self, at_s: float) -> bool:
        return self._now_s() - at_s <= self.config.fresh_for_s

    def current_snr_db(self) -> float:
        """Return this robot's bottleneck SNR: NaN when unknown or stale, -inf with no link."""
        if not self._fresh(self._snr_at_s):
            return math.nan
        if self._base_link is None:
            return self._snr_db
        if not self._fresh(self._base_link_at_s):
            return math.nan
        return self._snr_db if self._base_link else -math.inf

    def at_junction(self) -> bool:
        """Return whether the latest (fresh) topology says the robot stands at a junction."""
        return self._junction and self._fresh(self._junction_at_s)

    def _label(self) -> str:
        return JUNCTION_LABEL if self.at_junction() else ''

    def _new_id(self, kind: str) -> NodeId:
        """Return the next unused `<robot>/<kind>/<n>` (a restarted server does not overwrite)."""
        n = self._next[kind]
        while self.irm.record(f'{self.robot_id}/{kind}/{n}') is not None:
            n += 1
        self._next[kind] = n + 1
        return f'{self.robot_id}/{kind}/{n}'

    def _record_breadcrumb(self, pos: Position, *, travelled_m: float) -> None:
        node_id = self._new_id('bc')
        previous = self._breadcrumb
        join = self._join_target(pos) if previous is None else previous
        self.irm.upsert_node(node_id, IrmNodeType.BREADCRUMB, pos,
                             snr_db=recordable_snr(self.current_snr_db()), label=self._label())
        if join is not None:
            cost = max(travelled_m, distance(join[1], pos))
            self.irm.upsert_edge(join[0], node_id, cost_m=cost)
        self._breadcrumb = (node_id, pos)
        self._since_breadcrumb_m = 0.0
        self.counters['breadcrumbs_recorded'] += 1

    def _join_target(self, pos: Position) -> tuple[NodeId, Position] | None:
        """Return the nearest place a new breadcrumb chain joins (base, crumb, checkpoint)."""
        if self.config.join_radius_m <= 0:
            return None
        near = [n for n in self.irm.nodes_within(pos, self.config.join_radius_m)
                if n.type in _JOINABLE]
        if not near:
            return None
        best = min(near, key=lambda n: (distance(n.position, pos), n.id))
        return best.id, best.position

    def _maybe_checkpoint(self) -> None:
        pos, crumb = self._position, self._breadcrumb
        if pos is None or crumb is None:
            return
        snr = self.current_snr_db()
        strong = snr >= self.config.strong_snr_db
        junction = self.at_junction() and not any(
            n.label == JUNCTION_LABEL for n in self.irm.nodes_within(
                pos, self.config.visit_radius_m, IrmNodeType.COMMS_CHECKPOINT))
        spaced = strong and (self._strong_checkpoints == 0 or
                             self._since_checkpoint_m >= self.config.checkpoint_spacing_m)
        if not (junction or spaced):
            return
        if strong:
            self._strong_checkpoints += 1
            self._since_checkpoint_m = 0.0
        if junction:
            self.counters['junction_checkpoints_recorded'] += 1
        elif self._base_link is not None:
            # Strong by the model and heard now: written once heard again a little later.
            if self._candidate is None:
                self._candidate = (self._now_s(), pos, snr, crumb[0], crumb[1])
            return
        self._write_checkpoint(pos, snr, crumb[0], crumb[1], label=self._label())

    def _write_checkpoint(self, pos: Position, snr: float, crumb_id: NodeId,
                          crumb_pos: Position, *, label: str) -> None:
        self._candidate = None
        node_id = self._new_id('cp')
        self.irm.upsert_node(node_id, IrmNodeType.COMMS_CHECKPOINT, pos,
                             snr_db=recordable_snr(snr), label=label)
        self.irm.upsert_edge(crumb_id, node_id, cost_m=distance(crumb_pos, pos))
        self.counters['checkpoints_recorded'] += 1

    def _add_frontier(self, pos: Position) -> None:
        node_id = frontier_id(pos[0], pos[1])
        held = self.irm.record(node_id)
        if held is not None:
            # Live: keep it as it is (position, claim label); tombstoned: explored for good.
            self.counters['frontiers_tombstoned_seen' if held.deleted
                          else 'frontiers_seen_again'] += 1
            return
        assert self._position is not None and self._breadcrumb is not None
        radius = self.config.visit_radius_m
        if distance(pos, self._position) <= radius or self.irm.nodes_within(
                pos, radius, IrmNodeType.BREADCRUMB):
            self.counters['frontiers_already_visited'] += 1
            return
        self.irm.upsert_node(node_id, IrmNodeType.FRONTIER, pos)
        crumb_id, crumb_pos = self._breadcrumb
        self.irm.upsert_edge(crumb_id, node_id, cost_m=distance(crumb_pos, pos))
        self.counters['frontiers_recorded'] += 1

    def _visit_frontiers(self, pos: Position) -> None:
        for node in self.irm.nodes_within(pos, self.config.visit_radius_m,
                                          IrmNodeType.FRONTIER):
            self.irm.remove_node(node.id)
            self.counters['frontiers_visited'] += 1

    def _withdraw(self, intent: NodeId) -> None:
        held = self.irm.record(intent)
        if held is not None and not held.deleted:
            self.irm.remove_node(intent)
