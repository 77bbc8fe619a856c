"""The soak's count of odometry lost in a bag (neurodyn_nav/cli/soak.py), on made-up tracks."""

import math

from neurodyn_nav.cli.soak import odometry_lost, table
import numpy as np


def _track(n=400, rate=100.0, v=4.0):
    """Return odometry of a robot driving a circle at ``v`` [m/s], one message per tick."""
    rows = []
    for k in range(n):
        angle = v * k / rate / 10.0  # a circle of 10 m radius
        rows.append((k, 10.0 * math.cos(angle), 10.0 * math.sin(angle), v))
    return rows


def test_a_complete_track_loses_nothing():
    assert odometry_lost(_track(), 100.0) == 0


def test_every_dropped_message_is_counted():
    rng = np.random.default_rng(3)
    track = _track()
    dropped = set(rng.choice(np.arange(1, len(track) - 1), size=37, replace=False).tolist())
    kept = [row for k, row in enumerate(track) if k not in dropped]
    assert odometry_lost(kept, 100.0) == 37


def test_a_standing_robot_is_not_counted():
    track = [(k, 1.0, 2.0, 0.0) for k in range(50)]
    assert odometry_lost(track[::3], 100.0) == 0


def test_table_sums_the_runs():
    rows = [{'reached': True, 'collided': False, 'timed_out': False, 'error': None, 'lost': 0,
             'odom': 990, 'odom_expected': 1000},
            {'reached': False, 'collided': True, 'timed_out': True, 'error': 'x', 'lost': 2,
             'odom': 10, 'odom_expected': 0}]
    assert table(rows).splitlines()[-1] == '| 2 | 1 | 1 | 1 | 1 | 2 | 1000 / 1000 (100.0 %) |'


def test_bad_arguments_exit_2_with_a_message(capsys):
    from neurodyn_nav.cli import main
    assert main(['soak', '--runs', '0']) == 2
    assert '--runs must be >= 1, got 0' in capsys.readouterr().err
    assert main(['soak', '--speed', '50']) == 2
    assert '--speed must lie in [0.1, 10], got 50.0' in capsys.readouterr().err
