"""The IRM recorder's rules (breadcrumbs, checkpoints, frontiers, drop claims) and radios."""

import math

from achord_comms_model.errors import CommsModelError, InvalidPositionError
from achord_comms_model.irm import Irm, IrmNodeType, RADIO_NODE_PREFIX
from achord_comms_model.irm_recorder import (DropClaim, DropKind, frontier_id, IrmRecorder,
                                             JUNCTION_LABEL, NO_ROUTE_SNR_DB, RecorderConfig,
                                             SLOT_NONE)
from achord_comms_model.teammate_radios import TeammateRadios
import pytest

S = 1_000_000_000


class Clock:
    def __init__(self, t_s=1000.0):
        self.t_s = t_s

    def ns(self):
        return int(self.t_s * S)

    def s(self):
        return self.t_s


def _recorder(robot='spot1', irm=None, clock=None, **config):
    clock = clock or Clock()
    irm = irm or Irm(origin=robot, now_ns=clock.ns)
    return IrmRecorder(irm, robot_id=robot, config=RecorderConfig(**config),
                       now_s=clock.s), irm, clock


def _drive(rec, clock, xs, y=0.0, snr=None):
    for x in xs:
        clock.t_s += 0.1
        if snr is not None:
            rec.on_bottleneck({rec.robot_id: snr(x) if callable(snr) else snr})
        rec.on_pose((x, y))


def _ids(irm, node_type):
    return sorted(n.id for n in irm.nodes(node_type))


def _metres(start, stop, step=0.5):
    return [start + step * k for k in range(int(round((stop - start) / step)) + 1)]


def test_breadcrumbs_every_spacing_of_travel_chained_with_snr():
    rec, irm, clock = _recorder()
    _drive(rec, clock, _metres(0, 21), snr=lambda x: 30.0 - x)
    crumbs = irm.nodes(IrmNodeType.BREADCRUMB)
    assert sorted(n.position[0] for n in crumbs) == [0.0, 5.0, 10.0, 15.0, 20.0]
    assert irm.node('spot1/bc/2').snr_db == pytest.approx(20.0)
    assert irm.neighbours('spot1/bc/1') == {'spot1/bc/0': 5.0, 'spot1/bc/2': 5.0}
    # Standing still with pose jitter adds no travel.
    for k in range(200):
        rec.on_pose((21.0 + 0.05 * (k % 2), 0.0))
    assert len(irm.nodes(IrmNodeType.BREADCRUMB)) == 5


def test_unknown_or_stale_snr_is_nan_and_no_route_is_finite_none():
    rec, irm, clock = _recorder(fresh_for_s=2.0)
    rec.on_pose((0, 0))
    assert math.isnan(irm.node('spot1/bc/0').snr_db)
    rec.on_bottleneck({'spot1': -math.inf, 'spot2': 40.0})
    _drive(rec, clock, _metres(0.5, 5))
    assert irm.node('spot1/bc/1').snr_db == NO_ROUTE_SNR_DB
    clock.t_s += 10.0
    _drive(rec, clock, _metres(5.5, 10))
    assert math.isnan(irm.node('spot1/bc/2').snr_db)
    rec.on_bottleneck({'spot2': 10.0})
    assert rec.counters['bottleneck_without_this_robot'] == 1


def test_checkpoints_while_strong_every_spacing_and_none_when_weak():
    rec, irm, clock = _recorder()
    # Strong up to x = 40, weak beyond; checkpoints at 0, 15, 30 and none after.
    _drive(rec, clock, _metres(0, 80), snr=lambda x: 25.0 if x <= 40 else 5.0)
    cps = sorted(irm.nodes(IrmNodeType.COMMS_CHECKPOINT), key=lambda n: n.position[0])
    assert [n.position[0] for n in cps] == [0.0, 15.0, 30.0]
    assert all(n.snr_db == 25.0 and n.label == '' for n in cps)
    # Each hangs off the current breadcrumb.
    assert 'spot1/bc/3' in irm.neighbours('spot1/cp/1')
    # Back into strong comms after long travel: a checkpoint right away, where it is.
    _drive(rec, clock, [80.5], snr=30.0)
    assert irm.node('spot1/cp/3').position[0] == 80.0
    assert len(irm.nodes(IrmNodeType.COMMS_CHECKPOINT)) == 4


