"""
rclpy shell of the NCDS: pose, bottleneck SNR and the IRM in; DROP frames, claims, goals out.

Teammates' intents and radios arrive as IRM nodes on `irm/delta` (from this robot's own IRM
server, which relays what teammates wrote); the node keeps a replica Irm that it only merges
into. Its own claims go out on `ncds/drop_claims`, which stays inside the robot: the IRM server
turns them into the IRM nodes teammates see.
"""

from __future__ import annotations

import queue
import random
import time
from typing import Any, Sequence

from achord_common.entrypoint import run_node
from achord_common.param_spec import ParameterError
from achord_common.params import accept_tunable, declare_all
from achord_common.qos import (GOAL_PROPOSALS, KEY, MISSION_CRITICAL, overriding_options,
                               STATUS, TIME_SENSITIVE)
from achord_comms_model.convert import delta_from_msg
from achord_comms_model.irm import Irm, IrmConfig
from achord_msgs.msg import (BottleneckSnrArray, DropIntent, GoalProposal, IrmDelta,
                             MeshNodeState, NcdsStatus)
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from achord_ncds import convert
from achord_ncds.config import build_config, NodeConfig, SIM_PORT, SPECS
from achord_ncds.deployment_coordination import ClaimKind
from achord_ncds.dispenser_protocol import Command, data_of, Frame, Reply, request, tag_of
from achord_ncds.drop_scheduler import (Action, Announce, BackOff, ClearGoal, DropScheduler,
                                        Exhausted, Phase, ProposeGoal, SendDrop)
from achord_ncds.drop_site import team_records, trail_sites
from achord_ncds.outstanding_drops import OutstandingDrops
from achord_ncds.pty_dispenser import PtyDispenser
from achord_ncds.serial_link import LinkError, SerialLink
from achord_ncds.simulated_dispenser import SimulatedDispenser
from achord_ncds.slots import result_of
from achord_ncds.steady_clock import SteadyClock

_STATUS_ATTEMPTS = 5
# The replica never writes, so a teammate's clock running ahead cannot freeze its writes: it
# takes records whatever their stamps (the IRM server applies the real skew limit).
_REPLICA_SKEW_S = 1e9


