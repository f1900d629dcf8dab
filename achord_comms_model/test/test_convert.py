"""Message conversions keep every field through CDR and reject bad records one by one."""

import math

from achord_comms_model import convert
from achord_comms_model.comms_class import CommsThresholds
from achord_comms_model.connectivity_map import GridSpec
from achord_comms_model.errors import (CommsModelError, InvalidPositionError,
                                       UnknownNodeTypeError)
from achord_comms_model.irm import IrmDelta, IrmEdge, IrmNode, IrmNodeType
from achord_comms_model.irm_recorder import DropKind
from achord_comms_model.mesh import Route
from achord_msgs.msg import (BottleneckSnr, BottleneckSnrArray as BottleneckSnrArrayMsg,
                             DropIntent, IrmDelta as IrmDeltaMsg, IrmNode as IrmNodeMsg,
                             LocalTopology, MeshNodeState)
from geometry_msgs.msg import Point, PoseStamped
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

T = CommsThresholds()


def test_irm_delta_survives_cdr_with_tombstones_and_nan_snr():
    stamp = 1_800_000_000 * 10**9 + 7
    nodes = (IrmNode('c1', IrmNodeType.COMMS_CHECKPOINT, (1.0, 2.0, 3.0), stamp, 'spot1', 21.5,
                     'near r1'),
             IrmNode('f1', IrmNodeType.FRONTIER, (0.0, 0.0, 0.0), 1, 'spot2', deleted=True))
    edges = (IrmEdge('f1', 'c1', 4.5, 9, 'spot1', traversable=False),)
    msg = convert.delta_to_msg(IrmDelta('spot1', 3, 9, nodes, edges), T,
                               convert.ns_to_time(0), 'map')
    back = convert.delta_from_msg(deserialize_message(serialize_message(msg), IrmDeltaMsg))
    assert back.rejections == []
    assert back.delta.edges == edges
    assert back.delta.nodes[0] == nodes[0]
    assert back.delta.nodes[1].deleted and math.isnan(back.delta.nodes[1].snr_db)
    assert msg.nodes[0].comms_class == IrmNodeMsg.COMMS_STRONG
    assert (back.delta.from_version, back.delta.to_version) == (3, 9)


def test_stamps_beyond_builtin_time_are_refused_not_truncated():
    with pytest.raises(CommsModelError, match='does not fit'):
        convert.ns_to_time(5 * 10**18)


def test_bad_records_in_a_delta_are_rejected_one_by_one():
    msg = IrmDeltaMsg(origin='spot9', nodes=[
        IrmNodeMsg(id='ok', type=IrmNodeMsg.TYPE_BREADCRUMB, origin='spot9'),
        IrmNodeMsg(id='bad_type', type=77, origin='spot9'),
        IrmNodeMsg(id='bad_pos', type=IrmNodeMsg.TYPE_FRONTIER, position=Point(x=math.nan))])
    out = convert.delta_from_msg(msg)
    assert [n.id for n in out.delta.nodes] == ['ok']
    assert out.rejections[0].startswith('UnknownNodeTypeError')
    assert out.rejections[1].startswith('InvalidPositionError')


def test_mesh_node_state_checks_kind_and_position():
    good = convert.mesh_node_from_msg(MeshNodeState(id='r1', kind=MeshNodeState.KIND_RADIO,
                                                    position=Point(x=1.0)))
    assert good.position == (1.0, 0.0, 0.0)
    with pytest.raises(UnknownNodeTypeError):
        convert.mesh_node_from_msg(MeshNodeState(id='r1', kind=0))
    with pytest.raises(InvalidPositionError):
        convert.mesh_node_from_msg(MeshNodeState(id='r1', kind=3, position=Point(y=math.inf)))
    removed = convert.mesh_node_from_msg(MeshNodeState(id='r1', kind=3, removed=True,
                                                       position=Point(y=math.nan)))
    assert removed.removed


def test_route_message_carries_hops_and_class():
    msg = convert.route_to_msg(Route('spot1', 12.0, ('spot1', 'r2', 'base'), (15.0, 12.0),
                                     (True, False)), T)
    assert msg.comms_class == BottleneckSnr.COMMS_WEAK
    assert msg.spectral_efficiency_bps_per_hz == pytest.approx(math.log2(1 + 10 ** 1.2))
    assert list(msg.link_measured) == [True, False]
    none = convert.route_to_msg(Route('spot1', -math.inf, (), (), ()), T)
    assert none.comms_class == BottleneckSnr.COMMS_NONE
    assert none.spectral_efficiency_bps_per_hz == 0.0


def test_occupancy_grid_is_row_major_from_the_origin():
    grid = GridSpec(-5.0, 10.0, 0.5, 3, 2)
    cells = np.array([[0, 1, 2], [50, 100, -1]], dtype=np.int8)
    msg = convert.occupancy_grid(grid, cells, frame_id='map', stamp=convert.ns_to_time(0))
    assert list(msg.data) == [0, 1, 2, 50, 100, -1]
    assert (msg.info.width, msg.info.height) == (3, 2)
    assert msg.info.origin.position.x == -5.0 and msg.info.origin.position.y == 10.0


def test_recorder_inputs_are_checked_and_radios_announced_as_mesh_states():
    pose = PoseStamped()
    pose.header.frame_id = 'map'
    pose.pose.position = Point(x=1.0, y=2.0)
    assert convert.pose_position(pose, 'map') == (1.0, 2.0, 0.0)
    pose.header.frame_id = 'odom'
    with pytest.raises(CommsModelError, match="'odom'"):
        convert.pose_position(pose, 'map')
    pose.header.frame_id = ''
    pose.pose.position.x = math.nan
    with pytest.raises(InvalidPositionError):
        convert.pose_position(pose, 'map')
    topology = LocalTopology(openings=[Point(x=3.0)], at_junction=True)
    assert convert.topology_from_msg(topology, 'map') == ([(3.0, 0.0, 0.0)], True)
    claim = convert.drop_claim_from_msg(
        DropIntent(robot='spot1', kind=3, position=Point(x=4.0), slot=255), 'map')
    assert claim.kind is DropKind.WITHDRAWN and claim.position == (4.0, 0.0, 0.0)
    with pytest.raises(CommsModelError, match='kind 7'):
        convert.drop_claim_from_msg(DropIntent(robot='spot1', kind=7), 'map')
    with pytest.raises(CommsModelError, match='empty robot'):
        convert.drop_claim_from_msg(DropIntent(kind=1), 'map')
    stamp = convert.ns_to_time(5)
    up = convert.radio_mesh_state('spot2/radio0', (1.0, 2.0, 0.0), frame_id='map', stamp=stamp)
    assert up.kind == up.KIND_RADIO and up.position.y == 2.0 and not up.removed
    gone = convert.radio_mesh_state('spot2/radio0', None, frame_id='map', stamp=stamp)
    assert gone.removed and gone.header.frame_id == 'map'
    snr = convert.bottleneck_by_robot(BottleneckSnrArrayMsg(robots=[
        BottleneckSnr(node_id='spot1', snr_db=-math.inf)]))
    assert snr == {'spot1': -math.inf}