def _drive_heard(rec, clock, xs, *, age_s, snr=25.0, settle_s=0.0):
    # The bridge reports (here at every step) how long ago it heard the base.
    for x in xs:
        clock.t_s += 0.1
        rec.on_bottleneck({rec.robot_id: snr})
        rec.on_pose((x, 0.0))
        rec.on_base_link(age_s)
    if settle_s:
        clock.t_s += settle_s
        rec.on_bottleneck({rec.robot_id: snr})
        rec.on_base_link(age_s)


def _cp_xs(irm):
    return sorted(n.position[0] for n in irm.nodes(IrmNodeType.COMMS_CHECKPOINT))


def test_a_predicted_strong_route_the_bridge_cannot_use_records_no_checkpoint():
    # Past a corner the model still predicts 25 dB (radio to radio, from distance alone),
    # but the bridge hears nothing from the base: no checkpoint there, no route in the crumbs.
    rec, irm, clock = _recorder(fresh_for_s=10.0)
    rec.on_base_link(0.2)
    _drive_heard(rec, clock, _metres(0, 20), age_s=0.2, settle_s=1.5)
    assert _cp_xs(irm) == [0.0, 15.0]  # each written once the base was heard after it
    _drive_heard(rec, clock, _metres(20.5, 60), age_s=math.inf)
    assert _cp_xs(irm) == [0.0, 15.0]
    assert irm.node('spot1/bc/10').snr_db == NO_ROUTE_SNR_DB
    assert rec.counters['base_link_down_reports'] >= 1
    # The link is back: a checkpoint where the robot is, once heard again a second later.
    rec.on_base_link(0.2)
    assert _cp_xs(irm) == [0.0, 15.0]
    clock.t_s += 1.5
    rec.on_base_link(0.2)
    assert _cp_xs(irm) == [0.0, 15.0, 60.0]
    # A bridge that stopped reporting: unknown, not strong.
    clock.t_s += 11.0
    rec.on_bottleneck({'spot1': 25.0})
    assert math.isnan(rec.current_snr_db())


def test_a_strong_checkpoint_just_before_the_link_dies_is_never_written():
    # The link dies 0.5 s after a strong place: the bridge notices only later, and the
    # candidate is dropped instead of becoming the target of the next return to comms.
    rec, irm, clock = _recorder(fresh_for_s=10.0)
    rec.on_base_link(0.05)
    _drive_heard(rec, clock, _metres(0, 2), age_s=0.05, settle_s=1.5)
    assert _cp_xs(irm) == [0.0]
    _drive_heard(rec, clock, _metres(2.5, 15), age_s=0.05)  # the candidate at 15 m
    clock.t_s += 0.9
    rec.on_base_link(0.4)  # last heard 0.5 s after the candidate: not confirmed yet
    assert _cp_xs(irm) == [0.0]
    clock.t_s += 1.0
    rec.on_base_link(1.9)  # no longer heard
    assert _cp_xs(irm) == [0.0]
    assert rec.counters['checkpoints_unconfirmed'] == 1