class NcdsDriverNode(Node):
    """Drives one dispenser: decides drops, talks to the device, shares claims."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('ncds_driver', **kwargs)
        self._config = config = build_config(declare_all(self, SPECS))
        self._irm = Irm(origin=f'{config.robot_id}/ncds', now_ns=self._now_ns,
                        config=IrmConfig(max_future_skew_s=_REPLICA_SKEW_S))
        # Durations (timers, claim window, pose age) are measured on monotonic time, or on
        # ROS time under sim time; a step longer than max_clock_step_s counts as that long.
        self._steady = SteadyClock(self._duration_source_s, max_step_s=config.max_clock_step_s)
        self._scheduler = DropScheduler(
            config.scheduler, config.robot_id, now=self._now_s, steady=self._steady,
            radios=[config.base_xy],
            trail=lambda x, y: trail_sites(self._irm, config.robot_id, x, y,
                                           config.scheduler.backtrack_range_m))
        self._replies: queue.SimpleQueue[Frame] = queue.SimpleQueue()
        self._counters = {'rejected_poses': 0, 'no_pose': 0, 'stale_pose': 0,
                          'no_own_bottleneck': 0, 'irm_deltas': 0, 'irm_rejected_records': 0,
                          'goal_proposals': 0,
                          'status_requests': 0, 'status_syncs': 0, 'sync_errors': 0,
                          'send_failures': 0, 'stale_replies': 0, 'bottleneck_samples': 0,
                          'link_down_samples': 0, 'echoed_requests': 0}
        self._pose: tuple[float, float, float] | None = None  # x_m, y_m, received at (s)
        self._next_tag = 0
        self._status_tag: int | None = None
        self._drops = OutstandingDrops()
        self._sim: PtyDispenser | None = None
        self._link = self._open_link()
        qos_options = overriding_options()
        self._claims_pub = self.create_publisher(DropIntent, 'ncds/drop_claims',
                                                 MISSION_CRITICAL,
                                                 qos_overriding_options=qos_options)
        self._mesh_pub = self.create_publisher(MeshNodeState, 'mesh/nodes', KEY,
                                               qos_overriding_options=qos_options)
        self._status_pub = self.create_publisher(NcdsStatus, 'ncds/status', STATUS,
                                                 qos_overriding_options=qos_options)
        self._goal_pub = self.create_publisher(GoalProposal, 'goals/proposals', GOAL_PROPOSALS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', STATUS)
        self.create_subscription(PoseStamped, 'pose', self._on_pose, TIME_SENSITIVE,
                                 qos_overriding_options=qos_options)
        self.create_subscription(BottleneckSnrArray, 'comms/bottleneck_snr',
                                 self._on_bottleneck, STATUS,
                                 qos_overriding_options=qos_options)
        self.create_subscription(IrmDelta, 'irm/delta', self._on_irm_delta, KEY,
                                 qos_overriding_options=qos_options)
        self.create_timer(config.tick_period_s, self._on_tick)
        self.create_timer(config.goal_period_s, self._on_goal_timer)
        self.create_timer(config.status_period_s, self._on_status_timer)
        # Learn which slots are already empty before the first drop decision.
        self._request_status()
        # Last: rclpy runs this callback for every parameter declared after it (the endpoints'
        # qos_overrides.*); accept_tunable ignores those, registering it last saves the calls.
        accept_tunable(self, SPECS, build_config, self._retune)

    def _retune(self, config: NodeConfig) -> None:
        """Take drop thresholds changed through the parameter services (the phase goes on)."""
        self._scheduler.retune(config.scheduler)
        self._config = config
        s = config.scheduler
        self.get_logger().info(
            f'retuned: drop_below_snr_db {s.drop_below_snr_db}, comms_floor_snr_db '
            f'{s.comms_floor_snr_db}, site_min_snr_db {s.site_min_snr_db}')

    @property
    def simulated_dispenser(self) -> PtyDispenser | None:
        """Return the in-process simulated dispenser (serial_port 'sim'), else None."""
        return self._sim

    def destroy_node(self) -> None:
        """Close the serial line (and the simulated device) with the node."""
        self._link.close()
        if self._sim is not None:
            self._sim.stop()
        super().destroy_node()

    def _open_link(self) -> SerialLink:
        config = self._config
        path = config.serial_port
        if path == SIM_PORT:
            device = SimulatedDispenser(rng=random.Random(config.sim_seed),
                                        slots=config.scheduler.slots,
                                        jam_probability=config.sim_jam_probability)
            self._sim = PtyDispenser(device)
            self._sim.start()
            path = self._sim.path
        link = SerialLink(path, baud=config.baud, on_frame=self._replies.put)
        try:
            link.open()
        except LinkError as error:
            if self._sim is not None:
                self._sim.stop()
            raise ParameterError(f"parameter 'serial_port' = {config.serial_port!r}: "
                                 f'{error}') from error
        link.start()
        return link

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _duration_source_s(self) -> float:
        clock = self.get_clock()
        if getattr(clock, 'ros_time_is_active', False):  # use_sim_time: the world's time
            return clock.now().nanoseconds * 1e-9
        return time.monotonic()

    def _now_ns(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    def _on_pose(self, msg: PoseStamped) -> None:
        try:
            x_m, y_m = convert.pose_xy(msg, self._config.frame_id)
        except ValueError as error:
            self._counters['rejected_poses'] += 1
            self.get_logger().warning(f'pose rejected: {error}', throttle_duration_sec=5.0)
            return
        try:
            actions = self._scheduler.observe_pose(x_m, y_m)
        except ValueError as error:
            self._counters['rejected_poses'] += 1
            self.get_logger().warning(f'pose rejected: {error}', throttle_duration_sec=5.0)
            return
        self._pose = (x_m, y_m, self._steady())  # a rejected pose leaves the last good one
        self._execute(actions)

    def _on_bottleneck(self, msg: BottleneckSnrArray) -> None:
        snr_db = convert.own_bottleneck_snr_db(msg, self._config.robot_id)
        if snr_db is None:
            self._counters['no_own_bottleneck'] += 1
            return
        if self._pose is None:
            self._counters['no_pose'] += 1
            return
        if not self._link.link_up:
            self._counters['link_down_samples'] += 1  # no drop is started without a dispenser
            return
        x_m, y_m, received_s = self._pose
        if self._steady() - received_s > self._config.pose_timeout_s:
            self._counters['stale_pose'] += 1
            self.get_logger().warning('pose is stale: no drop decision',
                                      throttle_duration_sec=5.0)
            return
        try:
            actions = self._scheduler.observe_link(x_m, y_m, snr_db)
        except ValueError as error:  # NaN SNR from a broken source
            self._counters['no_own_bottleneck'] += 1
            self.get_logger().warning(f'bottleneck SNR rejected: {error}',
                                      throttle_duration_sec=5.0)
            return
        self._counters['bottleneck_samples'] += 1
        self._execute(actions)

    def _on_irm_delta(self, msg: IrmDelta) -> None:
        converted = delta_from_msg(msg)
        self._counters['irm_deltas'] += 1
        if converted.rejections:
            self._counters['irm_rejected_records'] += len(converted.rejections)
            self.get_logger().warning(f'IRM records rejected: {converted.rejections[0]}',
                                      throttle_duration_sec=5.0)
        if self._irm.merge(converted.delta).applied:
            self._execute(self._scheduler.observe_team(
                team_records(self._irm, self._config.robot_id)))

    def _on_tick(self) -> None:
        while True:
            try:
                reply = self._replies.get_nowait()
            except queue.Empty:
                break
            if not isinstance(reply.code, Reply):
                # A request on the way in: the line echoes what the driver sends (half-duplex
                # adapter); with its tag it would pass for the answer.
                self._counters['echoed_requests'] += 1
                continue
            tag = tag_of(reply)
            if tag is not None and tag == self._status_tag and reply.code is Reply.OK:
                self._status_tag = None
                self._sync(data_of(reply))
            elif tag is not None and (answered := self._drops.answer(tag)) is not None:
                slot, current = answered
                if current and self._scheduler.phase is Phase.DROPPING:
                    self._execute(self._scheduler.on_result(reply.slot, result_of(reply)))
                elif reply.code is Reply.OK:
                    # Answered after it was given up: the radio fell all the same.
                    self._execute(self._scheduler.on_late_drop(slot))
                else:
                    self._counters['stale_replies'] += 1
            else:
                # Answer to a request already given up (timed out and retried), or noise
                # that happened to pass the CRC.
                self._counters['stale_replies'] += 1
        self._execute(self._scheduler.tick())

    def _sync(self, states: bytes) -> None:
        try:
            emptied = self._scheduler.slots.sync(list(states))
        except ValueError as error:
            self._counters['sync_errors'] += 1
            self.get_logger().error(f'dispenser STATUS: {error}', throttle_duration_sec=10.0)
            return
        self._counters['status_syncs'] += 1
        if emptied:
            self.get_logger().info(f'dispenser reports {emptied} slot(s) already empty')

    def _execute(self, actions: list[Action]) -> None:
        for action in actions:
            if isinstance(action, SendDrop):
                tag = self._take_tag()
                self._drops.sent(tag, action.slot)
                if not self._send(request(Command.DROP, tag=tag, slot=action.slot)):
                    self._drops.not_sent()
                    self._execute(self._scheduler.on_send_failed())
            elif isinstance(action, Announce):
                self._announce(action)
            elif isinstance(action, (ProposeGoal, ClearGoal)):
                self._publish_goal()
            elif isinstance(action, BackOff):
                self.get_logger().info(
                    f'giving way to {action.blocking.owner or "a radio"} at '
                    f'({action.blocking.x_m:.1f}, {action.blocking.y_m:.1f})',
                    throttle_duration_sec=5.0)
            elif isinstance(action, Exhausted):
                self.get_logger().warning('dispenser empty: exploring without drops')

    def _announce(self, action: Announce) -> None:
        claim, frame_id = action.claim, self._config.frame_id
        self._claims_pub.publish(convert.claim_to_msg(claim, frame_id=frame_id, slot=action.slot))
        if claim.kind is ClaimKind.DROPPED and action.slot is not None:
            self._mesh_pub.publish(convert.dropped_radio(
                claim, radio=convert.radio_id(self._config.robot_id, action.slot),
                frame_id=frame_id))
        self.get_logger().info(f'{claim.kind.name.lower()} drop at ({claim.x_m:.1f}, '
                               f'{claim.y_m:.1f})', throttle_duration_sec=1.0)

    def _publish_goal(self) -> None:
        """Publish the drop goal now (active), or its withdrawal (active=false)."""
        self._counters['goal_proposals'] += 1
        self._goal_pub.publish(convert.goal_proposal(
            self._scheduler.goal, now_s=self._now_s(), frame_id=self._config.frame_id))

    def _on_goal_timer(self) -> None:
        # Proposals expire at the arbiter: republish while the goal is wanted.
        if self._scheduler.goal is not None:
            self._publish_goal()

    def _take_tag(self) -> int:
        tag = self._next_tag
        self._next_tag = (tag + 1) % 256
        self._drops.forget(tag)  # a DROP given up 256 requests ago: its answer is lost
        return tag

    def _request_status(self) -> None:
        self._counters['status_requests'] += 1
        self._status_tag = self._take_tag()
        self._send(request(Command.STATUS, tag=self._status_tag))

    def _send(self, frame: Frame) -> bool:
        if not self._link.send(frame):
            self._counters['send_failures'] += 1
            self.get_logger().warning('serial line down: request not sent',
                                      throttle_duration_sec=5.0)
            return False
        return True

    def _on_status_timer(self) -> None:
        now = self._now_s()
        if self._counters['status_syncs'] == 0 and \
                self._counters['status_requests'] < _STATUS_ATTEMPTS:
            self._request_status()  # the first STATUS or its reply was lost on the line
        scheduler = self._scheduler
        slot_counts = scheduler.slots.counters
        self._status_pub.publish(convert.status_msg(
            now_s=now, robot=self._config.robot_id, phase=scheduler.phase,
            uses=scheduler.slots.uses, remaining=scheduler.slots.remaining,
            drops=scheduler.counters['drops'], jams=slot_counts['jammed'],
            timeouts=scheduler.counters['timeouts'], link_up=self._link.link_up,
            skipped_for_teammate=scheduler.counters['skipped_for_teammate'],
            backtracks=scheduler.counters['backtracks'], empty=scheduler.empty))
        if not self._link.link_up:
            level, message = DiagnosticStatus.ERROR, 'serial line to the dispenser is down'
        elif scheduler.empty:
            level, message = DiagnosticStatus.WARN, 'dispenser empty: exploring without drops'
        else:
            level, message = DiagnosticStatus.OK, scheduler.phase.value
        values: dict[str, object] = {
            'phase': scheduler.phase.value, 'remaining': scheduler.slots.remaining,
            **scheduler.counters, **scheduler.claim_counters,
            **{f'result_{k}': v for k, v in slot_counts.items()},
            **self._counters, **self._link.counters,
            **{f'parser_{k}': v for k, v in self._link.parser_counters.items()},
        }
        self._diag_pub.publish(convert.diagnostics(
            now_s=now, name=f'{self.get_fully_qualified_name()}: radio dispenser',
            hardware_id=self.get_namespace(), level=level, message=message, values=values))


def main(args: Sequence[str] | None = None) -> int:
    """Run the ncds_driver node."""
    return run_node(NcdsDriverNode, args)
