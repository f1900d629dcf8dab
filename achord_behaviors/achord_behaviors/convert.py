"""Conversions between ROS messages and the behaviour cores (the only place that knows both)."""

from __future__ import annotations

import math
from typing import Collection, Mapping, Sequence

from achord_comms_model.convert import pose_position
from achord_comms_model.irm import IrmNodeType
from achord_msgs.msg import (BehaviorState as BehaviorStateMsg, BufferStatus, GoalProposal,
                             IrmNode as IrmNodeMsg)
from achord_msgs.srv import IrmUpdate
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseStamped

from achord_behaviors.checkpoints import Target
from achord_behaviors.exploration import Claim, ExplorationGoal
from achord_behaviors.goal_arbitration import Goal, GoalSource
from achord_behaviors.return_to_comms import BehaviorState, ReturnToComms, select_backlog

STATE_TO_MSG = {BehaviorState.EXPLORING: BehaviorStateMsg.STATE_EXPLORING,
                BehaviorState.RETURNING: BehaviorStateMsg.STATE_RETURNING,
                BehaviorState.WAITING: BehaviorStateMsg.STATE_WAITING}
SOURCE_OF_MSG = {GoalProposal.SOURCE_DROP_BACKTRACK: GoalSource.DROP_BACKTRACK,
                 GoalProposal.SOURCE_RETURN_TO_COMMS: GoalSource.RETURN_TO_COMMS,
                 GoalProposal.SOURCE_EXPLORATION: GoalSource.EXPLORATION}


# ----------------------------------------------------------------- inputs
def backlog_bytes(status: BufferStatus, destinations: Collection[str] = ()) -> int:
    """Return the backlog a BufferStatus reports towards `destinations` (empty: the total)."""
    entries = [(t.destination, int(t.queued_bytes)) for t in status.topics]
    return select_backlog(entries, int(status.total_bytes), destinations)


def position_of(msg: PoseStamped, frame_id: str) -> tuple[float, float, float]:
    """Return the position of a pose in `frame_id` (or no frame); CommsModelError otherwise."""
    return pose_position(msg, frame_id)


# ----------------------------------------------------------------- return to comms
def pose_at(position: Sequence[float]) -> Pose:
    """Return a pose at a position with the identity orientation."""
    pose = Pose()
    pose.position = Point(x=float(position[0]), y=float(position[1]), z=float(position[2]))
    pose.orientation.w = 1.0
    return pose


def behavior_state(machine: ReturnToComms, *, robot: str, stamp: Time,
                   frame_id: str) -> BehaviorStateMsg:
    """Return the behavior/state message of the machine as it is now."""
    target: Target | None = machine.target
    msg = BehaviorStateMsg(robot=robot, state=STATE_TO_MSG[machine.state],
                           reason=machine.reason.value if machine.reason else '',
                           episode=machine.episode, has_target=target is not None,
                           target_id=target.id if target is not None else '',
                           target_snr_db=target.snr_db if target is not None else math.nan,
                           backlog_bytes=machine.backlog_bytes or 0,
                           seconds_without_progress=machine.seconds_without_progress())
    if target is not None:
        msg.target_pose = pose_at(target.position)
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    return msg


def return_proposal(target: Target | None, *, stamp: Time, frame_id: str) -> GoalProposal:
    """Return the return-to-comms proposal: the target, or a withdrawal (None)."""
    msg = GoalProposal(source=GoalProposal.SOURCE_RETURN_TO_COMMS, active=target is not None)
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    if target is not None:
        msg.pose = pose_at(target.position)
        msg.label = target.id
    return msg


# ----------------------------------------------------------------- exploration
def exploration_proposal(goal: ExplorationGoal, *, stamp: Time, frame_id: str) -> GoalProposal:
    """Return the exploration proposal of a goal (label: frontier id or 'explored')."""
    msg = GoalProposal(source=GoalProposal.SOURCE_EXPLORATION, active=True,
                       pose=pose_at(goal.position), label=goal.label)
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    return msg


def claim_request(claim: Claim, robot_id: str) -> IrmUpdate.Request:
    """
    Return the irm/update request that writes our claim on a frontier.

    Empty origin and zero stamp: the IRM server writes the record now as its own (see the
    .srv), so the claim wins over what the server holds.
    """
    x, y, z = claim.position
    node = IrmNodeMsg(id=claim.frontier_id, type=int(IrmNodeType.FRONTIER),
                      position=Point(x=x, y=y, z=z), snr_db=math.nan, label=robot_id,
                      origin='', stamp=Time(sec=0, nanosec=0), deleted=False)
    return IrmUpdate.Request(nodes=[node], edges=[])


# ----------------------------------------------------------------- goal arbiter
def goal_from_proposal(msg: GoalProposal, received_s: float) -> Goal:
    """
    Return the goal of an active proposal, stamped with the LOCAL receipt time.

    The whole pose goes to navigation, so every number of it must be finite (ValueError).
    """
    p, q = msg.pose.position, msg.pose.orientation
    source = source_of(msg)
    if not all(math.isfinite(v) for v in (p.z, q.x, q.y, q.z, q.w)):
        raise ValueError(f'{source.value} goal: pose {(p.x, p.y, p.z)} orientation '
                         f'{(q.x, q.y, q.z, q.w)} is not finite (NaN or inf)')
    return Goal(source, float(p.x), float(p.y), received_s, msg.label)


def source_of(msg: GoalProposal) -> GoalSource:
    """Return the source of a proposal; ValueError when it is unknown."""
    source = SOURCE_OF_MSG.get(msg.source)
    if source is None:
        raise ValueError(f'unknown GoalProposal source {msg.source}')
    return source


def goal_message(proposal: GoalProposal, *, stamp: Time, default_frame_id: str) -> PoseStamped:
    """Return the navigation goal of a proposal, stamped now."""
    msg = PoseStamped(pose=proposal.pose)
    msg.header.stamp = stamp
    msg.header.frame_id = proposal.header.frame_id or default_frame_id
    return msg


# ----------------------------------------------------------------- diagnostics
def diagnostics(*, stamp: Time, name: str, hardware_id: str, level: bytes, message: str,
                values: Mapping[str, object]) -> DiagnosticArray:
    """Return a one-status DiagnosticArray with every value as text."""
    status = DiagnosticStatus(level=level, name=name, message=message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp
    return array
