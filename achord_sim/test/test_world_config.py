"""The world's parameters: world names resolve to the shipped files; bad values name themselves."""

import pathlib

from achord_common.param_spec import check_all, ParameterError
from achord_sim.world_config import make_config, resolve_world_file, STATIC_PARAMS
import pytest

HERE = pathlib.Path(__file__).resolve().parent


def _config(**values):
    static = check_all(STATIC_PARAMS, values)
    return make_config(static, lambda specs: check_all(specs, values), search_from=[HERE])


def test_the_default_is_the_compact_world_with_ports_from_7400_and_7500():
    config = _config(robots=['spot1', 'spot2'])
    assert config.world.name == 'compact'
    assert {m: (p.mesh_port, p.bridge_port) for m, p in config.ports.items()} == {
        'base': (7500, 7400), 'spot1': (7501, 7401), 'spot2': (7502, 7402)}
    assert config.robots['spot2'].speed_m_s == 2.0 and config.radio_api_port == 7600
    assert _config(world_file='multi_branch').world.name == 'multi_branch'


def test_paths_are_paths_and_unknown_names_are_refused():
    assert resolve_world_file('/x/y.yaml', search_from=[HERE]) == pathlib.Path('/x/y.yaml')
    with pytest.raises(ParameterError, match="'world_file' = 'atlantis': no config/worlds"):
        _config(world_file='atlantis')


def test_world_parameters_reach_the_world():
    config = _config(nlos_penalty_db=12.0, frontier_step_m=5.0, **{'channel.noise_dbm': -80.0})
    assert config.world.nlos_penalty_db == 12.0 and config.world.frontier_step_m == 5.0
    assert config.world.channel.noise_dbm == -80.0


@pytest.mark.parametrize('values, message', [
    ({'robots': []}, "'robots' is empty"),
    ({'robots': ['a', 'a']}, "'robots' = ['a', 'a'] must be unique"),
    ({'robots': ['base']}, 'must be unique and not contain the base id'),
    ({'robots': ['a/b']}, "'robots': 'a/b' must be a non-empty name"),
    ({'robots': ['spot-1']}, "'robots': 'spot-1' must be a non-empty name (a letter"),
    ({'robots': ['1abc']}, "'robots': '1abc' must be a non-empty name"),
    ({'robots': ['a{b}']}, "'robots': 'a{b}' must be a non-empty name"),
    ({'base_id': 'base station'}, "'base_id': 'base station' must be a non-empty name"),
    ({'robots': ['a'], 'radio_api_port': 7501}, "'mesh.a.mesh_port' = 7501 is already used "
                                                "by 'radio_api_port'"),
    ({'robots': ['a'], 'mesh.a.bridge_port': 7400}, "'mesh.a.bridge_port' = 7400 is already"),
    ({'robots': ['a'], 'robots_cfg.a.speed_m_s': 0.0}, "'robots_cfg.a.speed_m_s' = 0.0 is out"),
    ({'radio_api_request_timeout_s': 0.0}, "'radio_api_request_timeout_s' = 0.0 is out of range"),
])
def test_bad_values_name_the_parameter(values, message):
    with pytest.raises(ParameterError) as caught:
        _config(**values)
    assert message in str(caught.value)


def test_a_replay_is_read_at_start_up_and_must_drive_this_team(tmp_path):
    events = tmp_path / 'world_events.jsonl'
    events.write_text('{"t_s": 1.0, "kind": "goal", "robot": "spot1", "x": 5.0, "y": 0.0}\n')
    config = _config(robots=['spot1', 'spot2'], replay_events=str(events))
    assert [(e.kind, e.subject, e.position) for e in config.replay] == [
        ('goal', 'spot1', (5.0, 0.0))]
    assert _config(robots=['spot1']).replay == ()
    with pytest.raises(ParameterError, match=r"'replay_events' = .* it drives \['spot1'\], "
                                             r"not in 'robots' \['spot9'\]"):
        _config(robots=['spot9'], replay_events=str(events))
    with pytest.raises(ParameterError, match="'replay_events': .*missing.jsonl"):
        _config(robots=['spot1'], replay_events=str(tmp_path / 'missing.jsonl'))
    events.write_text('[1, 2]\n{}\n')
    with pytest.raises(ParameterError, match="'replay_events': .*jsonl:1: not a JSON object"):
        _config(robots=['spot1'], replay_events=str(events))
