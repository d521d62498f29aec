"""ament_flake8 over the package, the tests and setup.py."""

from ament_flake8.main import main_with_errors
import pytest

PATHS = ['raed_ros', 'test', 'setup.py', 'launch']


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=PATHS)
    assert rc == 0, 'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)