def test_junction_first_reached_gets_a_checkpoint_and_labels():
    rec, irm, clock = _recorder()
    _drive(rec, clock, _metres(0, 9), snr=8.0)
    assert not irm.nodes(IrmNodeType.COMMS_CHECKPOINT)
    rec.on_topology([], at_junction=True)
    cp = irm.node('spot1/cp/0')
    assert cp.label == JUNCTION_LABEL and cp.snr_db == 8.0 and cp.position[0] == 9.0
    assert 'spot1/bc/1' in irm.neighbours('spot1/cp/0')
    _drive(rec, clock, _metres(9.5, 10.5), snr=8.0)
    assert irm.node('spot1/bc/2').label == JUNCTION_LABEL
    assert len(irm.nodes(IrmNodeType.COMMS_CHECKPOINT)) == 1  # same junction: not again
    rec.on_topology([], at_junction=False)
    _drive(rec, clock, _metres(11, 15), snr=8.0)
    assert irm.node('spot1/bc/3').label == ''
    # A teammate's junction checkpoint counts as reached already.
    irm.upsert_node('spot2/cp/7', IrmNodeType.COMMS_CHECKPOINT, (16, 0), label=JUNCTION_LABEL)
    rec.on_topology([], at_junction=True)
    assert len(irm.nodes(IrmNodeType.COMMS_CHECKPOINT)) == 2


def test_frontiers_from_openings_one_id_per_place_kept_labels_and_tombstones():
    rec, irm, clock = _recorder()
    rec.on_topology([(1, 1)], at_junction=False)
    assert rec.counters['topology_before_first_pose'] == 1 and not irm.nodes()
    _drive(rec, clock, _metres(0, 6))
    rec.on_topology([(30.4, 2.6), (math.nan, 1.0), (7.0, 1.0), (2.0, 0.0)], at_junction=False)
    fid = frontier_id(30.4, 2.6)
    assert fid == 'frontier/30_3'
    assert _ids(irm, IrmNodeType.FRONTIER) == [fid]  # (7, 1): at the robot; (2, 0): visited
    assert rec.counters['openings_rejected'] == 1
    assert rec.counters['frontiers_already_visited'] == 2
    assert 'spot1/bc/1' in irm.neighbours(fid)
    # A claim label survives re-seeing the opening, and nothing is rewritten.
    irm.upsert_node(fid, IrmNodeType.FRONTIER, (30.4, 2.6), label='spot2')
    version = irm.version
    rec.on_topology([(30.2, 3.1)], at_junction=False)
    assert irm.node(fid).label == 'spot2' and irm.version == version
    # Driving within the visit radius tombstones it; seeing it again never brings it back.
    _drive(rec, clock, _metres(6.5, 29), snr=None)
    assert _ids(irm, IrmNodeType.FRONTIER) == []
    assert irm.record(fid).deleted
    rec.on_topology([(30.4, 2.6)], at_junction=False)
    assert _ids(irm, IrmNodeType.FRONTIER) == []
    assert rec.counters['frontiers_tombstoned_seen'] == 1


def test_openings_near_a_teammates_breadcrumb_are_not_frontiers():
    rec, irm, clock = _recorder()
    irm.upsert_node('spot2/bc/4', IrmNodeType.BREADCRUMB, (20, 1))
    rec.on_pose((0, 0))
    rec.on_topology([(21, 2), (40, 0)], at_junction=False)
    assert _ids(irm, IrmNodeType.FRONTIER) == ['frontier/40_0']


def test_a_new_chain_joins_the_base_and_a_restart_does_not_overwrite_old_crumbs():
    clock = Clock()
    irm = Irm(origin='spot1', now_ns=clock.ns)
    irm.upsert_node('base', IrmNodeType.BASE, (0, 0))
    rec, _, _ = _recorder(irm=irm, clock=clock)
    _drive(rec, clock, _metres(2, 12))
    assert irm.neighbours('spot1/bc/0') == {'base': 2.0, 'spot1/bc/1': 5.0}
    restarted, _, _ = _recorder(irm=irm, clock=clock)
    restarted.on_pose((12.5, 0))
    assert irm.node('spot1/bc/0').position == (2.0, 0.0, 0.0)
    assert irm.node('spot1/bc/3').position == (12.5, 0.0, 0.0)
    assert 'spot1/bc/2' in irm.neighbours('spot1/bc/3')


