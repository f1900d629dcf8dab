"""Conversions between ROS messages and the NCDS cores (the only place that knows both)."""

from __future__ import annotations

import math
from typing import Mapping

from achord_msgs.msg import (BottleneckSnrArray, DropIntent, GoalProposal, MeshNodeState,
                             NcdsStatus)
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped

from achord_ncds.deployment_coordination import ClaimKind, DropClaim
from achord_ncds.drop_scheduler import Phase, ProposeGoal, radio_id
from achord_ncds.slots import SlotUse

__all__ = ['PHASE_TO_MSG', 'claim_to_msg', 'diagnostics', 'dropped_radio', 'goal_proposal',
           'own_bottleneck_snr_db', 'pose_xy', 'radio_id', 'seconds', 'stamp', 'status_msg']

_KIND_TO_MSG = {ClaimKind.INTENT: DropIntent.KIND_INTENT,
                ClaimKind.DROPPED: DropIntent.KIND_DROPPED,
                ClaimKind.WITHDRAWN: DropIntent.KIND_WITHDRAWN}
_SLOT_USE_TO_MSG = {SlotUse.LOADED: NcdsStatus.SLOT_LOADED, SlotUse.USED: NcdsStatus.SLOT_USED,
                    SlotUse.JAMMED: NcdsStatus.SLOT_JAMMED, SlotUse.EMPTY: NcdsStatus.SLOT_EMPTY,
                    SlotUse.FAILED: NcdsStatus.SLOT_FAILED}
PHASE_TO_MSG = {Phase.IDLE: NcdsStatus.PHASE_IDLE,
                Phase.BACKTRACKING: NcdsStatus.PHASE_BACKTRACKING,
                Phase.ANNOUNCED: NcdsStatus.PHASE_ANNOUNCED,
                Phase.DROPPING: NcdsStatus.PHASE_DROPPING,
                Phase.BACKOFF: NcdsStatus.PHASE_BACKOFF,
                Phase.EXHAUSTED: NcdsStatus.PHASE_EXHAUSTED}


def seconds(stamp: Time) -> float:
    """Return a message stamp in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp(seconds_: float) -> Time:
    """Return seconds as a message stamp."""
    sec = math.floor(seconds_)
    return Time(sec=int(sec), nanosec=min(int(round((seconds_ - sec) * 1e9)), 999_999_999))


def claim_to_msg(claim: DropClaim, *, frame_id: str, slot: int | None = None) -> DropIntent:
    """Return the DropIntent announcing a claim."""
    msg = DropIntent(robot=claim.robot, kind=_KIND_TO_MSG[claim.kind],
                     slot=DropIntent.SLOT_NONE if slot is None else slot)
    msg.header.stamp = stamp(claim.stamp_s)
    msg.header.frame_id = frame_id
    msg.position.x, msg.position.y = claim.x_m, claim.y_m
    return msg


def own_bottleneck_snr_db(msg: BottleneckSnrArray, robot_id: str) -> float | None:
    """Return this robot's bottleneck SNR from the comms model's array (None when absent)."""
    for entry in msg.robots:
        if entry.node_id == robot_id:
            return float(entry.snr_db)
    return None


def pose_xy(msg: PoseStamped, frame_id: str) -> tuple[float, float]:
    """Return (x_m, y_m) of a pose; raise ValueError when it is in another frame."""
    if msg.header.frame_id and msg.header.frame_id != frame_id:
        raise ValueError(f"pose in frame '{msg.header.frame_id}', expected '{frame_id}'")
    return msg.pose.position.x, msg.pose.position.y


def dropped_radio(claim: DropClaim, *, radio: str, frame_id: str) -> MeshNodeState:
    """Return the mesh/nodes message announcing a dropped radio to the comms model."""
    msg = MeshNodeState(id=radio, kind=MeshNodeState.KIND_RADIO, tx_power_dbm=math.nan,
                        noise_dbm=math.nan, removed=False)
    msg.header.stamp = stamp(claim.stamp_s)
    msg.header.frame_id = frame_id
    msg.position.x, msg.position.y = claim.x_m, claim.y_m
    return msg


def status_msg(*, now_s: float, robot: str, phase: Phase, uses: tuple[SlotUse, ...],
               remaining: int, drops: int, jams: int, timeouts: int, link_up: bool,
               skipped_for_teammate: int, backtracks: int, empty: bool) -> NcdsStatus:
    """Return the ncds/status message."""
    msg = NcdsStatus(robot=robot, phase=PHASE_TO_MSG[phase],
                     slots=[_SLOT_USE_TO_MSG[u] for u in uses], remaining=remaining,
                     drops=drops, jams=jams, timeouts=timeouts, link_up=link_up,
                     skipped_for_teammate=skipped_for_teammate, backtracks=backtracks,
                     empty=empty)
    msg.header.stamp = stamp(now_s)
    return msg


def goal_proposal(goal: ProposeGoal | None, *, now_s: float, frame_id: str) -> GoalProposal:
    """Return the goals/proposals message for the drop goal (None: withdrawn, active=false)."""
    msg = GoalProposal(source=GoalProposal.SOURCE_DROP_BACKTRACK, active=goal is not None)
    msg.header.stamp = stamp(now_s)
    msg.header.frame_id = frame_id
    msg.pose.orientation.w = 1.0
    if goal is not None:
        msg.pose.position.x, msg.pose.position.y = goal.x_m, goal.y_m
        msg.label = goal.label
    return msg


def diagnostics(*, now_s: float, name: str, hardware_id: str, level: bytes, message: str,
                values: Mapping[str, object]) -> DiagnosticArray:
    """Return a one-status DiagnosticArray with every value as text."""
    status = DiagnosticStatus(level=level, name=name, message=message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp(now_s)
    return array
