"""What `mission` refuses before it starts a process: a world file that is wrong."""

import pathlib

from achord_sim import mission

TEMPLATE = pathlib.Path(__file__).resolve().parents[2] / 'config' / 'mission.yaml'


def _run(tmp_path, world_text, capsys):
    world = tmp_path / 'world.yaml'
    world.write_text(world_text)
    code = mission.main(['--template', str(TEMPLATE), '--world', str(world), '--robots', '1',
                         '--quiet', '--run-dir', str(tmp_path / 'run')])
    return code, capsys.readouterr().err


def test_a_world_that_is_no_yaml_is_an_error_naming_the_file(tmp_path, capsys):
    code, err = _run(tmp_path, 'name: [\n', capsys)
    assert code == 2 and 'world.yaml: not valid YAML' in err


def test_a_world_that_parses_but_is_wrong_is_refused_before_anything_starts(tmp_path, capsys):
    code, err = _run(tmp_path, 'name: x\nbase: [0, 0]\n', capsys)
    assert code == 2 and "world.yaml: missing 'tunnel_width_m'" in err
    assert not (tmp_path / 'run' / 'deployment.yaml').exists()  # nothing was deployed
