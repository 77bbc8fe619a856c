"""
The closed-loop suite: seeded generated worlds, and a small subset run in closed loop.

The subset is seeds 0 to 8 (three of each kind, three with a sudden obstacle) at 40 to 60 cells a
side, neural controller only. A failure names the seed; reproduce it with
``python -m neurodyn_nav suite --seeds SEED --size 40,60 --tracking neural --plot out.png``.
The full suite (102 worlds of 40 to 120 cells, both controllers) is ``make suite``.
"""

import json
import math
import os
import pathlib
import subprocess
import sys

from neurodyn_nav.cli import suite
from neurodyn_nav.core.world import inflate
from neurodyn_nav.core.worlds import generate, KINDS, WorldError
import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
SUBSET_SEEDS = tuple(range(9))
SUBSET_SIZE = (40, 60)  # [cells a side]


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))


def test_worlds_are_deterministic_per_seed_and_valid():
    radius = suite.robot_radius_of(suite.default_params_path())
    assert radius > 0.0
    for seed in range(12):
        a, b = generate(seed, robot_radius=radius), generate(seed, robot_radius=radius)
        assert np.array_equal(a.occupancy.data, b.occupancy.data), seed
        assert (a.start, a.goal, a.events, a.variant) == (b.start, b.goal, b.events, b.variant)
        assert a.kind == KINDS[seed % 3]
        assert all(40 <= n <= 120 for n in a.size), a.size
        clear = ~inflate(a.obstacle_mask(with_events=True), radius + 1.0)
        for pose in (a.start, a.goal):
            assert clear[int(pose.y), int(pose.x)], (seed, pose)
            assert -math.pi <= pose.yaw <= math.pi
    assert not np.array_equal(generate(0).occupancy.data, generate(3).occupancy.data)
    assert generate(1).variant != generate(4).variant or generate(1).size != generate(4).size


def test_sudden_obstacles_appear_on_the_route_ahead_of_the_robot():
    worlds = [generate(seed) for seed in range(12)]
    sudden = [w for w in worlds if w.events]
    assert 2 <= len(sudden) <= 8
    for world in sudden:
        (event,) = world.events
        (box,) = event.add_obstacles
        route = [((x + 0.5), (y + 0.5)) for x, y in world.route]
        trigger = min(range(len(route)), key=lambda i: math.dist(route[i], event.when.near))
        inside = [i for i, (x, y) in enumerate(route)
                  if box[0] <= x <= box[2] + 0.5 and box[1] <= y <= box[3] + 0.5]
        assert inside and min(inside) > trigger + 3, world.name  # on the route, ahead
        assert not world.obstacle_mask(with_events=True)[int(world.goal.y), int(world.goal.x)]


def test_generated_worlds_are_reachable_on_the_lattice():
    for seed in (0, 1, 2):
        world, optima = suite.make_world(seed, size=SUBSET_SIZE)
        assert 20.0 < optima['start'] < math.inf and optima['with_events'] < math.inf
        assert optima['start'] >= 0.9 * math.dist((world.start.x, world.start.y),
                                                  (world.goal.x, world.goal.y))


def test_generator_rejects_bad_input():
    with pytest.raises(WorldError, match='seed'):
        generate(-1)
    with pytest.raises(WorldError, match='kind'):
        generate(0, kind='forest')
    with pytest.raises(WorldError, match='no acceptable'):
        generate(0, accept=lambda world: False, attempts=2)


@pytest.fixture(scope='module')
def subset():
    return {row['seed']: row for row in suite.run_suite(SUBSET_SEEDS, size=SUBSET_SIZE,
                                                        trackings=('neural',), workers=2)}


@pytest.mark.parametrize('seed', SUBSET_SEEDS)
def test_closed_loop_subset_reaches_without_collision_or_livelock(subset, seed):
    row = subset[seed]
    assert 'error' not in row, row.get('error')
    run_row = row['neural']
    print(f"seed {seed} {row['variant']} {row['size']}: reached {run_row['reached']}, length / "
          f"optimum {run_row['ratio']:.3f}, reverse {100 * run_row['reverse_share']:.0f} %, "
          f"max lateral {run_row['max_lateral_error_m']:.2f} m")
    reasons = suite.failures(row, 'neural')
    assert not reasons, (f"seed {seed} ({row['variant']}): {'; '.join(reasons)}; reproduce: "
                         f'python -m neurodyn_nav suite --seeds {seed} --size 40,60 '
                         '--tracking neural --plot out.png')
    assert run_row['reached'] and not run_row['collided'] and not run_row['livelock']
    assert 0.0 <= run_row['reverse_share'] <= 1.0
    assert 0.8 < run_row['ratio'] <= suite.LIVELOCK_RATIO


def test_section_is_written_between_the_markers_only(tmp_path):
    doc = tmp_path / 'closed_loop.md'
    suite.write_section(doc, 'first')
    assert doc.read_text().startswith('# ') and 'first' in doc.read_text()
    doc.write_text(f'# Closed loop\n\nabove\n\n{suite.BEGIN}\nold\n{suite.END}\n\nbelow\n')
    suite.write_section(doc, 'the table')
    text = doc.read_text()
    assert 'above' in text and 'below' in text and 'the table' in text and 'old' not in text
    assert text.count(suite.BEGIN) == 1 and text.count(suite.END) == 1


def test_cli_writes_table_json_and_figure_and_rejects_bad_input(tmp_path):
    out = tmp_path / 'rows.json'
    cmd = [sys.executable, '-m', 'neurodyn_nav', 'suite', '--seeds', '5', '--size', '40,45',
           '--tracking', 'neural', '--workers', '1', '--json', str(out),
           '--plot', str(tmp_path / 'worst.png'), '--doc', str(tmp_path / 'doc.md'),
           '--scenarios', str(tmp_path / 'worlds')]
    done = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert '| neural | **all** | 1 |' in done.stdout
    rows = json.loads(out.read_text())
    assert rows[0]['seed'] == 5 and 'neural' in rows[0]
    assert (tmp_path / 'worst.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert suite.BEGIN in (tmp_path / 'doc.md').read_text()
    assert (tmp_path / 'worlds' / 'clutter-5.yaml').is_file()
    for bad in (['--seeds', 'x'], ['--workers', '3'], ['--size', '10,5'],
                ['--tracking', 'none']):
        done = subprocess.run([sys.executable, '-m', 'neurodyn_nav', 'suite'] + bad,
                              capture_output=True, text=True, env=_env())
        assert done.returncode == 2 and 'error' in done.stderr, bad
        assert 'Traceback' not in done.stderr, bad
