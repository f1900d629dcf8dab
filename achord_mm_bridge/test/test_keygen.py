"""`keygen FILE` makes a team key file once and never overwrites one."""

import os
import stat

from achord_common.team_key import load_key
from achord_mm_bridge.keygen import main


def test_keygen_command_exit_codes(tmp_path, capsys):
    path = tmp_path / 'k'
    assert main([str(path)]) == 0
    assert 'wrote a new team key' in capsys.readouterr().out
    assert main([str(path)]) == 2
    assert 'refusing to overwrite' in capsys.readouterr().err
    assert main([str(tmp_path / 'no_such_dir' / 'k')]) == 2
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert len(load_key(path)) == 32