def test_drop_claims_become_intent_radio_and_tombstones():
    rec, irm, clock = _recorder()
    rec.on_drop_claim(DropClaim('spot1', DropKind.INTENT, (40.0, 1.0, 0.0), SLOT_NONE))
    intent = irm.node('spot1/intent')
    assert intent.type is IrmNodeType.RADIO_DEPLOYMENT_INTENT and intent.label == 'spot1'
    rec.on_drop_claim(DropClaim('spot1', DropKind.DROPPED, (41.0, 1.0, 0.0), 2))
    assert irm.record('spot1/intent').deleted
    radio = irm.node(f'{RADIO_NODE_PREFIX}spot1/radio2')
    assert radio.type is IrmNodeType.DROPPED_RADIO and radio.label == 'spot1/radio2'
    assert radio.position == (41.0, 1.0, 0.0)
    rec.on_drop_claim(DropClaim('spot1', DropKind.INTENT, (60.0, 0.0, 0.0), SLOT_NONE))
    assert irm.node('spot1/intent').position[0] == 60.0
    rec.on_drop_claim(DropClaim('spot1', DropKind.WITHDRAWN, (60.0, 0.0, 0.0), SLOT_NONE))
    assert irm.record('spot1/intent').deleted
    with pytest.raises(CommsModelError, match='spot2'):
        rec.on_drop_claim(DropClaim('spot2', DropKind.INTENT, (1.0, 0.0, 0.0), SLOT_NONE))
    with pytest.raises(CommsModelError, match='slot'):
        rec.on_drop_claim(DropClaim('spot1', DropKind.DROPPED, (1.0, 0.0, 0.0), SLOT_NONE))
    with pytest.raises(InvalidPositionError):
        rec.on_pose((math.inf, 0))


def test_dropped_radio_is_not_a_node_when_radios_are_not_nodes():
    rec, irm, _ = _recorder(radios_as_nodes=False)
    rec.on_drop_claim(DropClaim('spot1', DropKind.INTENT, (1.0, 0.0, 0.0), SLOT_NONE))
    rec.on_drop_claim(DropClaim('spot1', DropKind.DROPPED, (1.0, 0.0, 0.0), 0))
    assert irm.nodes() == []


def test_recorder_config_refuses_nonsense():
    with pytest.raises(CommsModelError, match='visit_radius_m'):
        RecorderConfig(visit_radius_m=0.0)


def test_teammate_radios_announced_once_again_when_moved_and_removed():
    clock = Clock()
    mine = Irm(origin='spot1', now_ns=clock.ns)
    theirs = Irm(origin='spot2', now_ns=clock.ns)
    radios = TeammateRadios('spot1')
    theirs.upsert_node('radio:spot2/radio0', IrmNodeType.DROPPED_RADIO, (5, 0),
                       label='spot2/radio0')
    mine.upsert_node('radio:spot1/radio0', IrmNodeType.DROPPED_RADIO, (1, 0))

    def merge():
        delta = theirs.delta_since(0)
        mine.merge(delta)
        return radios.changes(mine, [n.id for n in delta.nodes] + ['radio:spot1/radio0'])
    assert merge() == [('spot2/radio0', (5.0, 0.0, 0.0))]
    assert merge() == []
    assert radios.is_echo('spot2/radio0', (5.0, 0.0, 0.0))
    assert not radios.is_echo('spot2/radio0', (6.0, 0.0, 0.0))
    clock.t_s += 1
    theirs.upsert_node('radio:spot2/radio0', IrmNodeType.DROPPED_RADIO, (6, 0),
                       label='spot2/radio0')
    assert merge() == [('spot2/radio0', (6.0, 0.0, 0.0))]
    clock.t_s += 1
    theirs.remove_node('radio:spot2/radio0')
    assert merge() == [('spot2/radio0', None)]
    assert merge() == []
    assert radios.is_echo('spot2/radio0', None)
