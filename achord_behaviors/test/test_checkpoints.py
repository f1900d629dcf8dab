"""Where to return on the IRM: the nearest strong checkpoint by travel, then closer to base."""

import math

from achord_behaviors.checkpoints import BASE_ID, CheckpointFinder, Target, TargetMode
from behaviors_testing import corridor, CP, frontier
import pytest


def test_exactly_t_c_is_strong_and_just_below_is_not():
    irm = corridor()
    irm.upsert_node('edge', CP, (139.0, 0.0, 0.0), snr_db=20.0)
    irm.upsert_edge('edge', 'bc/end')
    finder = CheckpointFinder(irm)
    assert finder.nearest((140.0, 0.0)).id == 'edge'
    irm.upsert_node('edge', CP, (139.0, 0.0, 0.0), snr_db=19.99)
    assert finder.nearest((140.0, 0.0)).id == 'far'


def test_first_target_is_the_strong_checkpoint_nearest_by_travel_not_by_straight_line():
    irm = corridor()
    # 'shortcut' is 3 m away in a straight line but 200 m away along the IRM.
    irm.upsert_node('shortcut', CP, (140.0, 3.0, 0.0), snr_db=40.0)
    irm.upsert_edge('shortcut', 'base', cost_m=200.0)
    target = CheckpointFinder(irm).nearest((140.0, 0.0))
    # weak (12 dB) is nearer but not strong; far is 20 m of travel away.
    assert (target.id, target.checkpoint_id, target.distance_m) == ('far', 'far', 20.0)
    assert target.snr_db == 25.0 and not target.at_base and not target.frontier


def test_without_strong_checkpoints_the_base_node_is_the_target():
    irm = corridor()
    for name in ('near', 'mid', 'far'):
        irm.remove_node(name)
    target = CheckpointFinder(irm).nearest((140.0, 0.0))
    assert target.id == 'base' and target.at_base and target.snr_db == math.inf


def test_without_a_base_node_the_base_position_parameter_is_used():
    irm = corridor(with_base=False)
    for name in ('near', 'mid', 'far'):
        irm.remove_node(name)
    target = CheckpointFinder(irm, base_position=(-5.0, 2.0)).nearest((140.0, 0.0))
    assert target == Target(BASE_ID, (-5.0, 2.0, 0.0), BASE_ID, math.inf, math.inf,
                            at_base=True)


def test_empty_irm_targets_the_base():
    irm = corridor(with_base=False)
    for node in irm.nodes():
        irm.remove_node(node.id)
    assert CheckpointFinder(irm).nearest((1.0, 1.0)).id == BASE_ID


def test_closer_to_base_takes_one_step_not_the_closest():
    finder = CheckpointFinder(corridor())
    assert finder.closer_to_base('far').id == 'mid'
    assert finder.closer_to_base('mid').id == 'near'
    assert finder.closer_to_base('near').id == 'base'


def test_closer_to_base_of_a_gone_checkpoint_or_without_a_base_node_is_the_base():
    irm = corridor(with_base=False)
    finder = CheckpointFinder(irm, base_position=(1.0, 1.0))
    assert finder.closer_to_base('far').id == BASE_ID  # no base node: no distances to base
    assert CheckpointFinder(corridor()).closer_to_base('nothing').id == 'base'


def test_frontier_next_to_checkpoint_aims_at_the_nearest_frontier_within_the_radius():
    irm = corridor()
    frontier(irm, 'frontier/124_6', (124.0, 6.0, 0.0), attach='far')
    frontier(irm, 'frontier/121_-5', (121.0, -5.0, 0.0), attach='far')
    frontier(irm, 'frontier/120_30', (120.0, 30.0, 0.0), attach='far')
    finder = CheckpointFinder(irm, mode=TargetMode.FRONTIER_NEXT_TO_CHECKPOINT,
                              frontier_radius_m=10.0)
    target = finder.nearest((140.0, 0.0))
    assert (target.id, target.checkpoint_id, target.frontier) == ('frontier/121_-5', 'far', True)
    assert target.position == (121.0, -5.0, 0.0) and target.snr_db == 25.0
    # The checkpoint it stands for, for when the frontier goes.
    assert finder.checkpoint_of(target).id == 'far'


def test_frontier_mode_without_a_frontier_in_range_aims_at_the_checkpoint():
    irm = corridor()
    frontier(irm, 'frontier/120_30', (120.0, 30.0, 0.0), attach='far')
    finder = CheckpointFinder(irm, mode=TargetMode.FRONTIER_NEXT_TO_CHECKPOINT,
                              frontier_radius_m=10.0)
    target = finder.nearest((140.0, 0.0))
    assert (target.id, target.frontier) == ('far', False)


def test_is_live_follows_tombstones_and_strength():
    irm = corridor()
    finder = CheckpointFinder(irm)
    far = finder.nearest((140.0, 0.0))
    assert finder.is_live(far)
    irm.upsert_node('far', CP, (120.0, 0.0, 0.0), snr_db=5.0)
    assert not finder.is_live(far)
    assert finder.is_live(finder.base())


def test_target_mode_parses_from_parameter_text():
    assert TargetMode.parse(' Checkpoint ') is TargetMode.CHECKPOINT
    with pytest.raises(ValueError, match="unknown target mode 'x'"):
        TargetMode.parse('x')
