"""Team keys, and the end-to-end tags of Envelopes and Acks: every field that matters counts."""

from dataclasses import fields, replace
import os
import stat

from achord_common.param_spec import ParameterError
from achord_common.team_key import (derive, KeyFileError, load_key, require_key,
                                    TeamKeys, write_new_key)
from achord_data_reporter.envelope_auth import Check, EndToEndAuth, TAG_BYTES
from achord_data_reporter.records import AckData, EnvelopeData
from hypothesis import given, HealthCheck, settings, strategies as st
import pytest

OLD, NEW = b'o' * 32, b'n' * 32
ENV = EnvelopeData('spot1', 'base', 'map', 'std_msgs/msg/String', 1, 7, 1, 300, b'payload',
                   12.5, 1234, 5)
ACK = AckData('base', 'spot1', 'map', 41, ((43, 44), (50, 50)), 3.0, 1234)


def _signed(auth, env):
    return replace(env, auth=auth.sign_envelope(env))


def test_keygen_writes_a_0600_key_that_loads_and_never_overwrites(tmp_path):
    path = write_new_key(tmp_path / 'team.key')
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    key = load_key(path)
    assert len(key) == 32
    with pytest.raises(KeyFileError, match='refusing to overwrite'):
        write_new_key(path)
    assert load_key(path) == key, 'the refused call must leave the key alone'
    assert load_key(write_new_key(tmp_path / 'other.key')) != key


def test_a_node_without_a_key_refuses_unless_the_deployment_allows_it(tmp_path):
    with pytest.raises(ParameterError, match="parameter 'key_file' is not set"):
        require_key({}, what='datagrams')
    assert not require_key({'allow_unauthenticated': True}, what='x').enabled
    with pytest.raises(ParameterError, match="parameter 'key_file'.*cannot be read"):
        require_key({'key_file': str(tmp_path / 'missing')}, what='x')
    with pytest.raises(ParameterError, match="'previous_key_file' .* needs 'key_file'"):
        require_key({'previous_key_file': 'x', 'allow_unauthenticated': True}, what='x')
    current = write_new_key(tmp_path / 'new')
    with pytest.raises(ParameterError, match="parameter 'previous_key_file'"):
        require_key({'key_file': str(current), 'previous_key_file': str(tmp_path / 'no')},
                    what='x')
    previous = write_new_key(tmp_path / 'old')
    keys = require_key({'key_file': str(current), 'previous_key_file': str(previous)},
                       what='x')
    assert keys.accepted() == (load_key(current), load_key(previous))


def test_each_purpose_has_its_own_subkey():
    assert len({derive(NEW, 'envelope'), derive(NEW, 'ack'), derive(OLD, 'envelope'),
                NEW}) == 4


def test_a_signed_envelope_and_ack_verify_and_other_keys_do_not():
    auth = EndToEndAuth(TeamKeys(NEW))
    env = _signed(auth, ENV)
    assert len(env.auth) == TAG_BYTES
    assert auth.check_envelope(env) is Check.VALID
    assert auth.check_envelope(ENV) is Check.MISSING
    assert EndToEndAuth(TeamKeys(OLD)).check_envelope(env) is Check.BAD
    assert EndToEndAuth(TeamKeys(None)).check_envelope(ENV) is Check.OPEN
    ack = replace(ACK, auth=auth.sign_ack(ACK))
    assert auth.check_ack(ack) is Check.VALID
    assert EndToEndAuth(TeamKeys(OLD)).check_ack(ack) is Check.BAD
    # An Envelope's tag is no Ack's tag, even over the same names.
    assert auth.check_ack(replace(ACK, auth=env.auth)) is Check.BAD


def test_rotation_accepts_the_previous_key_and_signs_with_the_new():
    rotating = EndToEndAuth(TeamKeys(NEW, OLD))
    old_only = EndToEndAuth(TeamKeys(OLD))
    assert rotating.check_envelope(_signed(old_only, ENV)) is Check.VALID_PREVIOUS_KEY
    assert old_only.check_envelope(_signed(rotating, ENV)) is Check.BAD
    assert EndToEndAuth(TeamKeys(NEW)).check_envelope(_signed(rotating, ENV)) is Check.VALID


# Every field an attacker may set, with values of its message type's range.
ENVELOPE_CHANGES = {
    'source': st.text(max_size=8), 'destination': st.text(max_size=8),
    'topic': st.text(max_size=8), 'type_name': st.text(max_size=8),
    'data_class': st.integers(0, 255), 'seq': st.integers(0, 2**64 - 1),
    'codec': st.integers(0, 255), 'raw_size': st.integers(0, 2**32 - 1),
    'payload': st.binary(max_size=64), 'epoch': st.integers(0, 2**64 - 1),
    'floor': st.integers(0, 2**64 - 1)}


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(ENVELOPE_CHANGES)), st.data())
def test_changing_any_envelope_field_but_the_stamp_breaks_the_tag(name, data):
    auth = EndToEndAuth(TeamKeys(NEW))
    env = _signed(auth, ENV)
    value = data.draw(ENVELOPE_CHANGES[name].filter(lambda v: v != getattr(ENV, name)))
    assert auth.check_envelope(replace(env, **{name: value})) is Check.BAD
    assert auth.check_envelope(replace(env, stamp_s=99.0)) is Check.VALID


def test_the_skip_flag_and_the_field_boundaries_are_covered():
    auth = EndToEndAuth(TeamKeys(NEW))
    marker = _signed(auth, replace(ENV, raw_size=0, payload=b''))
    assert marker.is_skip_marker
    # Same bytes, moved from one string to the next: length prefixes tell them apart.
    moved = _signed(auth, replace(ENV, source='spot1b', destination='ase'))
    assert moved.auth != _signed(auth, ENV).auth
    assert {f.name for f in fields(EnvelopeData)} - set(ENVELOPE_CHANGES) == {
        'stamp_s', 'auth'}, 'a new Envelope field must be covered by the tag (or listed)'


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(['source', 'destination', 'topic', 'cumulative', 'ranges', 'epoch']),
       st.data())
def test_changing_any_ack_field_but_the_stamp_breaks_the_tag(name, data):
    auth = EndToEndAuth(TeamKeys(NEW))
    ack = replace(ACK, auth=auth.sign_ack(ACK))
    strategy = {'cumulative': st.integers(0, 2**64 - 1), 'epoch': st.integers(0, 2**64 - 1),
                'ranges': st.lists(st.tuples(st.integers(0, 2**64 - 1),
                                             st.integers(0, 2**64 - 1)), max_size=4)
                .map(tuple)}.get(name, st.text(max_size=8))
    value = data.draw(strategy.filter(lambda v: v != getattr(ACK, name)))
    assert auth.check_ack(replace(ack, **{name: value})) is Check.BAD


def test_a_field_outside_its_message_range_is_bad_not_a_crash():
    auth = EndToEndAuth(TeamKeys(NEW))
    env = _signed(auth, ENV)
    assert auth.check_envelope(replace(env, seq=2**64)) is Check.BAD
    assert auth.check_envelope(replace(env, raw_size=-1)) is Check.BAD
