"""The mission report says what each robot did, from the run's own accounts."""

from achord_sim.mission_report import compose, table_lines

WORLD = {'t_s': 90.0, 'robots': {
    'spot1': {'radios_dropped': 2, 'jams': 1, 'checkpoints_at_base': 7, 'max_hops_to_base': 3,
              'skipped_for_teammate': 0, 'rtc_episodes': [
                  {'reached_waiting': True, 'ended_by': 'backlog_low'}]},
    'spot2': {'radios_dropped': 0, 'skipped_for_teammate': 1}}}


def _deliveries(dups: int = 0) -> dict:
    return {'rejected': 0, 'unexpected': 0, 'streams': [
        {'robot': r, 'topic': t, 'expected': 10, 'delivered': 10, 'duplicates': dups if
         r == 'spot2' else 0, 'out_of_order': 0, 'ordered': t == 'telemetry',
         'ok': not (dups and r == 'spot2')}
        for r in ('spot1', 'spot2') for t in ('artifacts', 'telemetry')]}


def test_report_carries_the_world_account_and_the_deliveries():
    report = compose(world=WORLD, deliveries=_deliveries(), robots=['spot1', 'spot2'],
                     elapsed_s=91.23, finished=True)
    assert report['ok'] is True
    spot1 = report['robots']['spot1']
    assert (spot1['radios_dropped'], spot1['jams_retried'], spot1['checkpoints'],
            spot1['max_hops']) == (2, 1, 7, 3)
    assert spot1['rtc_episodes'] == [{'reached_waiting': True, 'ended_by': 'backlog_low'}]
    assert report['robots']['spot2']['skipped_drops_for_teammate'] == 1
    assert (spot1['delivered'], spot1['expected'], spot1['duplicates']) == (20, 20, 0)
    assert len(table_lines(report)) == 3


def test_a_duplicate_or_an_unfinished_mission_is_not_ok():
    assert not compose(world=WORLD, deliveries=_deliveries(dups=1), robots=['spot1', 'spot2'],
                       elapsed_s=1.0, finished=True)['ok']
    assert not compose(world=WORLD, deliveries=_deliveries(), robots=['spot1', 'spot2'],
                       elapsed_s=1.0, finished=False)['ok']


def test_missing_accounts_give_zeros_and_not_ok():
    report = compose(world={}, deliveries={}, robots=['spot1'], elapsed_s=0.0, finished=True)
    assert report['ok'] is False
    assert report['robots']['spot1']['radios_dropped'] == 0
    assert report['robots']['spot1']['rtc_episodes'] == []
