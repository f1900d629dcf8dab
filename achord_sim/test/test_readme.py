"""The README's world parameter table lists every parameter the world declares, and no other."""

import pathlib
import re

from achord_sim.world_config import member_params, STATIC_PARAMS

README = (pathlib.Path(__file__).resolve().parents[1] / 'README.md').read_text(encoding='utf-8')


def _table_names(heading):
    """Return every `name` in the first column of the table under heading."""
    section = README.split(heading, 1)[1].split('\n#', 1)[0]
    cells = re.findall(r'^\| ([^|]+) \|', section, re.MULTILINE)
    return {name for cell in cells for name in re.findall(r'`([^`]+)`', cell)}


def test_every_world_parameter_has_a_readme_row():
    names = _table_names('## `world` parameters')
    assert sorted(spec.name for spec in STATIC_PARAMS if spec.name not in names) == []
    # Per-member rows are written once with a placeholder: `mesh.<member>.mesh_port`, `.start_s`.
    per_member = {spec.name.split('.', 2)[-1] for spec in member_params('x', 1, robot=True)}
    documented = {name.rsplit('.', 1)[-1] for name in names if '<' in name or
                  name.startswith('.')}
    assert per_member <= documented, per_member - documented
    static = {spec.name for spec in STATIC_PARAMS}
    assert sorted(n for n in names if '<' not in n and not n.startswith('.')
                  and n not in static) == []
