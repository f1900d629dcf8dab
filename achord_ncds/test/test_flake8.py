"""The package passes flake8 with the ROS 2 (ament) configuration."""

from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

# The package itself, wherever pytest runs from (from the workspace root, '.' would be
# every package and the build and install trees).
PACKAGE = Path(__file__).resolve().parents[1]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=[str(PACKAGE / 'achord_ncds'), str(PACKAGE / 'test'),
                                        str(PACKAGE / 'setup.py')])
    assert rc == 0, 'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)
