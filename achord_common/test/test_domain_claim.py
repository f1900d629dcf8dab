"""A run's own DDS domain: claimed against real sockets, never shared by two runs."""

import pytest

from achord_common.domain_claim import claim_domain, DomainError


def test_the_environment_or_the_option_names_the_domain():
    assert claim_domain({'ROS_DOMAIN_ID': ' 42 '}).domain_id == 42
    chosen = claim_domain({'ROS_DOMAIN_ID': '42'}, requested=7)
    assert (chosen.domain_id, chosen.claimed) == (7, False)
    for env, requested, words in (({'ROS_DOMAIN_ID': 'one'}, None, "ROS_DOMAIN_ID='one'"),
                                  ({'ROS_DOMAIN_ID': '300'}, None, 'ROS_DOMAIN_ID 300'),
                                  ({}, -1, '--domain-id -1')):
        with pytest.raises(DomainError, match=words):
            claim_domain(env, requested)


def test_two_runs_never_claim_one_domain():
    first = claim_domain({})
    second = claim_domain({})
    try:
        assert first.claimed and second.claimed
        assert first.domain_id != second.domain_id
        assert 1 <= first.domain_id <= 100 and 1 <= second.domain_id <= 100
    finally:
        first.release()
        second.release()
    again = claim_domain({}, candidates=[first.domain_id])
    assert again.domain_id == first.domain_id  # released: free for the next run
    again.release()


def test_no_domain_left_is_a_clear_error():
    held = claim_domain({})
    try:
        with pytest.raises(DomainError, match='--domain-id'):
            claim_domain({}, candidates=[held.domain_id])
    finally:
        held.release()
