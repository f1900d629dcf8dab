"""
Where a returning robot goes: a strong-comms checkpoint of the IRM, found by travel distance.

A checkpoint is an IRM node where the bottleneck SNR to base was measured; only strong ones
(SNR >= T_C, the IRM's thresholds) are worth returning to, and the base is the last resort. The
IRM answers the two questions by travel distance along its graph, not straight lines, because a
checkpoint behind a wall is not near: the nearest strong checkpoint from the robot, and the
nearest strong checkpoint that is closer to base than one that did not drain the backlog.

Option `frontier_next_to_checkpoint` aims at the live frontier nearest to the chosen checkpoint
(within `frontier_radius_m`, straight line) instead of the checkpoint itself: the robot waits
where comms are still good and can resume exploring from there; without such a frontier it
aims at the checkpoint.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math
from typing import Sequence

from achord_comms_model.errors import CommsModelError
from achord_comms_model.geometry import as_position, distance, Position
from achord_comms_model.irm import Irm, IrmNode, IrmNodeType

BASE_ID = 'base'
"""Id of the base target when the IRM has no base node (the `base_position` parameter)."""


class TargetMode(enum.Enum):
    """What a returning robot aims at."""

    CHECKPOINT = 'checkpoint'
    FRONTIER_NEXT_TO_CHECKPOINT = 'frontier_next_to_checkpoint'

    @classmethod
    def parse(cls, text: str) -> 'TargetMode':
        """Read a mode from parameter text."""
        for member in cls:
            if member.value == text.strip().lower():
                return member
        allowed = ', '.join(m.value for m in cls)
        raise ValueError(f"unknown target mode '{text}' (expected one of: {allowed})")


@dataclass(frozen=True)
class Target:
    """Where the robot returns to, and which checkpoint that place stands for."""

    # IRM node id of the place (a checkpoint, a frontier next to one, or the base).
    id: str
    position: Position
    # The strong checkpoint the target stands for (== id unless a frontier is aimed at).
    checkpoint_id: str
    # Bottleneck SNR recorded at the checkpoint, in dB (inf for the base).
    snr_db: float
    # Travel distance from the robot to the checkpoint when chosen, in m (inf: unknown).
    distance_m: float = math.inf
    # True when the checkpoint is the base station (nothing is closer to base).
    at_base: bool = False
    # True when the target is a frontier next to the checkpoint.
    frontier: bool = False


class CheckpointFinder:
    """Answers the return-to-comms questions on an IRM (a replica the node keeps up to date)."""

    def __init__(self, irm: Irm, *, base_position: Sequence[float] = (0.0, 0.0, 0.0),
                 mode: TargetMode = TargetMode.CHECKPOINT,
                 frontier_radius_m: float = 10.0) -> None:
        self._irm = irm
        self._base_position = as_position(base_position, what='base_position')
        self._mode = mode
        self._frontier_radius_m = frontier_radius_m

    @property
    def irm(self) -> Irm:
        """Return the IRM the answers come from."""
        return self._irm

    def base(self) -> Target:
        """Return the base: the IRM's base node, or `base_position` when the IRM has none."""
        bases = sorted(self._irm.nodes(IrmNodeType.BASE), key=lambda n: n.id)
        if bases:
            return self._target(bases[0], math.inf)
        return Target(BASE_ID, self._base_position, BASE_ID, math.inf, math.inf, at_base=True)

    def nearest(self, position: Sequence[float]) -> Target:
        """Return the strong checkpoint nearest the robot by travel (the base when none)."""
        try:
            found = self._irm.nearest_strong_checkpoint(position=position)
        except CommsModelError:
            found = None
        target = self.base() if found is None else self._target(found.node, found.distance_m)
        return self._with_frontier(target)

    def closer_to_base(self, checkpoint_id: str) -> Target:
        """Return the strong checkpoint nearest `checkpoint_id` that is closer to base."""
        try:
            found = self._irm.strong_checkpoint_closer_to_base(checkpoint_id)
        except CommsModelError:
            # The checkpoint is gone, or the IRM has no base node to measure from.
            found = None
        target = self.base() if found is None else self._target(found.node, found.distance_m)
        return self._with_frontier(target)

    def checkpoint_of(self, target: Target) -> Target | None:
        """Return the checkpoint a frontier target stands for, if it is still a live strong one."""
        if target.at_base:
            base = self.base()
            return base if base.checkpoint_id == target.checkpoint_id else None
        node = self._live(target.checkpoint_id)
        if node is None or not self._strong(node):
            return None
        return self._target(node, target.distance_m)

    def is_live(self, target: Target) -> bool:
        """Return whether the target still exists (and, for a checkpoint, is still strong)."""
        if target.frontier:
            node = self._live(target.id)
            return node is not None and node.type is IrmNodeType.FRONTIER
        if target.at_base:
            return self.base().id == target.id
        node = self._live(target.id)
        return node is not None and self._strong(node)

    def _target(self, node: IrmNode, distance_m: float) -> Target:
        at_base = node.type is IrmNodeType.BASE
        snr = math.inf if at_base else node.snr_db
        return Target(node.id, node.position, node.id, snr, distance_m, at_base=at_base)

    def _with_frontier(self, target: Target) -> Target:
        if self._mode is not TargetMode.FRONTIER_NEXT_TO_CHECKPOINT:
            return target
        best: tuple[float, str, IrmNode] | None = None
        for node in self._irm.nodes(IrmNodeType.FRONTIER):
            gap = distance(node.position, target.position)
            if gap <= self._frontier_radius_m and (best is None or (gap, node.id) < best[:2]):
                best = (gap, node.id, node)
        if best is None:
            return target
        node = best[2]
        return Target(node.id, node.position, target.checkpoint_id, target.snr_db,
                      target.distance_m, at_base=target.at_base, frontier=True)

    def _live(self, node_id: str) -> IrmNode | None:
        try:
            return self._irm.node(node_id)
        except CommsModelError:
            return None

    def _strong(self, node: IrmNode) -> bool:
        if node.type is IrmNodeType.BASE:
            return True
        return node.type is IrmNodeType.COMMS_CHECKPOINT and \
            node.snr_db >= self._irm.config.thresholds.strong_snr_db
