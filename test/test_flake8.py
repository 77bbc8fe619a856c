"""ament_flake8 over the package: 99 columns, single quotes, google import order."""

from ament_flake8.main import main_with_errors
import pytest

SOURCES = ('neurodyn_nav', 'test', 'launch', 'setup.py')


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    # the package's own files: not the colcon workspace's build/ and install/ in this folder
    rc, errors = main_with_errors(argv=list(SOURCES))
    assert rc == 0, 'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)
