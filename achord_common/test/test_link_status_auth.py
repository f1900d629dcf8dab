"""LinkStatus tags and freshness: achord_common.link_status_auth, plain data, no ROS."""

import copy
import math
from types import SimpleNamespace

from achord_common.link_status_auth import (LinkStatusSigner, LinkStatusVerifier, tag,
                                            Verdict)
from achord_common.team_key import derive, TeamKeys
import pytest

KEY = bytes(range(32))
OTHER = bytes(range(1, 33))
EPOCH = 1_700_000_000_000_000_000


def _peer(name='base', **changes):
    fields = dict(peer=name, connected=True, rtt_s=0.05, loss=0.01,
                  goodput_bytes_per_s=1e5, queued_bytes=1234, send_rate_bytes_per_s=2e5,
                  tokens_bytes=500.0, snr_db=math.nan, last_heard_age_s=0.2,
                  path_rate_bytes_per_s=3e5, budget_bytes_per_s=4e5, min_rtt_s=0.04)
    fields.update(changes)
    return SimpleNamespace(**fields)


def _status(**changes):
    fields = dict(header=SimpleNamespace(stamp=SimpleNamespace(sec=100, nanosec=5),
                                         frame_id=''),
                  robot='spot1', max_message_bytes=1 << 20,
                  peers=[_peer('base'), _peer('spot2', connected=False)],
                  epoch=0, seq=0, auth=b'')
    fields.update(changes)
    return SimpleNamespace(**fields)


def _signed(signer, **changes):
    msg = _status(**changes)
    signer.sign(msg)
    return msg


def test_a_signed_status_verifies_and_is_numbered():
    signer = LinkStatusSigner(TeamKeys(KEY), epoch=EPOCH)
    verifier = LinkStatusVerifier(TeamKeys(KEY))
    first, second = _signed(signer), _signed(signer)
    assert (first.epoch, first.seq, second.seq) == (EPOCH, 1, 2)
    assert len(first.auth) == 16
    assert verifier.check(first) is Verdict.VALID
    assert verifier.check(second) is Verdict.VALID
    assert verifier.last == (EPOCH, 2)


def _changes():
    yield 'robot', lambda m: setattr(m, 'robot', 'spot9')
    yield 'max_message_bytes', lambda m: setattr(m, 'max_message_bytes', 100)
    yield 'epoch', lambda m: setattr(m, 'epoch', m.epoch + 1)
    yield 'seq', lambda m: setattr(m, 'seq', m.seq + 1)
    yield 'stamp', lambda m: setattr(m.header.stamp, 'sec', 101)
    yield 'nanosec', lambda m: setattr(m.header.stamp, 'nanosec', 6)
    yield 'frame_id', lambda m: setattr(m.header, 'frame_id', 'x')
    yield 'a peer less', lambda m: m.peers.pop()
    yield 'a peer more', lambda m: m.peers.append(_peer('spot3'))
    yield 'peer order', lambda m: m.peers.reverse()
    for name, value in vars(_peer()).items():
        if name == 'peer':
            new = 'basf'
        elif name == 'connected':
            new = False
        elif name == 'queued_bytes':
            new = 0
        elif isinstance(value, float) and math.isnan(value):
            new = 1.0
        else:
            new = value * 2 + 1
        yield f'peers[0].{name}', lambda m, name=name, new=new: setattr(m.peers[0], name, new)


@pytest.mark.parametrize('what,change', list(_changes()), ids=[w for w, _ in _changes()])
def test_any_changed_field_fails(what, change):
    msg = _signed(LinkStatusSigner(TeamKeys(KEY), epoch=EPOCH))
    forged = copy.deepcopy(msg)
    change(forged)
    assert LinkStatusVerifier(TeamKeys(KEY)).check(forged) is Verdict.BAD, what
    assert LinkStatusVerifier(TeamKeys(KEY)).check(msg) is Verdict.VALID


def test_every_nan_encodes_alike_and_a_different_float_does_not():
    key = derive(KEY, 'link_status')
    quiet = _status(peers=[_peer(rtt_s=math.nan)])
    negative = _status(peers=[_peer(rtt_s=-math.nan)])
    assert tag(key, quiet) == tag(key, negative)
    assert tag(key, quiet) != tag(key, _status(peers=[_peer(rtt_s=math.inf)]))


