"""The package's docstrings follow PEP 257 (ament configuration)."""

from pathlib import Path

from ament_pep257.main import main
import pytest

# The package itself, wherever pytest runs from.
PACKAGE = Path(__file__).resolve().parents[1]


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=[str(PACKAGE / 'achord_ncds'), str(PACKAGE / 'test')])
    assert rc == 0, 'Found code style errors / warnings'
