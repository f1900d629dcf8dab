"""The README's parameter tables list every parameter each node declares, and nothing else."""

import pathlib
import re

from achord_comms_model.config import COMMS_MODEL_SPECS, IRM_SERVER_SPECS
import pytest

README = (pathlib.Path(__file__).resolve().parents[1] / 'README.md').read_text(encoding='utf-8')


def _table_names(heading):
    section = README.split(heading, 1)[1].split('\n#', 1)[0]
    return [m.group(1) for m in re.finditer(r'^\| `([^`]+)` \|', section, re.MULTILINE)]


@pytest.mark.parametrize('heading, specs', [('#### `comms_model`', COMMS_MODEL_SPECS),
                                            ('#### `irm_server`', IRM_SERVER_SPECS)])
def test_every_declared_parameter_has_a_readme_row(heading, specs):
    assert sorted(_table_names(heading)) == sorted(spec.name for spec in specs)
