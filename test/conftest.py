"""Test session set-up: DDS on loopback only, and a ROS domain of this session's own."""

import fcntl
import os
import pathlib
import tempfile

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ.setdefault('MPLBACKEND', 'Agg')

_LOCK_DIR = pathlib.Path(tempfile.gettempdir()) / 'neurodyn_nav_domains'
_held_lock = None


def _claim_domain_id():
    """Hold an exclusive file lock on a free domain id (1..100) for the whole session."""
    global _held_lock
    _LOCK_DIR.mkdir(exist_ok=True)
    for domain in range(1, 101):
        handle = open(_LOCK_DIR / f'{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _held_lock = handle
        return domain
    raise RuntimeError('no free ROS_DOMAIN_ID in 1..100 (all locked by other test sessions)')


if 'NEURODYN_NAV_DOMAIN_CLAIMED' not in os.environ:
    os.environ['ROS_DOMAIN_ID'] = str(_claim_domain_id())
    os.environ['NEURODYN_NAV_DOMAIN_CLAIMED'] = '1'


# Long tests (docs/robustness.md, parts 3 and 4: faults, load): marked `long`, collected only
# with NEURODYN_NAV_LONG=1 (`make faults`); otherwise deselected at collection, so that
# `make test` / `colcon test` never run them.
LONG = 'NEURODYN_NAV_LONG'


def pytest_configure(config):
    """Declare the ``long`` marker."""
    config.addinivalue_line('markers', f'long: a long fault or load test (run with {LONG}=1)')


def pytest_collection_modifyitems(config, items):
    """Deselect the tests marked ``long`` unless NEURODYN_NAV_LONG=1."""
    if os.environ.get(LONG) == '1':
        return
    deselected = [item for item in items if item.get_closest_marker('long') is not None]
    if deselected:
        items[:] = [item for item in items if item.get_closest_marker('long') is None]
        config.hook.pytest_deselected(items=deselected)
