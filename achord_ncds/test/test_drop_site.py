"""Drop sites: the robot's own trail behind it, read from the IRM, and the choice among them."""

import math

from achord_comms_model.irm import IrmNodeType
from achord_ncds.deployment_coordination import TeamIntent, TeamRadio
from achord_ncds.drop_site import choose_site, HERE, NoSite, Site, team_records, trail_sites
from irm_trail import add_trail, irm_of, merged
import pytest


def never(x, y):
    return False


def test_trail_sites_are_own_and_within_travel_range_with_their_distance_behind():
    irm = irm_of('spot1')
    add_trail(irm, 'spot1', [(60.0, 25.0), (70.0, 24.0, 'junction'), (80.0, 22.0),
                             (90.0, 18.0)])
    other = irm_of('spot2')
    add_trail(other, 'spot2', [(88.0, 30.0)])
    merged(irm, other)
    sites = {s.id: s for s in trail_sites(irm, 'spot1', 92.0, 0.0, 25.0)}
    assert set(sites) == {'spot1/bc/1', 'spot1/bc/2', 'spot1/bc/3'}
    assert sites['spot1/bc/1'].behind_m == pytest.approx(22.0)
    assert sites['spot1/bc/1'].junction and not sites['spot1/bc/2'].junction
    assert sites['spot1/bc/3'].snr_db == 18.0


def test_travel_follows_edges_not_straight_lines():
    irm = irm_of('spot1')
    # A U-turn: the crumb at (60, 10) is 10 m away as the crow flies, 50 m along the trail.
    for n, (x, y) in enumerate([(60.0, 10.0), (80.0, 10.0), (80.0, 0.0), (60.0, 0.0)]):
        irm.upsert_node(f'spot1/bc/{n}', IrmNodeType.BREADCRUMB, (x, y, 0.0), snr_db=25.0)
        if n:
            irm.upsert_edge(f'spot1/bc/{n - 1}', f'spot1/bc/{n}')
    sites = {s.id: s.behind_m for s in trail_sites(irm, 'spot1', 60.0, 0.0, 100.0)}
    assert sites['spot1/bc/0'] == pytest.approx(50.0)


def test_no_trail_or_too_far_from_it_gives_no_sites():
    irm = irm_of('spot1')
    assert trail_sites(irm, 'spot1', 0.0, 0.0, 30.0) == []
    add_trail(irm, 'spot1', [(0.0, 25.0)])
    assert trail_sites(irm, 'spot1', 31.0, 0.0, 30.0) == []


def test_junction_first_then_least_behind():
    sites = [Site(HERE, 100.0, 0.0, 15.0), Site('a', 95.0, 0.0, 22.0, behind_m=5.0),
             Site('j', 80.0, 0.0, 22.0, junction=True, behind_m=20.0)]
    assert choose_site(sites, min_snr_db=3.0, own_covered=never,
                       teammate_covered=never).site.id == 'j'
    assert choose_site(sites[:2], min_snr_db=3.0, own_covered=never,
                       teammate_covered=never).site.id == HERE


def test_low_or_unknown_snr_coverage_and_exclusion_disqualify_with_a_reason():
    sites = [Site('a', 0.0, 0.0, 2.9), Site('b', 1.0, 0.0, math.nan),
             Site('c', 2.0, 0.0, 25.0), Site('d', 3.0, 0.0, 25.0)]
    choice = choose_site(sites, min_snr_db=3.0, own_covered=lambda x, y: x == 2.0,
                         teammate_covered=lambda x, y: x == 3.0)
    assert choice.site is None and choice.why_not is NoSite.TEAMMATE
    choice = choose_site(sites[:3], min_snr_db=3.0, own_covered=lambda x, y: True,
                         teammate_covered=lambda x, y: True)
    assert choice.why_not is NoSite.OWN_COVERAGE
    assert choose_site(sites, min_snr_db=3.0, own_covered=never, teammate_covered=never,
                       excluded={'c', 'd'}).why_not is NoSite.NOTHING


def test_team_records_skip_own_and_tombstoned_records():
    spot2 = irm_of('spot2')
    spot2.upsert_node('spot2/intent', IrmNodeType.RADIO_DEPLOYMENT_INTENT, (5.0, 0.0, 0.0),
                      label='spot2')
    spot2.upsert_node('radio:spot2/radio0', IrmNodeType.DROPPED_RADIO, (9.0, 0.0, 0.0),
                      label='spot2/radio0')
    spot3 = irm_of('spot3')
    spot3.upsert_node('spot3/intent', IrmNodeType.RADIO_DEPLOYMENT_INTENT, (7.0, 0.0, 0.0),
                      label='spot3')
    spot3.remove_node('spot3/intent')
    replica = irm_of('spot1/ncds')
    own = irm_of('spot1')
    own.upsert_node('spot1/intent', IrmNodeType.RADIO_DEPLOYMENT_INTENT, (1.0, 0.0, 0.0),
                    label='spot1')
    own.upsert_node('radio:spot1/radio3', IrmNodeType.DROPPED_RADIO, (2.0, 0.0, 0.0),
                    label='spot1/radio3')
    spot4 = irm_of('spot4')
    spot4.upsert_node('spot4/intent', IrmNodeType.RADIO_DEPLOYMENT_INTENT, (3.0, 0.0, 0.0))
    records = team_records(merged(replica, spot2, spot3, own, spot4), 'spot1')
    # The unlabelled one goes on, for the coordinator to count (it was dropped unseen).
    assert records.intents == (TeamIntent('spot2', 5.0, 0.0, 'spot2/intent'),
                               TeamIntent('', 3.0, 0.0, 'spot4/intent'))
    assert records.radios == (TeamRadio('spot2/radio0', 'spot2', 9.0, 0.0),)
    assert records.own_radios == (TeamRadio('spot1/radio3', 'spot1', 2.0, 0.0),)
