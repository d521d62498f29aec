"""ament_pep257 over the package, the tests and setup.py."""

from ament_pep257.main import main
import pytest

PATHS = ['raed_ros', 'test', 'setup.py', 'launch']


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=PATHS)
    assert rc == 0, 'Found code style errors / warnings'