def test_a_wrong_key_fails_and_the_previous_key_is_accepted_during_rotation():
    msg = _signed(LinkStatusSigner(TeamKeys(OTHER), epoch=EPOCH))
    assert LinkStatusVerifier(TeamKeys(KEY)).check(msg) is Verdict.BAD
    rotating = LinkStatusVerifier(TeamKeys(KEY, previous=OTHER))
    assert rotating.check(msg) is Verdict.VALID_PREVIOUS_KEY
    assert Verdict.VALID_PREVIOUS_KEY.accepted


def test_a_tag_made_with_the_team_key_itself_or_another_subkey_fails():
    msg = _status(epoch=EPOCH, seq=1)
    for key in (KEY, derive(KEY, 'ack'), derive(KEY, 'envelope')):
        msg.auth = tag(key, msg)
        assert LinkStatusVerifier(TeamKeys(KEY)).check(msg) is Verdict.BAD


def test_a_missing_tag_fails_when_a_key_is_configured():
    open_signer = LinkStatusSigner(TeamKeys(None), epoch=EPOCH)
    msg = _signed(open_signer)
    assert not open_signer.enabled and msg.auth == b'' and msg.seq == 1
    verifier = LinkStatusVerifier(TeamKeys(KEY))
    assert verifier.check(msg) is Verdict.MISSING
    assert not Verdict.MISSING.accepted
    assert verifier.last is None


def test_without_a_key_everything_is_taken_as_before():
    verifier = LinkStatusVerifier(TeamKeys(None))
    assert not verifier.enabled
    assert verifier.check(_status()) is Verdict.OPEN and Verdict.OPEN.accepted
    assert verifier.check(_status(auth=b'junk')) is Verdict.OPEN


def test_a_replayed_or_older_seq_of_the_same_epoch_is_refused():
    signer = LinkStatusSigner(TeamKeys(KEY), epoch=EPOCH)
    verifier = LinkStatusVerifier(TeamKeys(KEY))
    first, second = _signed(signer), _signed(signer)
    assert verifier.check(second) is Verdict.VALID
    assert verifier.check(second) is Verdict.REPLAYED  # the same one again
    assert verifier.check(first) is Verdict.REPLAYED  # an older one
    assert verifier.last == (EPOCH, 2)
    assert verifier.check(_signed(signer)) is Verdict.VALID


def test_a_new_bridge_epoch_is_accepted_and_an_older_one_is_not():
    old = LinkStatusSigner(TeamKeys(KEY), epoch=EPOCH)
    verifier = LinkStatusVerifier(TeamKeys(KEY))
    for _ in range(5):
        assert verifier.check(_signed(old)) is Verdict.VALID
    restarted = LinkStatusSigner(TeamKeys(KEY), epoch=EPOCH + 10**9)
    assert verifier.check(_signed(restarted)) is Verdict.VALID  # seq 1 of a newer epoch
    assert verifier.check(_signed(old)) is Verdict.REPLAYED  # the former session, replayed
    assert verifier.last == (EPOCH + 10**9, 1)


def test_a_forgery_does_not_move_the_last_taken_number():
    signer = LinkStatusSigner(TeamKeys(KEY), epoch=EPOCH)
    verifier = LinkStatusVerifier(TeamKeys(KEY))
    assert verifier.check(_signed(signer)) is Verdict.VALID
    forged = _status(epoch=2**64 - 1, seq=2**64 - 1, auth=b'\x00' * 16)
    assert verifier.check(forged) is Verdict.BAD
    assert verifier.check(_signed(signer)) is Verdict.VALID


def test_fields_out_of_range_are_bad_not_a_crash():
    msg = _status(epoch=EPOCH, seq=1, auth=b'\x01' * 16, max_message_bytes=-1)
    assert LinkStatusVerifier(TeamKeys(KEY)).check(msg) is Verdict.BAD
    msg = _status(epoch=EPOCH, seq=1, auth=b'\x01' * 16, peers=[_peer(queued_bytes=2**64)])
    assert LinkStatusVerifier(TeamKeys(KEY)).check(msg) is Verdict.BAD
